"""A small simulation for localization tests: an L-shaped corridor with door
recesses, a robot driving it, a URG-like laser (682 steps over ~240 deg) and
odometry drawn from the documented noise model (m, rad)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from manetd.geometry import FloatArray, Pose, distance_to_segments, raycast, wrap_angle
from manetd.loc.ekf import LineEkf, UpdateReport
from manetd.loc.health import LocHealth
from manetd.loc.metrics import PoseErrorStats
from manetd.loc.odometry import compose, relative_delta, sample_noisy_delta
from manetd.loc.params import LocParams
from manetd.worldmap import WorldMap

URG_ANGLES = np.array([(s - 384) * 2.0 * math.pi / 1024.0 for s in range(44, 726)])


def _wall_with_recesses(start: tuple[float, float], end: tuple[float, float],
                        recesses: list[tuple[float, float]], depth: float,
                        outward: tuple[float, float]) -> list[list[float]]:
    """Walls of a straight wall from ``start`` to ``end`` with rectangular recesses
    (offset along the wall, width) of ``depth`` towards ``outward``."""
    sx, sy = start
    ex, ey = end
    length = math.hypot(ex - sx, ey - sy)
    ux, uy = (ex - sx) / length, (ey - sy) / length
    ox, oy = outward[0] * depth, outward[1] * depth
    walls: list[list[float]] = []
    t = 0.0

    def p(s: float) -> tuple[float, float]:
        return sx + ux * s, sy + uy * s

    for a, w in sorted(recesses):
        a0, a1 = p(a), p(a + w)
        if a > t:
            walls.append([*p(t), *a0])
        walls.append([*a0, a0[0] + ox, a0[1] + oy])
        walls.append([a0[0] + ox, a0[1] + oy, a1[0] + ox, a1[1] + oy])
        walls.append([a1[0] + ox, a1[1] + oy, *a1])
        t = a + w
    if t < length:
        walls.append([*p(t), ex, ey])
    return walls


def corridor_map(leg1_m: float = 30.0, leg2_m: float = 22.0, width_m: float = 2.0) -> WorldMap:
    """An L-shaped corridor: along +x from x=0 for ``leg1_m``, then along +y up to
    ``leg2_m``, ``width_m`` wide, with 1 m wide, 0.4 m deep door recesses at
    irregular spacing on both sides."""
    w = width_m
    x_end = leg1_m
    walls: list[list[float]] = []
    south = [(1.5, 1.0), (6.0, 1.2), (11.5, 1.0), (15.0, 0.9), (21.0, 1.0), (25.5, 1.1)]
    north = [(3.5, 1.0), (9.0, 0.9), (13.5, 1.2), (18.0, 1.0), (23.5, 0.9)]
    east = [(2.5, 1.0), (7.5, 0.9), (11.0, 1.2), (16.0, 1.0)]
    west = [(4.0, 1.0), (9.5, 1.1), (14.0, 0.9), (18.5, 1.0)]
    walls += _wall_with_recesses((0.0, 0.0), (x_end, 0.0), south, 0.4, (0.0, -1.0))
    walls += _wall_with_recesses((0.0, w), (x_end - w, w), north, 0.4, (0.0, 1.0))
    walls += _wall_with_recesses((x_end, 0.0), (x_end, leg2_m), east, 0.4, (1.0, 0.0))
    walls += _wall_with_recesses((x_end - w, w), (x_end - w, leg2_m), west, 0.4, (-1.0, 0.0))
    walls.append([0.0, 0.0, 0.0, w])
    walls.append([x_end - w, leg2_m, x_end, leg2_m])
    return WorldMap("test-corridor", np.asarray(walls, dtype=np.float64))


def corridor_waypoints(leg1_m: float = 30.0, leg2_m: float = 22.0,
                       width_m: float = 2.0) -> list[tuple[float, float]]:
    """A weaving path along the corridor's centre line and round the corner."""
    c = 0.5 * width_m
    xs = leg1_m - c
    pts = [(1.0 + 3.0 * i, c + (0.25 if i % 2 else -0.25)) for i in range(int((xs - 1.0) / 3.0))]
    pts += [(xs - 0.5, c), (xs, c + 1.0)]
    pts += [(xs + (0.25 if i % 2 else -0.25), c + 2.5 + 3.0 * i)
            for i in range(int((leg2_m - c - 3.5) / 3.0))]
    return pts


def true_path(start: Pose, waypoints: list[tuple[float, float]], dt_s: float,
              speed_m_s: float = 0.3) -> list[Pose]:
    """Poses every ``dt_s`` of a unicycle steering to each waypoint in turn."""
    poses = [start]
    p = start
    for wx, wy in waypoints:
        for _ in range(100000):
            dx, dy = wx - p.x_m, wy - p.y_m
            if math.hypot(dx, dy) < 0.15:
                break
            err = wrap_angle(math.atan2(dy, dx) - p.theta_rad)
            w = max(-1.0, min(1.0, 2.0 * err))
            v = speed_m_s if abs(err) < 0.6 else 0.02
            th = p.theta_rad + 0.5 * w * dt_s
            p = Pose(p.x_m + v * dt_s * math.cos(th), p.y_m + v * dt_s * math.sin(th),
                     wrap_angle(p.theta_rad + w * dt_s))
            poses.append(p)
    return poses


def scan(world: WorldMap, pose: Pose, rng: np.random.Generator, params: LocParams,
         bad_frac: float = 0.01) -> FloatArray:
    """A noisy URG-like scan (m) from the laser of a robot at ``pose`` (mounted as
    ``params.laser`` says): Gaussian range noise of the laser
    model, millimetre quantisation, ``bad_frac`` of returns replaced by error codes
    (below 20 mm), NaN or inf; inf where nothing is within range."""
    lz = params.laser
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    sx = pose.x_m + c * lz.mount_x_m - s * lz.mount_y_m
    sy = pose.y_m + s * lz.mount_x_m + c * lz.mount_y_m
    near = world.walls[distance_to_segments(sx, sy, world.walls) <= lz.max_range_m]
    r = raycast(sx, sy, URG_ANGLES + pose.theta_rad + lz.mount_theta_rad, near, lz.max_range_m)
    sig = np.maximum(lz.sigma_range_m, lz.sigma_range_frac * np.where(np.isfinite(r), r, 0.0))
    r = np.round(r + sig * rng.standard_normal(r.shape[0]), 3)
    bad = rng.random(r.shape[0]) < bad_frac
    kinds = rng.integers(0, 3, r.shape[0])
    codes = rng.integers(0, 20, r.shape[0]) / 1000.0
    r = np.where(bad & (kinds == 0), codes, r)
    r = np.where(bad & (kinds == 1), np.nan, r)
    r = np.where(bad & (kinds == 2), np.inf, r)
    return np.asarray(r, dtype=np.float64)


@dataclass
class RunResult:
    """Errors of the filter and of dead reckoning, per-scan reports and health."""

    ekf: PoseErrorStats = field(default_factory=PoseErrorStats)
    dead_reckoning: PoseErrorStats = field(default_factory=PoseErrorStats)
    reports: list[UpdateReport] = field(default_factory=list)
    health: list[LocHealth] = field(default_factory=list)
    truth: list[Pose] = field(default_factory=list)


def run(world: WorldMap, path: list[Pose], seed: int, params: LocParams | None = None,
        odometry_per_scan: int = 2, initial: Pose | None = None,
        initial_cov: FloatArray | None = None,
        kidnap: Callable[[int, Pose], Pose] | None = None) -> RunResult:
    """Drive ``path`` (poses every odometry step), with a scan every
    ``odometry_per_scan`` steps. ``initial`` (default: the true start) seeds the
    filter and dead reckoning; ``kidnap(step, pose)`` may move the true robot."""
    params = params if params is not None else LocParams()
    rng = np.random.default_rng(seed)
    start = initial if initial is not None else path[0]
    ekf = LineEkf(world, start, params, initial_cov)
    dr = start
    res = RunResult()
    truth = path[0]
    offset: Pose | None = None
    for i in range(1, len(path)):
        step = relative_delta(path[i - 1], path[i])
        noisy = sample_noisy_delta(step, params.odometry, rng)
        truth = compose(truth, step) if offset is not None else path[i]
        if kidnap is not None:
            moved = kidnap(i, truth)
            if moved != truth:
                offset = moved
                truth = moved
        ekf.predict_delta(noisy.dx_m, noisy.dy_m, noisy.dtheta_rad)
        dr = compose(dr, noisy)
        if i % odometry_per_scan == 0:
            res.reports.append(ekf.update(scan(world, truth, rng, params), URG_ANGLES))
            res.ekf.add(truth, ekf.pose, ekf.covariance)
            res.dead_reckoning.add(truth, dr)
            res.health.append(ekf.health())
            res.truth.append(truth)
    return res
