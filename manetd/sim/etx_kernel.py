"""The etx_ff timer and ETX shortest paths as loop kernels (compiled by :mod:`manetd.sim.jit`).

A node has a handful of links; numpy costs a few microseconds a call however small
the arrays, and the routing model runs a node's one-second LQ timer or its Dijkstra
on most ticks (sim bench, corridor_realistic: routing stage). What they compute is
documented in :mod:`manetd.sim.etx` and :mod:`manetd.sim.routing`.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

MIN_LQ_BYTE = 25
"""``255 * MINIMAL_USEFUL_LQ`` (0.1), truncated: below it a link is broken."""


@compiled
def link_cost(lq_byte: int, nlq_byte: int) -> float:
    """ETX ``255^2 / (LQ x NLQ)`` of a byte-valued pair, at least 1; ``inf`` when either
    is below :data:`MIN_LQ_BYTE` (broken)."""
    if lq_byte < MIN_LQ_BYTE or nlq_byte < MIN_LQ_BYTE:
        return math.inf
    return max(65025.0 / (lq_byte * nlq_byte), 1.0)


@compiled
def _relevant(cur: int, smooth: int) -> bool:
    """etx_ff's hysteresis: a change of more than a tenth of the smoothed byte, or a
    rise to 255."""
    if smooth < cur:
        return cur == 255 or cur - smooth > smooth // 10
    return smooth > cur and smooth - cur > smooth // 10


@compiled
def lq_tick(j: int, exists: BoolArray, last_hello_s: FloatArray, now_s: float,
            hello_interval_s: float, received: IntArray, total: IntArray, size: IntArray,
            active: IntArray, last_packet_s: FloatArray, lq: IntArray, nlq: IntArray,
            smooth_lq: IntArray, smooth_nlq: IntArray, cost: FloatArray) -> bool:
    """Node ``j``'s one-second etx_ff timer over its link entries ``exists`` (N,): LQ
    from the window, the next bucket, then the hysteresis and costs. Returns whether a
    link cost changed."""
    n = exists.shape[0]
    w = received.shape[2]
    h = hello_interval_s
    for i in range(n):
        if not exists[i]:
            continue
        s = min(size[j, i] + 1, w)
        size[j, i] = s
        rec = 0
        tot = 0
        for b in range(s):
            rec += received[j, i, b]
            tot += total[j, i, b]
        fires = max(math.floor((now_s - last_hello_s[i] - 1.5 * h) / h) + 1.0, 0.0)
        before = max(math.floor((last_packet_s[j, i] - last_hello_s[i] - 1.5 * h) / h) + 1.0,
                     0.0)
        missed = fires - before
        if missed > 1.0:
            interval = math.floor(missed * h)
            rec = 0 if interval > w else (rec * (w - interval)) // w
        lq[j, i] = min(math.floor(255.0 * rec / tot), 255) if tot > 0 else 0
        a = (active[j, i] + 1) % w
        active[j, i] = a
        received[j, i, a] = 0
        total[j, i, a] = 0
    triggered = False
    for i in range(n):
        if exists[i] and (_relevant(lq[j, i], smooth_lq[j, i])
                          or _relevant(nlq[j, i], smooth_nlq[j, i])):
            triggered = True
            break
    if not triggered:
        return False
    changed = False
    for i in range(n):
        if not exists[i]:
            continue
        perfect = smooth_lq[j, i] == 255 and smooth_nlq[j, i] == 255
        if (_relevant(lq[j, i], smooth_lq[j, i]) or _relevant(nlq[j, i], smooth_nlq[j, i])
                or (not perfect and (smooth_lq[j, i] != lq[j, i]
                                     or smooth_nlq[j, i] != nlq[j, i]))):
            smooth_lq[j, i] = lq[j, i]
            smooth_nlq[j, i] = nlq[j, i]
        c = link_cost(smooth_lq[j, i], smooth_nlq[j, i])
        if c != cost[j, i]:
            cost[j, i] = c
            changed = True
    return changed


@compiled
def shortest_paths(m: int, own: FloatArray, topo: FloatArray, dist: FloatArray,
                   nh: IntArray, hops: IntArray) -> None:
    """Dijkstra from ``m``: edges ``m -> x`` cost ``own[x]`` (its links), edges ``o ->
    x`` ``topo[o, x]`` (the TCs it holds); ``inf`` is no edge, and an edge counts only
    when its reverse is known too (olsrd's SPF). Fills ``dist`` (path cost; inf
    unreachable and for ``m``), ``nh`` (first hop, -1) and ``hops`` (-1 unreachable and
    for ``m``); ties go to the lowest index."""
    n = own.shape[0]
    done = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        dist[i] = math.inf
        nh[i] = -1
        hops[i] = -1
    dist[m] = 0.0
    hops[m] = 0
    for _ in range(n):
        u = -1
        best = math.inf
        for i in range(n):
            if not done[i] and dist[i] < best:
                best = dist[i]
                u = i
        if u < 0:
            break
        done[u] = True
        for x in range(n):
            if done[x] or x == m:
                continue
            c = own[x] if u == m else topo[u, x]
            back = topo[x, u]  # x's TC lists u (u == m: lists this node)
            if math.isinf(c) or math.isinf(back):
                continue
            v = dist[u] + c
            if v < dist[x]:
                dist[x] = v
                nh[x] = x if u == m else nh[u]
                hops[x] = hops[u] + 1
    hops[m] = -1
    dist[m] = math.inf
