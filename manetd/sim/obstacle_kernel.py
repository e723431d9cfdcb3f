"""The laser's obstacle extraction of all robots of a tick as loop kernels (compiled by
:mod:`manetd.sim.jit`; the blind-sector memory before it: :mod:`manetd.sim.memory_kernel`).

The robot path is the numpy code of :mod:`manetd.hw.obstacles` (the daemon needs no
compiler); this is the same arithmetic
in the same order, one loop per step instead of a few dozen numpy calls on a few
hundred returns each (the calls, not the returns, made ~80 % of the simulator's
obstacle stage: bench ``sim``, "per scan_to_obstacles"). Rules and units are those
modules' (m, rad, s); each function below names the numpy one it stands for.
``tests/sim/test_obstacle_kernel.py`` checks that both give the same obstacles and the
same memory, bit for bit, over a corridor run and random scans.

Two places cannot be bit for bit in principle, and never differed in those tests:
items of the same sort key (numpy's ``argsort`` does not say which comes first; here
the earlier one), and the end-point fit of a run by run
(:mod:`manetd.sim.endpoint_fit_kernel`, whose docstring says why).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.endpoint_fit_kernel import fit_segments
from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.intp]


@compiled
def _stable_order(scan: IntArray, value: FloatArray, one_scan: bool) -> IntArray:
    """:func:`manetd.hw.obstacles._by_scan_then`: by ``scan``, then by ``value`` (the
    same float key, sorted stably: the one order a stable sort gives)."""
    n = value.size
    key = np.empty(n)
    top = value[0] if n else 0.0
    for i in range(n):
        top = max(top, value[i])
    for i in range(n):
        key[i] = value[i] if one_scan else scan[i] * (top + 1.0) + value[i]
    order = np.empty(n, dtype=np.intp)
    for i in range(n):
        order[i] = i
    spare = np.empty(n, dtype=np.intp)
    width = 1
    while width < n:  # bottom-up merge sort: equal keys keep their order
        for lo in range(0, n, 2 * width):
            mid, hi = min(lo + width, n), min(lo + 2 * width, n)
            i, j = lo, mid
            for k in range(lo, hi):
                if j < hi and (i >= mid or key[order[j]] < key[order[i]]):
                    spare[k] = order[j]
                    j += 1
                else:
                    spare[k] = order[i]
                    i += 1
        order, spare = spare, order
        width *= 2
    return order


@compiled
def _counts(scan: IntArray, ns: int) -> IntArray:
    """Items of each of ``ns`` scans (``np.bincount``)."""
    cnt = np.zeros(ns, dtype=np.intp)
    for s in scan:
        cnt[s] += 1
    return cnt


@compiled
def _starts_of(cnt: IntArray) -> IntArray:
    """Where each scan's items start when they are in scan order (``cumsum - cnt``)."""
    out = np.empty(cnt.size, dtype=np.intp)
    total = 0
    for s in range(cnt.size):
        out[s] = total
        total += cnt[s]
    return out


@compiled
def extract_obstacles(filled: FloatArray, angles: FloatArray, start: IntArray, pz: FloatArray,
                      max_range_m: float, min_range_m: float, mount: FloatArray, gap_m: float,
                      tol_m: float, max_obstacles: int) -> tuple[FloatArray, IntArray]:
    """:func:`manetd.hw.obstacles.scans_to_obstacles` of the scans ``filled`` (S, m),
    beam angles ``angles`` (m,), scan ``s`` read from beam ``start[s]`` round to the one
    before it (:func:`opening_starts`), taken at poses ``pz`` (rows ``x, y, theta``).
    Returns the obstacles as rows ``x1, y1, x2, y2`` (m), scan by scan, closest first,
    and how many each scan has."""
    ns = filled.shape[0]
    xw, yw, dist, scan, n = _world_returns(filled, angles, start, pz, max_range_m, min_range_m, mount)
    counts = np.zeros(ns, dtype=np.intp)
    if max_obstacles <= 0 or n == 0:
        return np.empty((0, 4)), counts
    starts, ends, run_min = _runs(xw, yw, dist, scan, n, gap_m)
    run_scan = scan[starts]
    sel_first, sel_last, n_sel, rest, n_rest = _first_runs(starts, ends, run_min, run_scan, ns,
                                                           max_obstacles)
    px = np.empty(ns)
    py = np.empty(ns)
    for s in range(ns):
        px[s], py[s] = pz[s, 0], pz[s, 1]
    segs, seg_scan, d = fit_segments(xw, yw, scan, sel_first[:n_sel], sel_last[:n_sel], tol_m, px, py)
    if n_rest:  # then the runs that may still beat a scan's max_obstacles-th segment
        n_more = _nearer_runs(seg_scan, d, starts, ends, run_min, run_scan, rest[:n_rest], ns,
                              max_obstacles, tol_m + 0.5 * gap_m, sel_first, sel_last)
        if n_more:
            segs2, scan2, d2 = fit_segments(xw, yw, scan, sel_first[:n_more], sel_last[:n_more], tol_m,
                                            px, py)
            segs, seg_scan, d = _joined(segs, seg_scan, d, segs2, scan2, d2)
    return _capped(segs, seg_scan, d, max_obstacles, counts), counts


@compiled
def _world_returns(filled: FloatArray, angles: FloatArray, start: IntArray, pz: FloatArray,
                   max_range_m: float, min_range_m: float, mount: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray, IntArray, int]:
    """:func:`manetd.hw.obstacles._world_returns` of the scans ``filled``, scan ``s``
    read from beam ``start[s]``: the world ``x, y`` (m), the distance from the robot
    (m) and the scan of each valid return, in the first ``n`` items, and ``n``."""
    ns, m = filled.shape
    total = ns * m
    xw = np.empty(total)
    yw = np.empty(total)
    dist = np.empty(total)
    scan = np.empty(total, dtype=np.intp)
    off_origin = mount[0] != 0.0 or mount[1] != 0.0
    n = 0
    for s in range(ns):
        sx, sy = pz[s, 0], pz[s, 1]
        if off_origin:
            c, si = math.cos(pz[s, 2]), math.sin(pz[s, 2])
            sx = sx + c * mount[0] - si * mount[1]
            sy = sy + si * mount[0] + c * mount[1]
        for t in range(m):
            b = start[s] + t
            if b >= m:
                b -= m
            v = filled[s, b]
            a = angles[b]
            if v >= min_range_m and v < max_range_m and math.isfinite(a):
                bearing = a + pz[s, 2]
                bearing += mount[2]
                xw[n] = math.cos(bearing) * v + sx
                yw[n] = math.sin(bearing) * v + sy
                dist[n] = v if not off_origin else math.hypot(xw[n] - pz[s, 0], yw[n] - pz[s, 1])
                scan[n] = s
                n += 1
    return xw, yw, dist, scan, n


@compiled
def _runs(xw: FloatArray, yw: FloatArray, dist: FloatArray, scan: IntArray, n: int,
          gap_m: float) -> tuple[IntArray, IntArray, FloatArray]:
    """:func:`manetd.hw.obstacles._runs` of the first ``n`` returns, and each run's
    smallest distance from the robot (m)."""
    gap2 = gap_m * gap_m
    run_at = np.empty(n, dtype=np.intp)
    n_runs = 1
    run_at[0] = 0
    for i in range(1, n):
        ddx = xw[i] - xw[i - 1]
        ddy = yw[i] - yw[i - 1]
        if ddx * ddx + ddy * ddy > gap2 or scan[i] != scan[i - 1]:
            run_at[n_runs] = i
            n_runs += 1
    starts = run_at[:n_runs].copy()
    ends = np.empty(n_runs, dtype=np.intp)
    run_min = np.empty(n_runs)
    for j in range(n_runs):
        e = run_at[j + 1] - 1 if j + 1 < n_runs else n - 1
        ends[j] = e
        lo = dist[starts[j]]
        for i in range(starts[j] + 1, e + 1):
            lo = min(lo, dist[i])
        run_min[j] = lo
    return starts, ends, run_min


@compiled
def _first_runs(starts: IntArray, ends: IntArray, run_min: FloatArray, run_scan: IntArray, ns: int,
                max_obstacles: int) -> tuple[IntArray, IntArray, int, IntArray, int]:
    """The runs :func:`manetd.hw.obstacles._closest_segments` fits first, each scan's
    ``max_obstacles`` closest (their first and last returns, and how many), and the
    others (their indices, and how many)."""
    n_runs = starts.size
    per_scan = _counts(run_scan, ns)
    most = 0
    for s in range(ns):
        most = max(most, per_scan[s])
    sel_first = np.empty(n_runs, dtype=np.intp)
    sel_last = np.empty(n_runs, dtype=np.intp)
    rest = np.empty(n_runs, dtype=np.intp)
    n_sel = n_rest = 0
    if most <= max_obstacles:
        for j in range(n_runs):
            sel_first[j], sel_last[j] = starts[j], ends[j]
        return sel_first, sel_last, n_runs, rest, 0
    order = _stable_order(run_scan, run_min, ns == 1)
    before = _starts_of(per_scan)
    for q in range(n_runs):
        j = order[q]
        if q - before[run_scan[j]] < max_obstacles:
            sel_first[n_sel], sel_last[n_sel] = starts[j], ends[j]
            n_sel += 1
        else:
            rest[n_rest] = j
            n_rest += 1
    return sel_first, sel_last, n_sel, rest, n_rest


@compiled
def _nearer_runs(seg_scan: IntArray, d: FloatArray, starts: IntArray, ends: IntArray,
                 run_min: FloatArray, run_scan: IntArray, rest: IntArray, ns: int, max_obstacles: int,
                 slack: float, out_first: IntArray, out_last: IntArray) -> int:
    """Of the runs ``rest``, those whose bound ``run_min - slack`` (m) beats their
    scan's ``max_obstacles``-th closest segment so far (distances ``d``, m), their
    first and last returns into ``out_first``, ``out_last``; returns how many."""
    o = _stable_order(seg_scan, d, ns == 1)
    cnt = _counts(seg_scan, ns)
    first_i = _starts_of(cnt)
    kth = np.empty(ns)
    for s in range(ns):
        kth[s] = d[o[first_i[s] + max_obstacles - 1]] if cnt[s] >= max_obstacles else math.inf
    n_more = 0
    for j in rest:
        if run_min[j] - slack < kth[run_scan[j]]:
            out_first[n_more], out_last[n_more] = starts[j], ends[j]
            n_more += 1
    return n_more


@compiled
def _joined(segs: FloatArray, seg_scan: IntArray, d: FloatArray, segs2: FloatArray, scan2: IntArray,
            d2: FloatArray) -> tuple[FloatArray, IntArray, FloatArray]:
    """Two fits' segments, scans and distances, the first's first (``np.concatenate``)."""
    n1, n2 = d.size, d2.size
    all_segs = np.empty((n1 + n2, 4))
    all_scan = np.empty(n1 + n2, dtype=np.intp)
    all_d = np.empty(n1 + n2)
    for j in range(n1 + n2):
        src, sj = (segs, j) if j < n1 else (segs2, j - n1)
        for c in range(4):
            all_segs[j, c] = src[sj, c]
        all_scan[j] = seg_scan[j] if j < n1 else scan2[j - n1]
        all_d[j] = d[j] if j < n1 else d2[j - n1]
    return all_segs, all_scan, all_d


@compiled
def _capped(segs: FloatArray, seg_scan: IntArray, d: FloatArray, max_obstacles: int,
            counts: IntArray) -> FloatArray:
    """The end of :func:`manetd.hw.obstacles.scans_to_obstacles`: the segments' rows
    scan by scan, closest first, at most ``max_obstacles`` each; each scan's number
    into ``counts``."""
    ns = counts.size
    o = _stable_order(seg_scan, d, ns == 1)
    cnt = _counts(seg_scan, ns)
    before = _starts_of(cnt)
    rows = np.empty((o.size, 4))
    k = 0
    for q in range(o.size):
        j = o[q]
        if q - before[seg_scan[j]] < max_obstacles:
            for c in range(4):
                rows[k, c] = segs[j, c]
            k += 1
    for s in range(ns):
        counts[s] = min(cnt[s], max_obstacles)
    return rows[:k]
