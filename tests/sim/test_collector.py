"""The run loop's garbage-collector settings are the run's alone."""

from __future__ import annotations

import gc
import threading

import pytest

from manetd.sim.collector import GC_GEN0_THRESHOLD, few_collections


def test_the_loop_collects_rarely_and_leaves_the_collector_as_it_found_it() -> None:
    before = gc.get_threshold()
    frozen = gc.get_freeze_count()
    kept = [[k] for k in range(1000)]  # objects older than the loop
    with few_collections():
        assert gc.get_threshold() == (GC_GEN0_THRESHOLD, *before[1:])
        assert gc.get_freeze_count() >= frozen + len(kept)  # never walked by a collection
        start = gc.get_stats()[0]["collections"]
        young = [[k] for k in range(10 * before[0])]  # ten default thresholds' worth
        assert gc.get_stats()[0]["collections"] - start <= 1
        del young
    assert gc.get_threshold() == before and gc.get_freeze_count() == frozen
    with pytest.raises(RuntimeError), few_collections():
        raise RuntimeError("a run that fails")
    assert gc.get_threshold() == before and gc.get_freeze_count() == frozen


def test_runs_that_overlap_in_threads_leave_the_collector_to_the_last() -> None:
    before = gc.get_threshold()
    inner_done = threading.Event()
    outer_in = threading.Event()
    seen: list[tuple[int, int, int]] = []

    def inner() -> None:
        outer_in.wait()
        with few_collections():
            pass
        seen.append(gc.get_threshold())  # the other run is still turning
        inner_done.set()

    t = threading.Thread(target=inner)
    t.start()
    with few_collections():
        outer_in.set()
        inner_done.wait(10.0)
        t.join(10.0)
        assert seen == [(GC_GEN0_THRESHOLD, *before[1:])]
    assert gc.get_threshold() == before
