"""The olsrd routing model's hellos and TC floods as loop kernels (compiled by
:mod:`manetd.sim.jit`).

:func:`hear_hello` is what one hello does to its receivers' link state,
:func:`sense_neighbours` every node's symmetric neighbour set from that state,
:func:`tc_hop` one hop of a TC flood and :func:`store_tc` what the flood leaves in its
receivers' topology: the logic of :class:`manetd.sim.routing.LinkStateRouting`'s numpy
code (a dozen calls a hello or a hop, each a few microseconds however few the nodes)
as one loop each. The random draws stay with the caller, so a seed draws what it drew
before.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@compiled
def hear_hello(s: int, draws: FloatArray, q_row: FloatArray, now_s: float, hold_s: float,
               heard_last: FloatArray, heard_count: IntArray, sym: BoolArray, fresh: BoolArray,
               listed: BoolArray) -> IntArray:
    """Node ``s``'s hello at ``now_s`` (s): node ``j`` receives it when ``draws[j] <
    q_row[j]`` (not ``s`` itself). Each receiver's count of ``s``'s hellos goes up by
    one if it heard ``s`` within ``hold_s`` (s) before, else starts at 1; its last
    heard time becomes ``now_s``; and ``s`` lists it (symmetric) if ``s`` heard it
    within ``hold_s``. Returns the receivers (ascending); ``fresh[k]`` and
    ``listed[k]`` say, for receiver ``k`` of them, that it had heard ``s`` lately and
    that ``s`` lists it."""
    n = draws.size
    rx = np.empty(n, dtype=np.int64)
    k = 0
    for j in range(n):
        if j != s and draws[j] < q_row[j]:
            rx[k] = j
            k += 1
    for i in range(k):
        j = rx[i]
        f = now_s - heard_last[j, s] <= hold_s
        fresh[i] = f
        heard_count[j, s] = heard_count[j, s] + 1 if f else 1
        heard_last[j, s] = now_s
    for i in range(k):  # s lists j if s heard j within the hold time
        j = rx[i]
        li = now_s - heard_last[s, j] <= hold_s
        listed[i] = li
        sym[j, s] = li
    return rx[:k]


@compiled
def sense_neighbours(now_s: float, detect: int, hold_s: float, heard_last: FloatArray,
                     heard_count: IntArray, sym: BoolArray, neighbours: BoolArray,
                     dirty: BoolArray) -> float:
    """Every node's symmetric neighbours at ``now_s`` (s), in place in ``neighbours``
    (``[j, i]``: ``detect`` hellos of ``i`` counted, the last within ``hold_s``, and
    ``i`` listing ``j``); a node whose set changed is marked in ``dirty``. Returns when
    the first of them expires (s; inf: none)."""
    n = neighbours.shape[0]
    first = math.inf
    for j in range(n):
        changed = False
        for i in range(n):
            last = heard_last[j, i]
            nb = heard_count[j, i] >= detect and now_s - last <= hold_s and sym[j, i]
            if nb != neighbours[j, i]:
                changed = True
                neighbours[j, i] = nb
            if nb and last < first:
                first = last
        if changed:
            dirty[j] = True
    return first + hold_s + 1e-9 if first < math.inf else math.inf


@compiled
def tc_hop(draws: FloatArray, frontier: IntArray, q: FloatArray, neighbours: BoolArray,
           got: BoolArray) -> IntArray:
    """One hop of a TC flood: every node ``frontier[k]`` rebroadcasts, node ``x`` hears
    that copy when ``draws[k, x] < q[frontier[k], x]`` and accepts it from a symmetric
    neighbour only (``neighbours[x, frontier[k]]``). The nodes that take the message
    for the first time (not in ``got``) are added to ``got`` and returned, ascending:
    the next frontier."""
    n = got.size
    new = np.zeros(n, dtype=np.bool_)
    for k in range(frontier.size):
        f = frontier[k]
        for x in range(n):
            if not got[x] and draws[k, x] < q[f, x] and neighbours[x, f]:
                new[x] = True
    out = np.empty(n, dtype=np.int64)
    c = 0
    for x in range(n):
        if new[x]:
            got[x] = True
            out[c] = x
            c += 1
    return out[:c]


@compiled
def store_tc(rx: IntArray, o: int, adv: BoolArray, cost: FloatArray, topo: BoolArray,
             topo_cost: FloatArray, topo_exp: FloatArray, expires_s: float, dirty: BoolArray) -> None:
    """Each receiver ``m`` in ``rx`` of ``o``'s TC now holds ``o``'s advertised links
    ``adv`` (``topo[m, o]``) with their ``cost`` (``topo_cost[m, o]``; an empty
    ``cost``: hop count, no costs kept) until ``expires_s`` (s); a receiver whose entry
    for ``o`` changed is marked in ``dirty``."""
    n = adv.size
    with_cost = cost.size > 0
    for i in range(rx.size):
        m = rx[i]
        differs = False
        for x in range(n):
            if topo[m, o, x] != adv[x]:
                differs = True
                topo[m, o, x] = adv[x]
            if with_cost and topo_cost[m, o, x] != cost[x]:
                differs = True
                topo_cost[m, o, x] = cost[x]
        topo_exp[m, o] = expires_s
        if differs:
            dirty[m] = True


@compiled
def expire_topology(now_s: float, topo_exp: FloatArray, topo: BoolArray, topo_cost: FloatArray,
                    dirty: BoolArray) -> None:
    """Drop every TC entry ``[m, o]`` whose hold ended before ``now_s`` (s): its links
    (and costs, if ``topo_cost`` holds any) go, its expiry becomes inf and its holder
    ``m`` is marked in ``dirty``."""
    n = topo_exp.shape[0]
    with_cost = topo_cost.size > 0
    for m in range(n):
        for o in range(n):
            if topo_exp[m, o] < now_s:
                for x in range(n):
                    topo[m, o, x] = False
                    if with_cost:
                        topo_cost[m, o, x] = math.inf
                topo_exp[m, o] = math.inf
                dirty[m] = True


@compiled
def least(a: FloatArray) -> float:
    """The smallest item of ``a`` (any shape; nan if one is nan, inf if empty): what
    ``np.minimum.reduce(a, axis=None)`` gives, without its few microseconds a call."""
    best = math.inf
    for v in a.ravel():
        if v != v:
            return math.nan
        if v < best:
            best = v
    return best
