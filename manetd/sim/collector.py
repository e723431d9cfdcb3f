"""The garbage collector's settings while a simulation's loop turns.

A tick allocates thousands of short-lived objects (beacons, tuples, obstacles:
swarm50's 50 robots make ~800 obstacles a tick alone); with Python's default
young-generation threshold (700 allocations) the collector ran several times a tick,
each time walking every young object, and the objects that outlive a tick (the
Brains' tables, the trace) made the older generations' collections ever longer.
swarm50 ran ~9 % faster without it; the corridor's few nodes see no difference.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import contextmanager

GC_GEN0_THRESHOLD = 50_000
"""Allocations between two young-generation collections while a run's loop turns
(Python's default: 700). Reference cycles are still collected, less often."""


_lock = threading.Lock()
_depth = [0]
"""Runs inside :func:`few_collections` (a Dask worker may turn several in threads):
the first sets the collector, the last puts it back."""
_saved: list[tuple[tuple[int, int, int], bool]] = []


@contextmanager
def few_collections() -> Iterator[None]:
    """A run's loop with the garbage collector's young generation collected every
    :data:`GC_GEN0_THRESHOLD` allocations and what exists before it (the scenario, the
    map, the Brains) frozen out of every collection (unless something froze objects
    before: then the freeze is left as it is); both undone after the last such loop."""
    with _lock:
        if _depth[0] == 0:
            threshold = gc.get_threshold()
            freeze = gc.get_freeze_count() == 0
            if freeze:
                gc.collect()
                gc.freeze()
            gc.set_threshold(GC_GEN0_THRESHOLD, *threshold[1:])
            _saved.append((threshold, freeze))
        _depth[0] += 1
    try:
        yield
    finally:
        with _lock:
            _depth[0] -= 1
            if _depth[0] == 0:
                threshold, freeze = _saved.pop()
                gc.set_threshold(*threshold)
                if freeze:
                    gc.unfreeze()
