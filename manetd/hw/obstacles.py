"""Obstacles for the avoidance task from one laser scan (SI units: m, rad).

:func:`scan_to_obstacles` keeps the valid returns of a scan (finite, inside the
sensor's range), puts them in the world frame, splits them into runs of
neighbouring returns (a gap wider than ``gap_m`` starts a new run), simplifies each
run into a polyline by iterative end-point fit (every return lies within ``tol_m``
of its segment; the segment ends are measured returns) and returns the
``max_obstacles`` segments or points closest to the robot. A wall seen across the
whole field of view becomes a few segments, so the Brain's tick stays cheap
whatever the scan holds.

Frames: ``angles_rad`` are the beam angles in the sensor frame (counter-clockwise
from the sensor's forward axis, REP 103); ``mount`` is the sensor's pose in the
robot frame (default: at the robot's origin, looking forward); ``pose`` is the
robot's pose in the world frame.
"""

from __future__ import annotations

import math

import numpy as np

from manetd.geometry import FloatArray, Obstacle, Pose, closest_point_on_segment

#: URG-04LX maximum range (m): PP ``DMAX`` 5600 mm.
URG_MAX_RANGE_M = 5.6
#: URG-04LX minimum range (m): PP ``DMIN`` 20 mm; shorter values are error codes.
URG_MIN_RANGE_M = 0.02


def scan_to_obstacles(
    ranges_m: FloatArray,
    angles_rad: FloatArray,
    pose: Pose,
    max_range_m: float = URG_MAX_RANGE_M,
    *,
    min_range_m: float = URG_MIN_RANGE_M,
    mount: Pose | None = None,
    gap_m: float = 0.15,
    tol_m: float = 0.05,
    max_obstacles: int = 16,
) -> list[Obstacle]:
    """The closest obstacles (world frame) seen in one scan, closest first.

    Parameters
    ----------
    ranges_m:
        Range of each beam (m), shape (n,). ``nan``/``inf`` (no return, error
        code) and values outside ``[min_range_m, max_range_m)`` are ignored.
    angles_rad:
        Beam angle of each range in the sensor frame (rad), shape (n,), in scan
        order (increasing or decreasing, neighbouring beams next to each other).
    pose:
        Robot pose in the world frame (m, rad).
    max_range_m, min_range_m:
        Valid returns satisfy ``min_range_m <= r < max_range_m`` (m).
    mount:
        Sensor pose in the robot frame (m, rad); ``None`` = robot origin, forward.
    gap_m:
        Two neighbouring returns farther apart than this (m) belong to different
        obstacles.
    tol_m:
        Largest distance (m) of a return from the segment that stands for it.
    max_obstacles:
        How many obstacles to return at most (the closest to the robot).

    Returns
    -------
    list[Obstacle]
        Segments (and points, for isolated returns) sorted by distance to the
        robot position, at most ``max_obstacles``.
    """
    r = np.asarray(ranges_m, dtype=np.float64).ravel()
    a = np.asarray(angles_rad, dtype=np.float64).ravel()
    if r.shape != a.shape:
        raise ValueError(f"ranges_m has {r.shape[0]} values but angles_rad {a.shape[0]}")
    if max_obstacles <= 0:
        return []
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(r) & np.isfinite(a) & (r >= min_range_m) & (r < max_range_m)
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return []
    m = mount if mount is not None else Pose(0.0, 0.0, 0.0)
    rv = r[idx]
    av = a[idx] + m.theta_rad
    # sensor -> robot frame
    xr = m.x_m + rv * np.cos(av)
    yr = m.y_m + rv * np.sin(av)
    # robot -> world frame
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    xw = pose.x_m + c * xr - s * yr
    yw = pose.y_m + s * xr + c * yr

    # Runs: consecutive valid returns (no invalid beam between them is fine: a
    # missing return does not make an opening) closer than gap_m to each other.
    step = np.hypot(np.diff(xw), np.diff(yw))
    breaks = np.flatnonzero(step > gap_m) + 1
    starts = np.concatenate(([0], breaks))
    ends = np.concatenate((breaks, [idx.size]))  # exclusive
    dist = np.hypot(xw - pose.x_m, yw - pose.y_m)
    run_min = np.minimum.reduceat(dist, starts)
    # A segment of a run lies within sqrt(tol^2 + (gap/2)^2) of the run's returns, so
    # it is no closer than run_min - slack: runs are fitted closest first, and the
    # rest skipped once max_obstacles are closer than that bound.
    slack = tol_m + 0.5 * gap_m
    order = np.argsort(run_min, kind="stable")
    found: list[tuple[float, tuple[float, float, float, float]]] = []
    for ri in order.tolist():
        if len(found) >= max_obstacles:
            found.sort(key=lambda f: f[0])
            del found[max_obstacles:]
            if found[-1][0] <= float(run_min[ri]) - slack:
                break
        segs: list[tuple[float, float, float, float]] = []
        _fit_polyline(xw, yw, int(starts[ri]), int(ends[ri]) - 1, tol_m, segs)
        for seg in segs:
            cx, cy = closest_point_on_segment(pose.x_m, pose.y_m, *seg)
            found.append((math.hypot(cx - pose.x_m, cy - pose.y_m), seg))
    found.sort(key=lambda f: f[0])
    return [Obstacle(*seg) for _, seg in found[:max_obstacles]]


def _fit_polyline(
    x: FloatArray, y: FloatArray, i0: int, i1: int, tol_m: float,
    out: list[tuple[float, float, float, float]],
) -> None:
    """Iterative end-point fit of points ``i0..i1`` (inclusive) into segments
    appended to ``out``; a single point becomes a point obstacle."""
    if i1 == i0:
        out.append((float(x[i0]), float(y[i0]), float(x[i0]), float(y[i0])))
        return
    stack = [(i0, i1)]
    pieces: list[tuple[int, int]] = []
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            pieces.append((a, b))
            continue
        dx, dy = x[b] - x[a], y[b] - y[a]
        length = math.hypot(dx, dy)
        px = x[a + 1:b] - x[a]
        py = y[a + 1:b] - y[a]
        d = np.abs(px * dy - py * dx) / length if length > 0.0 else np.hypot(px, py)
        k = int(np.argmax(d))
        if d[k] <= tol_m:
            pieces.append((a, b))
        else:
            split = a + 1 + k
            stack.append((split, b))
            stack.append((a, split))
    pieces.sort()
    for a, b in pieces:
        out.append((float(x[a]), float(y[a]), float(x[b]), float(y[b])))
