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
the earlier one), and the end-point fit of a run by run (``_fit_each_run``), whose
tolerance uses Python's ``math.hypot`` (a different rounding from the C library's, to
the last bit, about once in 200 calls: a split then differs only if a return lies
exactly on the tolerance).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.intp]
_FEW_RUNS = 4
"""As :data:`manetd.hw.obstacles._FEW_RUNS`: up to this many runs are fitted one by one."""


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
def _fit_each_run(x: FloatArray, y: FloatArray, first: IntArray, last: IntArray, tol_m: float,
                  out_a: IntArray, out_b: IntArray) -> int:
    """:func:`manetd.hw.obstacles._fit_each_run`: the pieces' ends into ``out_a``,
    ``out_b``; returns how many."""
    k_out = 0
    stack = np.empty((x.size + 2, 2), dtype=np.intp)
    for j in range(first.size):
        stack[0, 0], stack[0, 1] = first[j], last[j]
        top = 1
        while top:
            top -= 1
            a, b = stack[top, 0], stack[top, 1]
            if b - a < 2:
                out_a[k_out], out_b[k_out] = a, b
                k_out += 1
                continue
            dx, dy = x[b] - x[a], y[b] - y[a]
            zero = dx == 0.0 and dy == 0.0
            lim = tol_m if zero else tol_m * math.hypot(dx, dy)
            worst = -1.0
            k = 0
            for i in range(a + 1, b):
                px, py = x[i] - x[a], y[i] - y[a]
                dev = math.hypot(px, py) if zero else abs(px * dy - py * dx)
                if dev > worst:
                    worst, k = dev, i
            if worst <= lim:
                out_a[k_out], out_b[k_out] = a, b
                k_out += 1
            else:
                stack[top, 0], stack[top, 1] = k, b
                stack[top + 1, 0], stack[top + 1, 1] = a, k
                top += 2
    return k_out


@compiled
def _fit_all_runs(x: FloatArray, y: FloatArray, first: IntArray, last: IntArray, tol_m: float,
                  out_a: IntArray, out_b: IntArray) -> int:
    """:func:`manetd.hw.obstacles._fit_all_runs` (one pass per level of splitting, the
    pieces in its order): the pieces' ends into ``out_a``, ``out_b``; returns how many."""
    k_out = 0
    pa, pb = first.copy(), last.copy()
    while pa.size:
        n_long = 0
        for j in range(pa.size):
            if pb[j] - pa[j] < 2:
                out_a[k_out], out_b[k_out] = pa[j], pb[j]
                k_out += 1
            else:
                pa[n_long], pb[n_long] = pa[j], pb[j]
                n_long += 1
        if not n_long:
            break
        at = np.empty(n_long, dtype=np.intp)
        split = np.zeros(n_long, dtype=np.bool_)
        n_split = 0
        for j in range(n_long):
            a, b = pa[j], pb[j]
            xa, ya = x[a], y[a]
            dx, dy = x[b] - xa, y[b] - ya
            length = math.hypot(dx, dy)
            zero = length <= 0.0
            if zero:
                length = 1.0
            c0 = xa * dy - ya * dx
            worst = -1.0
            k = a + 1
            for i in range(a + 1, b):
                cross = math.hypot(x[i] - xa, y[i] - ya) if zero else abs(x[i] * dy - y[i] * dx - c0)
                if cross > worst:
                    worst, k = cross, i
            if worst <= tol_m * length:
                out_a[k_out], out_b[k_out] = a, b
                k_out += 1
            else:
                split[j] = True
                at[n_split] = k
                n_split += 1
        if not n_split:
            break
        na = np.empty(2 * n_split, dtype=np.intp)
        nb = np.empty(2 * n_split, dtype=np.intp)
        q = 0
        for j in range(n_long):
            if split[j]:
                na[q], nb[q] = pa[j], at[q]
                na[n_split + q], nb[n_split + q] = at[q], pb[j]
                q += 1
        pa, pb = na, nb
    return k_out


@compiled
def _fit(x: FloatArray, y: FloatArray, scan: IntArray, first: IntArray, last: IntArray, tol_m: float,
         px: FloatArray, py: FloatArray) -> tuple[FloatArray, IntArray, FloatArray]:
    """:func:`manetd.hw.obstacles._fit_runs` and then the distance of each segment
    from its scan's robot at ``(px, py)`` (:func:`manetd.hw.obstacles._segment_distances`):
    segments (k, 4), their scans, their distances (m)."""
    cap = 0
    for j in range(first.size):
        cap += last[j] - first[j] + 1
    out_a = np.empty(cap, dtype=np.intp)
    out_b = np.empty(cap, dtype=np.intp)
    if first.size <= _FEW_RUNS:
        k = _fit_each_run(x, y, first, last, tol_m, out_a, out_b)
    else:
        k = _fit_all_runs(x, y, first, last, tol_m, out_a, out_b)
    segs = np.empty((k, 4))
    seg_scan = np.empty(k, dtype=np.intp)
    d = np.empty(k)
    for j in range(k):
        a, b = out_a[j], out_b[j]
        x1, y1 = x[a], y[a]
        segs[j, 0], segs[j, 1], segs[j, 2], segs[j, 3] = x1, y1, x[b], y[b]
        s = scan[a]
        seg_scan[j] = s
        ex, ey = x[b] - x1, y[b] - y1
        wx, wy = px[s] - x1, py[s] - y1
        ll = max(ex * ex + ey * ey, 1e-300)
        t = min(max((wx * ex + wy * ey) / ll, 0.0), 1.0)
        d[j] = math.hypot(wx - t * ex, wy - t * ey)
    return segs, seg_scan, d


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
    counts = np.zeros(ns, dtype=np.intp)
    if max_obstacles <= 0 or n == 0:
        return np.empty((0, 4)), counts
    # runs of neighbouring returns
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
    run_scan = scan[starts]
    per_scan = _counts(run_scan, ns)
    one = ns == 1
    most = 0
    for s in range(ns):
        most = max(most, per_scan[s])
    sel_first = np.empty(n_runs, dtype=np.intp)  # the runs fitted first, and the rest
    sel_last = np.empty(n_runs, dtype=np.intp)
    rest = np.empty(n_runs, dtype=np.intp)
    n_sel = n_rest = 0
    if most <= max_obstacles:
        for j in range(n_runs):
            sel_first[j], sel_last[j] = starts[j], ends[j]
        n_sel = n_runs
    else:  # each scan's max_obstacles closest runs first
        order = _stable_order(run_scan, run_min, one)
        before = _starts_of(per_scan)
        for q in range(n_runs):
            j = order[q]
            if q - before[run_scan[j]] < max_obstacles:
                sel_first[n_sel], sel_last[n_sel] = starts[j], ends[j]
                n_sel += 1
            else:
                rest[n_rest] = j
                n_rest += 1
    px = np.empty(ns)
    py = np.empty(ns)
    for s in range(ns):
        px[s], py[s] = pz[s, 0], pz[s, 1]
    segs, seg_scan, d = _fit(xw, yw, scan, sel_first[:n_sel], sel_last[:n_sel], tol_m, px, py)
    if n_rest:  # then the runs that may still beat a scan's max_obstacles-th segment
        o = _stable_order(seg_scan, d, one)
        cnt = _counts(seg_scan, ns)
        first_i = _starts_of(cnt)
        kth = np.empty(ns)
        for s in range(ns):
            kth[s] = d[o[first_i[s] + max_obstacles - 1]] if cnt[s] >= max_obstacles else math.inf
        slack = tol_m + 0.5 * gap_m
        n_more = 0
        for q in range(n_rest):
            j = rest[q]
            if run_min[j] - slack < kth[run_scan[j]]:
                sel_first[n_more], sel_last[n_more] = starts[j], ends[j]
                n_more += 1
        if n_more:
            segs2, scan2, d2 = _fit(xw, yw, scan, sel_first[:n_more], sel_last[:n_more], tol_m, px, py)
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
            segs, seg_scan, d = all_segs, all_scan, all_d
    o = _stable_order(seg_scan, d, one)
    cnt = _counts(seg_scan, ns)
    before = _starts_of(cnt)
    rows = np.empty((o.size, 4))
    k = 0
    for q in range(o.size):  # scan by scan, closest first, at most max_obstacles each
        j = o[q]
        if q - before[seg_scan[j]] < max_obstacles:
            for c in range(4):
                rows[k, c] = segs[j, c]
            k += 1
    for s in range(ns):
        counts[s] = min(cnt[s], max_obstacles)
    return rows[:k], counts
