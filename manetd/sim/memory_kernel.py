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
    ns = rr.shape[0]
    sp = _travel_and_sensors(rr, rob, pz, odometer, last_xy, has_pose, mount, n_bins, out)
    row_of = _filled(odometer.size, -1)
    for s in range(ns):
        row_of[rob[s]] = s
    cap = owner.size + ns * kept.size
    new_owner = np.empty(cap, dtype=np.intp)
    new_pts = np.empty((cap, 4))
    c_out, n_mine = _others_points(owner, pts, row_of, new_owner, new_pts)
    if n_bins and n_mine:
        best, best_dist = _closest_per_beam(owner, pts, row_of, rob, sp, now_s, odometer, sign, last,
                                            width, n_bins, bin_rad, reach_m, min_range_m, max_age_s,
                                            max_travel_m)
        n = rr.shape[1]
        for key in range(ns * n_bins):  # the closest of each pseudo-beam, in beam order
            j = best[key]
            if j >= 0:
                r = key // n_bins
                out[r, n + key - r * n_bins] = best_dist[key]
                new_owner[c_out] = rob[r]
                for c in range(4):
                    new_pts[c_out, c] = pts[j, c]
                c_out += 1
    c_out = _edge_points(rr, rob, sp, now_s, odometer, kept, kept_angles, reach_m, min_range_m,
                         new_owner, new_pts, c_out)
    return new_owner[:c_out].copy(), new_pts[:c_out].copy()


@compiled
def _travel_and_sensors(rr: FloatArray, rob: IntArray, pz: FloatArray, odometer: FloatArray,
                        last_xy: FloatArray, has_pose: BoolArray, mount: FloatArray, n_bins: int,
                        out: FloatArray) -> FloatArray:
    """:meth:`manetd.hw.obstacle_memory.ObstacleMemory._travel`, the scans ``rr`` into
    ``out`` with ``n_bins`` pseudo-beams of ``nan`` after each, and the sensor poses
    (rows ``x, y, theta``, world frame: m, rad)."""
    ns, n = rr.shape
    sp = np.empty((ns, 3))
    for s in range(ns):
        i = rob[s]
        moved = math.hypot(pz[s, 0] - last_xy[i, 0], pz[s, 1] - last_xy[i, 1])
        odometer[i] += moved * (1.0 if has_pose[i] else 0.0)
        last_xy[i, 0] = pz[s, 0]
        last_xy[i, 1] = pz[s, 1]
        has_pose[i] = True
        sp[s, 0], sp[s, 1], sp[s, 2] = pz[s, 0], pz[s, 1], pz[s, 2]
        if mount[0] != 0.0 or mount[1] != 0.0:
            c, si = math.cos(pz[s, 2]), math.sin(pz[s, 2])
            sp[s, 0] = sp[s, 0] + c * mount[0] - si * mount[1]
            sp[s, 1] = sp[s, 1] + si * mount[0] + c * mount[1]
        if mount[2] != 0.0:
            sp[s, 2] = sp[s, 2] + mount[2]
        for b in range(n):
            out[s, b] = rr[s, b]
        for b in range(n, n + n_bins):
            out[s, b] = np.nan
    return sp


@compiled
def _others_points(owner: IntArray, pts: FloatArray, row_of: IntArray, new_owner: IntArray,
                   new_pts: FloatArray) -> tuple[int, int]:
    """The points of the robots that did not scan (``row_of`` < 0) into ``new_owner``,
    ``new_pts``, in order; returns how many, and how many the others have."""
    c_out = 0
    n_mine = 0
    for j in range(owner.size):
        if row_of[owner[j]] < 0:
            new_owner[c_out] = owner[j]
            for c in range(4):
                new_pts[c_out, c] = pts[j, c]
            c_out += 1
        else:
            n_mine += 1
    return c_out, n_mine


@compiled
def _closest_per_beam(owner: IntArray, pts: FloatArray, row_of: IntArray, rob: IntArray,
                      sp: FloatArray, now_s: float, odometer: FloatArray, sign: float, last: float,
                      width: float, n_bins: int, bin_rad: float, reach_m: float, min_range_m: float,
                      max_age_s: float, max_travel_m: float) -> tuple[IntArray, FloatArray]:
    """:meth:`manetd.hw.obstacle_memory.ObstacleMemory._recall`'s choice: per pseudo-beam
    (scan ``r``'s beam ``b`` at ``r * n_bins + b``) the remembered point closest to
    scan ``r``'s sensor at ``sp[r]`` (-1: none) and its distance (m)."""
    ns = rob.size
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
        mid = sp[s, 2] + last + sign * 0.5 * width
        mid_x[s], mid_y[s] = math.cos(mid), math.sin(mid)
    in_view = math.cos(0.5 * width) - 1e-9
    for j in range(owner.size):
        r = row_of[owner[j]]
        if r < 0:
            continue
        dx = pts[j, 0] - sp[r, 0]
        dy = pts[j, 1] - sp[r, 1]
        dist = math.hypot(dx, dy)
        if not (dist < reach_m and dist >= min_range_m and now_s - pts[j, 2] <= max_age_s
                and odometer[rob[r]] - pts[j, 3] <= max_travel_m
                and dx * mid_x[r] + dy * mid_y[r] >= in_view * dist):
            continue
        rel = (sign * (math.atan2(dy, dx) - sp[r, 2] - last)) % _TWO_PI
        if not (rel > 0.0 and rel < width):
            continue
        key = r * n_bins + min(int(rel / bin_rad), n_bins - 1)
        sort_key = key + dist * inv_reach  # as the numpy code's one float sort
        if best[key] < 0 or sort_key < best_key[key]:
            best[key] = j
            best_key[key] = sort_key
            best_dist[key] = dist
    return best, best_dist


@compiled
def _edge_points(rr: FloatArray, rob: IntArray, sp: FloatArray, now_s: float, odometer: FloatArray,
                 kept: IntArray, kept_angles: FloatArray, reach_m: float, min_range_m: float,
                 new_owner: IntArray, new_pts: FloatArray, c_out: int) -> int:
    """:meth:`manetd.hw.obstacle_memory.ObstacleMemory._edge_points` into ``new_owner``,
    ``new_pts`` from item ``c_out`` on; returns the items then held."""
    for s in range(rr.shape[0]):  # remember the returns near the edges of the view
        for q in range(kept.size):
            v = rr[s, kept[q]]
            if v >= min_range_m and v < reach_m:
                bearing = kept_angles[q] + sp[s, 2]
                new_owner[c_out] = rob[s]
                new_pts[c_out, 0] = sp[s, 0] + v * math.cos(bearing)
                new_pts[c_out, 1] = sp[s, 1] + v * math.sin(bearing)
                new_pts[c_out, 2] = now_s
                new_pts[c_out, 3] = odometer[rob[s]]
                c_out += 1
    return c_out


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
