"""Hop-count shortest paths as one loop kernel (compiled by :mod:`manetd.sim.jit`).

The routing model (:mod:`manetd.sim.routing`, metric ``hop_count``) recomputes a
node's table from its own view whenever that view changes: with many robots, a few
hundred breadth-first searches a simulated second, each a dozen numpy calls per
level (about half a millisecond for 100 nodes in a chain; compiled, microseconds).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@compiled
def hop_paths(m: int, own: BoolArray, topo: BoolArray, nh: IntArray, hops: IntArray) -> None:
    """Breadth-first hop counts from ``m`` over its view: edges ``m -> x`` where
    ``own[x]`` (its symmetric neighbours), edges ``o -> x`` where ``topo[o, x]`` (the
    TCs it holds; row ``m`` is not read), never back into ``m``. Fills ``nh`` (first
    hop, -1 unreachable and for ``m``) and ``hops`` (-1 likewise). A node reached at a
    level takes the first hop of the lowest-index node of the level before that links
    to it."""
    n = own.shape[0]
    visited = np.zeros(n, dtype=np.bool_)
    frontier = np.empty(n, dtype=np.int64)
    found = np.empty(n, dtype=np.int64)
    for i in range(n):
        nh[i] = -1
        hops[i] = -1
    visited[m] = True
    size = 0
    for x in range(n):
        if own[x] and x != m:
            frontier[size] = x
            size += 1
            nh[x] = x
            hops[x] = 1
            visited[x] = True
    level = 1
    while size:
        level += 1
        count = 0
        for x in range(n):
            if visited[x]:
                continue
            for k in range(size):
                f = frontier[k]
                if topo[f, x]:
                    nh[x] = nh[f]
                    hops[x] = level
                    found[count] = x
                    count += 1
                    break
        for k in range(count):
            visited[found[k]] = True
            frontier[k] = found[k]
        size = count
