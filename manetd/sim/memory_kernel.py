"""The blind-sector memory of all robots of a tick as loop kernels (compiled by
:mod:`manetd.sim.jit`): remembering and filling in the sector behind the laser
(:func:`fill_memory`), and turning a filled scan to start at an opening
(:func:`opening_starts`); the obstacle extraction after it is
:mod:`manetd.sim.obstacle_kernel`.

The robot path is the numpy code of :mod:`manetd.hw.obstacle_memory` (the daemon needs
no compiler); this is the same arithmetic in the same order, one loop per step instead
of a few dozen numpy calls. Rules and units are that module's (m, rad, s); each
function below names the numpy one it stands for. ``tests/sim/test_obstacle_kernel.py``
checks that both give the same memory and obstacles, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

_TWO_PI = 2.0 * math.pi


@compiled
def fill_memory(rr: FloatArray, rob: IntArray, pz: FloatArray, now_s: float, owner: IntArray,
                pts: FloatArray, odometer: FloatArray, last_xy: FloatArray, has_pose: BoolArray,
                kept: IntArray, kept_angles: FloatArray, sign: float, last: float, width: float,
                n_bins: int, bin_rad: float, reach_m: float, min_range_m: float, max_age_s: float,
                max_travel_m: float, mount: FloatArray, out: FloatArray) -> tuple[IntArray, FloatArray]:
    """:meth:`manetd.hw.obstacle_memory.ObstacleMemory.fill` after its checks.

    ``rr`` (S, n) the scans of robots ``rob`` at poses ``pz`` (rows ``x, y, theta``);
    ``owner``/``pts`` the remembered points (columns ``x, y, t_seen, odometer``);
    ``odometer``, ``last_xy``, ``has_pose``: per robot, updated here; ``kept``,
    ``kept_angles``, ``sign``, ``last``, ``width``, ``n_bins``, ``bin_rad``: the beam
    layout's blind sector; ``mount`` the sensor pose (x, y, theta) in the robot frame.
    Writes the filled scans into ``out`` (S, n + n_bins); returns the new memory."""
    ns, n = rr.shape
    sx = np.empty(ns)
    sy = np.empty(ns)
    sth = np.empty(ns)
    for s in range(ns):
        i = rob[s]
        moved = math.hypot(pz[s, 0] - last_xy[i, 0], pz[s, 1] - last_xy[i, 1])
        odometer[i] += moved * (1.0 if has_pose[i] else 0.0)
        last_xy[i, 0] = pz[s, 0]
        last_xy[i, 1] = pz[s, 1]
        has_pose[i] = True
        sx[s], sy[s], sth[s] = pz[s, 0], pz[s, 1], pz[s, 2]
        if mount[0] != 0.0 or mount[1] != 0.0:
            c, si = math.cos(pz[s, 2]), math.sin(pz[s, 2])
            sx[s] = sx[s] + c * mount[0] - si * mount[1]
            sy[s] = sy[s] + si * mount[0] + c * mount[1]
        if mount[2] != 0.0:
            sth[s] = sth[s] + mount[2]
        for b in range(n):
            out[s, b] = rr[s, b]
        for b in range(n, n + n_bins):
            out[s, b] = np.nan
    row_of = _filled(odometer.size, -1)
    for s in range(ns):
        row_of[rob[s]] = s
    n_pts = owner.size
    cap = n_pts + ns * kept.size
    new_owner = np.empty(cap, dtype=np.intp)
    new_pts = np.empty((cap, 4))
    c_out = 0
    n_mine = 0
    for j in range(n_pts):  # the robots that did not scan keep theirs, in order
        if row_of[owner[j]] < 0:
            new_owner[c_out] = owner[j]
            for c in range(4):
                new_pts[c_out, c] = pts[j, c]
            c_out += 1
        else:
            n_mine += 1
    if n_bins and n_mine:
        best = _filled(ns * n_bins, -1)
        best_key = np.empty(ns * n_bins)
        best_dist = np.empty(ns * n_bins)
        inv_reach = 1.0 / reach_m
        # the blind sector's middle direction (world frame) per scan: a point more
        # than half its width (and a margin far above rounding) off it is in view,
        # dropped without its bearing (the exact test below decides the others)
        mid_x = np.empty(ns)
        mid_y = np.empty(ns)
        for s in range(ns):
            mid = sth[s] + last + sign * 0.5 * width
            mid_x[s], mid_y[s] = math.cos(mid), math.sin(mid)
        in_view = math.cos(0.5 * width) - 1e-9
        for j in range(n_pts):
            r = row_of[owner[j]]
            if r < 0:
                continue
            dx = pts[j, 0] - sx[r]
            dy = pts[j, 1] - sy[r]
            dist = math.hypot(dx, dy)
            if not (dist < reach_m and dist >= min_range_m and now_s - pts[j, 2] <= max_age_s
                    and odometer[rob[r]] - pts[j, 3] <= max_travel_m
                    and dx * mid_x[r] + dy * mid_y[r] >= in_view * dist):
                continue
            rel = (sign * (math.atan2(dy, dx) - sth[r] - last)) % _TWO_PI
            if not (rel > 0.0 and rel < width):
                continue
            key = r * n_bins + min(int(rel / bin_rad), n_bins - 1)
            sort_key = key + dist * inv_reach  # as the numpy code's one float sort
            if best[key] < 0 or sort_key < best_key[key]:
                best[key] = j
                best_key[key] = sort_key
                best_dist[key] = dist
        for key in range(ns * n_bins):  # the closest of each pseudo-beam, in beam order
            j = best[key]
            if j >= 0:
                r = key // n_bins
                out[r, n + key - r * n_bins] = best_dist[key]
                new_owner[c_out] = rob[r]
                for c in range(4):
                    new_pts[c_out, c] = pts[j, c]
                c_out += 1
    for s in range(ns):  # remember the returns near the edges of the view
        for q in range(kept.size):
            v = rr[s, kept[q]]
            if v >= min_range_m and v < reach_m:
                bearing = kept_angles[q] + sth[s]
                new_owner[c_out] = rob[s]
                new_pts[c_out, 0] = sx[s] + v * math.cos(bearing)
                new_pts[c_out, 1] = sy[s] + v * math.sin(bearing)
                new_pts[c_out, 2] = now_s
                new_pts[c_out, 3] = odometer[rob[s]]
                c_out += 1
    return new_owner[:c_out].copy(), new_pts[:c_out].copy()


@compiled
def opening_starts(filled: FloatArray, min_range_m: float, reach_m: float) -> IntArray:
    """:meth:`manetd.hw.obstacle_memory.ObstacleMemory._from_an_opening`: per filled
    scan, the beam it is turned to start at (its first beam without a return, when it
    has returns on both sides of its first beam; else 0)."""
    ns, m = filled.shape
    start = np.zeros(ns, dtype=np.intp)
    for s in range(ns):
        e0, e1 = filled[s, 0], filled[s, m - 1]
        if e0 >= min_range_m and e0 < reach_m and e1 >= min_range_m and e1 < reach_m:
            for b in range(m):
                v = filled[s, b]
                if not (v >= min_range_m and v < reach_m):
                    start[s] = b
                    break
    return start


@compiled
def _filled(n: int, value: int) -> IntArray:
    """``n`` integers of ``value``."""
    out = np.empty(n, dtype=np.intp)
    for i in range(n):
        out[i] = value
    return out
