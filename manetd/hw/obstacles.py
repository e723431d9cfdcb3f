"""Obstacles for the avoidance task from laser scans (SI units: m, rad).

:func:`scan_to_obstacles` keeps the valid returns of a scan (finite, inside the
sensor's range), puts them in the world frame, splits them into runs of
neighbouring returns (a gap wider than ``gap_m`` starts a new run), simplifies each
run into a polyline by iterative end-point fit (:mod:`manetd.hw.endpoint_fit`: every
return lies within ``tol_m`` of its segment; the segment ends are measured returns)
and returns the
``max_obstacles`` segments or points closest to the robot. A wall seen across the
whole field of view becomes a few segments, so the Brain's tick stays cheap
whatever the scan holds.

:func:`scans_to_obstacles` does the same for several scans (several robots, or one
robot's backlog) in one vector pass: :func:`scan_to_obstacles` is its one-scan case,
so the daemon and the simulator run the same code. Every step is an array operation
over all returns of all scans (the end-point fit splits every open piece of every
run in one pass per level), so the cost is a few dozen numpy calls per call, not
per run.

Frames: ``angles_rad`` are the beam angles in the sensor frame (counter-clockwise
from the sensor's forward axis, REP 103); ``mount`` is the sensor's pose in the
robot frame (default: at the robot's origin, looking forward); ``pose`` is the
robot's pose in the world frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import repeat

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray, Obstacle, Pose
from manetd.hw.endpoint_fit import fit_runs

#: URG-04LX maximum range (m): PP ``DMAX`` 5600 mm.
URG_MAX_RANGE_M = 5.6
#: URG-04LX minimum range (m): PP ``DMIN`` 20 mm; shorter values are error codes.
URG_MIN_RANGE_M = 0.02
#: Default reach (m) of the obstacles the daemon and the simulator extract
#: (``control.obstacle_range_m``, scenario ``laser.obstacle_range_m``): three times the
#: Brain's default ``wall_threshold_m`` (0.5 m), inside which its wall avoidance acts;
#: farther returns never move the robot and would only cost extraction time.
OBSTACLE_RANGE_M = 1.5
#: Default gap (m) between neighbouring returns that starts a new obstacle.
GAP_M = 0.15
#: Default largest distance (m) of a return from the segment that stands for it.
TOL_M = 0.05

IntArray = npt.NDArray[np.intp]

_new_tuple = tuple.__new__

def scan_to_obstacles(
    ranges_m: FloatArray,
    angles_rad: FloatArray,
    pose: Pose,
    max_range_m: float = URG_MAX_RANGE_M,
    *,
    min_range_m: float = URG_MIN_RANGE_M,
    mount: Pose | None = None,
    gap_m: float = GAP_M,
    tol_m: float = TOL_M,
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
    return scans_to_obstacles(r[None, :], a, [pose], max_range_m, min_range_m=min_range_m,
                              mount=mount, gap_m=gap_m, tol_m=tol_m,
                              max_obstacles=max_obstacles)[0]


def scans_to_obstacles(
    ranges_m: FloatArray,
    angles_rad: FloatArray,
    poses: Sequence[Pose],
    max_range_m: float = URG_MAX_RANGE_M,
    *,
    min_range_m: float = URG_MIN_RANGE_M,
    mount: Pose | None = None,
    gap_m: float = GAP_M,
    tol_m: float = TOL_M,
    max_obstacles: int = 16,
) -> list[list[Obstacle]]:
    """:func:`scan_to_obstacles` of each of S scans at once: ``ranges_m`` (S, n), row
    ``s`` taken at ``poses[s]``, every scan with the same beam ``angles_rad`` (n,), or
    each with its own (``angles_rad`` (S, n), row ``s`` in scan ``s``'s beam order), and
    the same sensor ``mount``. Returns one list per scan, equal to what
    :func:`scan_to_obstacles` returns for that scan alone.

    The steps: the valid returns in the world frame (:func:`_world_returns`), their
    runs (:func:`_runs`), the segments of the runs that may be among a scan's closest
    (:func:`_closest_segments`), and those segments ordered and capped."""
    rr, a, own_angles = _checked_scans(ranges_m, angles_rad, len(poses))
    ns = rr.shape[0]
    out: list[list[Obstacle]] = [[] for _ in range(ns)]
    if max_obstacles <= 0 or ns == 0:
        return out
    m = mount if mount is not None else Pose(0.0, 0.0, 0.0)
    returns = _world_returns(rr, a, own_angles, poses, m, min_range_m, max_range_m)
    if returns is None:
        return out
    xw, yw, scan, dist, pz = returns
    starts, ends = _runs(xw, yw, scan, gap_m, ns > 1)
    segs, seg_scan, d = _closest_segments(xw, yw, scan, dist, starts, ends, pz, tol_m, gap_m,
                                          max_obstacles)
    o = _by_scan_then(seg_scan, d, ns == 1)
    cnt = np.bincount(seg_scan, minlength=ns)
    if int(np.maximum.reduce(cnt)) > max_obstacles:
        o = o[np.arange(o.size) - (cnt.cumsum() - cnt)[seg_scan[o]] < max_obstacles]
    return obstacles_by_scan(segs[o], np.minimum(cnt, max_obstacles).tolist())


def _checked_scans(ranges_m: FloatArray, angles_rad: FloatArray,
                   n_poses: int) -> tuple[FloatArray, FloatArray, bool]:
    """:func:`scans_to_obstacles`' scans checked against their beam angles and their
    ``n_poses`` poses (``ValueError`` naming what is wrong): the ranges (S, n), the
    angles flat ((n,), or (S * n,) with the scans' own angles) and whether each scan
    has its own."""
    rr = np.asarray(ranges_m, dtype=np.float64)
    a = np.asarray(angles_rad, dtype=np.float64)
    own_angles = a.ndim == 2  # each scan its own beam angles
    if own_angles and a.shape != rr.shape:
        raise ValueError(f"ranges_m has shape {rr.shape} but angles_rad {a.shape}")
    a = a.reshape(-1) if own_angles else a.ravel()
    if rr.ndim != 2 or (not own_angles and rr.shape[1] != a.shape[0]):
        raise ValueError(f"ranges_m has shape {rr.shape} but angles_rad {a.shape[0]} values")
    if n_poses != rr.shape[0]:
        raise ValueError(f"ranges_m has {rr.shape[0]} scans but poses {n_poses}")
    return rr, a, own_angles


def _world_returns(rr: FloatArray, a: FloatArray, own_angles: bool, poses: Sequence[Pose], m: Pose,
                   min_range_m: float, max_range_m: float
                   ) -> tuple[FloatArray, FloatArray, IntArray, FloatArray, FloatArray] | None:
    """The valid returns of the scans ``rr`` (finite beam angle, ``min_range_m <= r <
    max_range_m``), scan by scan in beam order, seen from sensor mount ``m``: their
    world ``x, y`` (m), their scan, their distance from the robot (m), and the poses
    as rows ``x, y, theta``; None when there is none."""
    # nan compares False: no need to test finiteness of the ranges
    valid = rr >= min_range_m
    valid &= rr < max_range_m
    if np.count_nonzero(np.isfinite(a)) < a.size:
        valid &= np.isfinite(a).reshape(rr.shape) if own_angles else np.isfinite(a)
    # the valid returns, scan by scan in beam order: everything after works on them
    # only (a scan holds a few hundred at most within an obstacle range of metres)
    flat = valid.reshape(-1).nonzero()[0]  # (a 1-D nonzero is several times cheaper)
    if flat.size == 0:
        return None
    n_beams = rr.shape[1]
    scan = flat // n_beams
    beam = flat - scan * n_beams
    pz = np.array([(p.x_m, p.y_m, p.theta_rad) for p in poses], dtype=np.float64)
    sx, sy = pz[:, 0], pz[:, 1]  # sensor position (world frame)
    if m.x_m != 0.0 or m.y_m != 0.0:
        c, s = np.cos(pz[:, 2]), np.sin(pz[:, 2])
        sx = sx + c * m.x_m - s * m.y_m
        sy = sy + s * m.x_m + c * m.y_m
    rv = rr.reshape(-1)[flat]
    bearing = (a[flat] if own_angles else a[beam]) + pz[scan, 2]  # world-frame beam direction (rad)
    bearing += m.theta_rad
    xw = np.cos(bearing)
    xw *= rv
    xw += sx[scan]
    yw = np.sin(bearing)
    yw *= rv
    yw += sy[scan]
    # sensor at the robot's origin: the range is the distance
    dist = rv if m.x_m == 0.0 and m.y_m == 0.0 else np.hypot(xw - pz[:, 0][scan], yw - pz[:, 1][scan])
    return xw, yw, scan, dist, pz


def _runs(xw: FloatArray, yw: FloatArray, scan: IntArray, gap_m: float,
          many_scans: bool) -> tuple[IntArray, IntArray]:
    """Runs: consecutive valid returns ``xw, yw`` (m) of a scan (no invalid beam
    between them is fine: a missing return does not make an opening) closer than
    ``gap_m`` (m). Returns the first and the last (inclusive) return of each."""
    ddx = xw[1:] - xw[:-1]
    ddy = yw[1:] - yw[:-1]
    ddx *= ddx
    ddy *= ddy
    ddx += ddy
    brk = ddx > gap_m * gap_m
    if many_scans:  # a new scan starts a run
        brk |= scan[1:] != scan[:-1]
    starts = np.concatenate(([True], brk)).nonzero()[0]
    ends = np.concatenate((starts[1:] - 1, [scan.size - 1]))  # inclusive
    return starts, ends


def _closest_segments(xw: FloatArray, yw: FloatArray, scan: IntArray, dist: FloatArray,
                      starts: IntArray, ends: IntArray, pz: FloatArray, tol_m: float, gap_m: float,
                      max_obstacles: int) -> tuple[FloatArray, IntArray, FloatArray]:
    """The segments of the runs ``starts..ends`` that may be among their scan's
    ``max_obstacles`` closest to its robot (at ``pz``'s rows ``x, y, theta``), each
    return ``dist`` (m) from it: segments (k, 4), their scans, their distances (m).

    A segment of a run lies within sqrt(tol^2 + (gap/2)^2) of the run's returns, so
    it is no closer than run_min - slack: each scan's max_obstacles closest runs are
    fitted first, then only the runs whose bound beats that scan's
    max_obstacles-th closest segment so far (the capped result is exact)."""
    ns = pz.shape[0]
    run_min = np.minimum.reduceat(dist, starts)
    run_scan = scan[starts]
    per_scan = np.bincount(run_scan, minlength=ns)
    if int(np.maximum.reduce(per_scan)) <= max_obstacles:
        sel, rest = np.arange(starts.size), starts[:0]
    else:
        order = _by_scan_then(run_scan, run_min, ns == 1)
        rank = np.arange(order.size) - (per_scan.cumsum() - per_scan)[run_scan[order]]
        first = rank < max_obstacles
        sel, rest = order[first], order[~first]
    px, py = pz[:, 0], pz[:, 1]
    segs, seg_scan = fit_runs(xw, yw, scan, starts[sel], ends[sel], tol_m)
    d = _segment_distances(px[seg_scan], py[seg_scan], segs)
    if rest.size:
        o = _by_scan_then(seg_scan, d, ns == 1)
        cnt = np.bincount(seg_scan, minlength=ns)
        first_i = cnt.cumsum() - cnt
        kth = np.full(ns, np.inf)
        full = cnt >= max_obstacles
        kth[full] = d[o[first_i[full] + max_obstacles - 1]]
        more = rest[run_min[rest] - (tol_m + 0.5 * gap_m) < kth[run_scan[rest]]]
        if more.size:
            segs2, scan2 = fit_runs(xw, yw, scan, starts[more], ends[more], tol_m)
            segs = np.concatenate((segs, segs2))
            seg_scan = np.concatenate((seg_scan, scan2))
            d = np.concatenate((d, _segment_distances(px[scan2], py[scan2], segs2)))
    return segs, seg_scan, d


def obstacles_by_scan(rows: FloatArray, counts: list[int]) -> list[list[Obstacle]]:
    """The obstacles of each scan from ``rows`` (``x1, y1, x2, y2``, m) that hold
    ``counts[s]`` rows of scan ``s``, scan after scan."""
    # Obstacle(*row) without the named tuple's Python-level __new__ frame, the rows
    # taken by zip from the columns (a quarter less than a comprehension over rows:
    # the simulator's 50 robots make ~800 a tick, bench sim)
    obs = list(map(_new_tuple, repeat(Obstacle), zip(*rows.T.tolist(), strict=True)))
    if len(counts) == 1:
        return [obs]
    out: list[list[Obstacle]] = [[] for _ in counts]
    lo = 0
    for k, c_k in enumerate(counts):
        if c_k:
            out[k] = obs[lo:lo + c_k]
            lo += c_k
    return out


def obstacle_range_problem(range_m: float, wall_threshold_m: float) -> str | None:
    """What is wrong with extracting obstacles within ``range_m`` (m) for a Brain whose
    wall avoidance acts within ``wall_threshold_m`` (m), or None: the range must cover
    the threshold, or the robot would not see the walls it has to keep away from."""
    if range_m < wall_threshold_m:
        return (f"{range_m} m is shorter than brain.wall_threshold_m ({wall_threshold_m} m): "
                "walls the avoidance must act on would not be seen")
    return None


def _by_scan_then(scan: IntArray, value: FloatArray, one_scan: bool) -> IntArray:
    """Order of the items by ``scan``, then by ``value`` (finite, >= 0) within a scan."""
    if one_scan or scan.size == 0:
        return value.argsort(kind="stable")
    return (scan * (float(np.maximum.reduce(value)) + 1.0) + value).argsort(kind="stable")


def _segment_distances(px: FloatArray, py: FloatArray, segs: FloatArray) -> FloatArray:
    """Distance (m) from point ``(px[k], py[k])`` to segment row ``k`` (``x1, y1, x2,
    y2``) of ``segs``; a zero-length segment is its point."""
    x1, y1 = segs[:, 0], segs[:, 1]
    ex, ey = segs[:, 2] - x1, segs[:, 3] - y1
    wx, wy = px - x1, py - y1
    ll = np.maximum(ex * ex + ey * ey, 1e-300)  # w . e = 0 on a point: t = 0
    t = np.minimum(np.maximum((wx * ex + wy * ey) / ll, 0.0), 1.0)
    return np.asarray(np.hypot(wx - t * ex, wy - t * ey), dtype=np.float64)
