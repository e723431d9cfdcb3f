"""The end-point fit of :mod:`manetd.hw.endpoint_fit` as loop kernels (compiled by
:mod:`manetd.sim.jit`) for the simulator's obstacle extraction
(:mod:`manetd.sim.obstacle_kernel`): the same arithmetic in the same order, each
function naming the numpy one it stands for (units: m).

Not bit for bit in principle, and never different in ``tests/sim/test_obstacle_kernel.py``:
the fit run by run (:func:`_fit_each_run`) measures its tolerance with Python's
``math.hypot`` on the robot path, whose rounding differs from the C library's, to the
last bit, about once in 200 calls (a split then differs only if a return lies exactly
on the tolerance).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.intp]
_FEW_RUNS = 4
"""As :data:`manetd.hw.endpoint_fit._FEW_RUNS`: up to this many runs are fitted one by one."""


@compiled
def _fit_each_run(x: FloatArray, y: FloatArray, first: IntArray, last: IntArray, tol_m: float,
                  out_a: IntArray, out_b: IntArray) -> int:
    """:func:`manetd.hw.endpoint_fit._fit_each_run`: the pieces' ends into ``out_a``,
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
    """:func:`manetd.hw.endpoint_fit._fit_all_runs` (one pass per level of splitting, the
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
def fit_segments(x: FloatArray, y: FloatArray, scan: IntArray, first: IntArray, last: IntArray,
                 tol_m: float, px: FloatArray, py: FloatArray) -> tuple[FloatArray, IntArray, FloatArray]:
    """:func:`manetd.hw.endpoint_fit.fit_runs` and then the distance of each segment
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
