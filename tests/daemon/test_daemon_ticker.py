"""Fixed-rate schedule: deadlines on a grid (no drift), overruns and skips counted."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import numpy as np
import pytest

from manetd.daemon.ticker import PeriodStats, Ticker, percentiles


class Clock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_deadlines_stay_on_the_grid_whatever_the_lateness() -> None:
    clock = Clock()
    tk = Ticker(0.05, clock)
    tk.start()
    woke = []
    for k in range(200):
        deadline, skipped = tk.advance(clock.t)
        assert skipped == 0
        assert deadline == pytest.approx(100.0 + k * 0.05, abs=1e-9)
        clock.t = deadline + 0.004 * (k % 7)  # late by up to 24 ms, never a full period
        tk.record(deadline, clock.t)  # what wait() does on waking
        woke.append(clock.t)
        clock.t += 0.01  # work
    # no drift: 200 ticks span 199 periods (+ the last lateness)
    assert woke[-1] - 100.0 == pytest.approx(199 * 0.05 + 0.004 * (199 % 7), abs=1e-9)
    assert tk.stats.overruns == 0 and tk.stats.skipped == 0


def test_overrun_and_skipped_deadlines() -> None:
    clock = Clock(0.0)
    tk = Ticker(0.1, clock)
    tk.start()
    d0, _ = tk.advance(0.0)
    tk.record(d0, 0.0)
    # the tick's work ends at 0.13: past the next deadline (0.1), not the one after
    d1, skipped = tk.advance(0.13)
    assert (d1, skipped, tk.stats.overruns) == (pytest.approx(0.1), 0, 1)
    tk.record(d1, 0.13)
    # the next tick's work ends at 0.55: deadlines 0.2 .. 0.5 passed; run now, due 0.5
    d2, skipped = tk.advance(0.55)
    assert skipped == 3 and d2 == pytest.approx(0.5)
    assert tk.stats.overruns == 2 and tk.stats.skipped == 3
    tk.record(d2, 0.55)
    d3, skipped = tk.advance(0.56)
    assert skipped == 0 and d3 == pytest.approx(0.6)  # back on the original grid


def test_period_stats_ring_keeps_the_latest_window() -> None:
    st = PeriodStats(0.05, window=100)
    rng = np.random.default_rng(1)
    errs = rng.exponential(0.001, 250)
    for k, e in enumerate(errs):
        st.record(k * 0.05, k * 0.05 + e)
    snap = st.snapshot()
    recent = errs[-100:]
    assert np.allclose(st.errors_s(), recent, rtol=0, atol=1e-12)
    assert snap.period_error_p50_s == pytest.approx(np.percentile(recent, 50))
    assert snap.period_error_p99_s == pytest.approx(np.percentile(recent, 99))
    assert snap.period_error_max_s == pytest.approx(recent.max())
    assert snap.rate_hz == pytest.approx(20.0, rel=0.01)
    assert snap.ticks == 250 and snap.window == 100


def test_percentiles_are_numpys_without_loading_numpy_ma() -> None:
    rng = np.random.default_rng(2)
    for n in (1, 2, 3, 99, 100, 101, 1200):
        for _ in range(20):
            errs = rng.exponential(0.001, n)
            assert percentiles(errs, (50.0, 99.0)) == [float(v) for v in np.percentile(errs, [50.0, 99.0])]
    # np.percentile imports numpy.ma (1.1 MB) on its first call; the loop's statistics do not
    code = ("import sys; from manetd.daemon.ticker import PeriodStats; st = PeriodStats(0.05); "
            "[st.record(k * 0.05, k * 0.05 + 1e-4 * (k % 7)) for k in range(300)]; st.snapshot(); "
            "print('numpy.ma' in sys.modules)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == "False", res.stderr


def test_empty_stats_and_bad_periods() -> None:
    snap = PeriodStats(0.05).snapshot()
    assert (snap.ticks, snap.rate_hz, snap.period_error_p99_s) == (0, 0.0, 0.0)
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="period_s"):
            Ticker(bad, Clock())
    with pytest.raises(ValueError, match="finish_s"):
        Ticker(0.05, Clock(), finish_s=0.05)


@pytest.mark.parametrize("finish_s", [0.0, 0.002])
async def test_wait_never_wakes_before_its_deadline(finish_s: float) -> None:
    loop = asyncio.get_running_loop()
    tk = Ticker(0.01, loop.time, finish_s=finish_s)
    tk.start()
    t0 = loop.time()
    for k in range(30):
        now = await tk.wait()
        assert now >= t0 + k * 0.01
    assert tk.stats.ticks == 30
