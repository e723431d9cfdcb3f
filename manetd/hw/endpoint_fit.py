"""Iterative end-point fit of runs of laser returns into segments (SI units: m), the
last step of :func:`manetd.hw.obstacles.scans_to_obstacles`: every return of a run
lies within ``tol_m`` of the segment that stands for it, and the segment ends are
measured returns. :func:`fit_runs` fits a few runs one by one and more all at once,
one pass of array operations per level of splitting.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray

IntArray = npt.NDArray[np.intp]

_FEW_RUNS = 4
"""Up to this many runs are fitted one by one; more, all at once (fewer array calls)."""


def fit_runs(x: FloatArray, y: FloatArray, scan: IntArray, first: IntArray,
             last: IntArray, tol_m: float) -> tuple[FloatArray, IntArray]:
    """Iterative end-point fit of the runs ``first[j]..last[j]`` (inclusive indices
    into ``x, y``) into segments, all runs at once: each pass measures every interior
    return of every open piece against its chord, keeps the pieces whose returns lie
    within ``tol_m`` of it and splits the others at their farthest return (the first
    one, on a tie). A single return becomes a point obstacle.

    Returns the segments (k, 4), rows ``x1, y1, x2, y2`` (m), and the scan of each
    (``scan``: the scan of each return)."""
    if first.size <= _FEW_RUNS:
        a_all, b_all = _fit_each_run(x, y, first.tolist(), last.tolist(), tol_m)
    else:
        a_all, b_all = _fit_all_runs(x, y, first, last, tol_m)
    segs = np.empty((a_all.size, 4))
    segs[:, 0] = x[a_all]
    segs[:, 1] = y[a_all]
    segs[:, 2] = x[b_all]
    segs[:, 3] = y[b_all]
    return segs, scan[a_all]


def _fit_each_run(x: FloatArray, y: FloatArray, first: list[int], last: list[int],
                  tol_m: float) -> tuple[IntArray, IntArray]:
    """End-point fit run by run (cheaper than :func:`_fit_all_runs` for a few runs):
    the end indices of every piece."""
    out_a: list[int] = []
    out_b: list[int] = []
    for i0, i1 in zip(first, last, strict=True):
        stack = [(i0, i1)]
        while stack:
            a, b = stack.pop()
            if b - a < 2:
                out_a.append(a)
                out_b.append(b)
                continue
            dx, dy = float(x[b] - x[a]), float(y[b] - y[a])
            px = x[a + 1:b] - x[a]
            py = y[a + 1:b] - y[a]
            if dx == 0.0 and dy == 0.0:  # a chord of no length: the distance to its end
                dev = np.hypot(px, py)
                lim = tol_m
            else:  # |(P - A) x (B - A)| = distance to the chord * its length
                dev = np.abs(px * dy - py * dx)
                lim = tol_m * math.hypot(dx, dy)
            k = int(dev.argmax())
            if dev[k] <= lim:
                out_a.append(a)
                out_b.append(b)
            else:
                stack.append((a + 1 + k, b))
                stack.append((a, a + 1 + k))
    return np.array(out_a, dtype=np.intp), np.array(out_b, dtype=np.intp)


def _fit_all_runs(x: FloatArray, y: FloatArray, first: IntArray, last: IntArray,
                  tol_m: float) -> tuple[IntArray, IntArray]:
    """End-point fit of all runs at once, one pass per level of splitting: the end
    indices of every piece."""
    done_a: list[IntArray] = []
    done_b: list[IntArray] = []
    pa, pb = first, last
    while pa.size:
        short = pb - pa < 2
        if np.count_nonzero(short):
            done_a.append(pa[short])
            done_b.append(pb[short])
            pa, pb = pa[~short], pb[~short]
            if not pa.size:
                break
        cnt = pb - pa - 1  # interior returns of each piece (>= 1)
        off = cnt.cumsum() - cnt
        pid = np.arange(pa.size).repeat(cnt)
        pts = np.arange(pid.size) + (pa + 1 - off).repeat(cnt)  # interior returns
        xa, ya = x[pa], y[pa]
        dx, dy = x[pb] - xa, y[pb] - ya
        length = np.hypot(dx, dy)
        # |(P - A) x (B - A)| = distance to the chord * its length: the farthest
        # return of a piece is the largest cross product, no division per return
        cross = np.abs(x[pts] * dy[pid] - y[pts] * dx[pid] - (xa * dy - ya * dx)[pid])
        zero = length <= 0.0
        if np.count_nonzero(zero):  # a chord of no length: the distance to its end point
            z = zero[pid]
            cross[z] = np.hypot(x[pts[z]] - xa[pid[z]], y[pts[z]] - ya[pid[z]])
            length[zero] = 1.0
        worst = np.maximum.reduceat(cross, off)
        fit = worst <= tol_m * length
        done_a.append(pa[fit])
        done_b.append(pb[fit])
        split = ~fit
        if not np.count_nonzero(split):
            break
        # the farthest return of each piece to split: the first reaching its maximum
        hit = ((cross == worst[pid]) & split[pid]).nonzero()[0]
        hp = pid[hit]
        lead = np.ones(hp.size, dtype=bool)
        lead[1:] = hp[1:] != hp[:-1]
        at = pts[hit[lead]]
        pa = np.concatenate((pa[split], at))
        pb = np.concatenate((at, pb[split]))
    return np.concatenate(done_a), np.concatenate(done_b)
