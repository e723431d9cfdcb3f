"""Obstacles from a scan: validity filter, frames, simplification, ranking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.geometry import Obstacle, Pose, raycast
from manetd.hw.obstacles import scan_to_obstacles, scans_to_obstacles

URG_ANGLES = (np.arange(44, 726) - 384) * 2 * math.pi / 1024


def _dist(o: Obstacle, x: float, y: float) -> float:
    cx, cy = o.closest_point(x, y)
    return math.hypot(cx - x, cy - y)


def test_wall_in_front_becomes_one_segment_in_world_frame() -> None:
    # Robot at (2, 1) facing +y; a wall y = 2 (1 m ahead) from x = 0 to 4.
    pose = Pose(2.0, 1.0, math.pi / 2)
    walls = np.array([[0.0, 2.0, 4.0, 2.0]])
    ranges = raycast(pose.x_m, pose.y_m, URG_ANGLES + pose.theta_rad, walls, 5.6)
    obs = scan_to_obstacles(ranges, URG_ANGLES, pose)
    assert len(obs) == 1
    o = obs[0]
    assert abs(o.y1_m - 2.0) < 1e-9 and abs(o.y2_m - 2.0) < 1e-9
    assert abs(_dist(o, pose.x_m, pose.y_m) - 1.0) < 1e-9
    assert min(o.x1_m, o.x2_m) < 0.5 and max(o.x1_m, o.x2_m) > 3.5


def test_invalid_returns_are_ignored() -> None:
    pose = Pose(0.0, 0.0, 0.0)
    ranges = np.full(URG_ANGLES.shape, np.inf)
    ranges[100] = np.nan
    ranges[200] = 0.019  # below DMIN: an error code turned into metres
    ranges[300] = 5.6  # at max range: no echo
    ranges[400] = -1.0
    assert scan_to_obstacles(ranges, URG_ANGLES, pose) == []
    ranges[341] = 0.5  # step 385, 0.35 deg left of forward
    obs = scan_to_obstacles(ranges, URG_ANGLES, pose)
    assert len(obs) == 1
    assert obs[0].x1_m == obs[0].x2_m and obs[0].y1_m == obs[0].y2_m
    assert abs(obs[0].x1_m - 0.5 * math.cos(URG_ANGLES[341])) < 1e-12


def test_mount_offset_and_heading() -> None:
    # Sensor 0.1 m ahead of the axle; robot heading -pi/2 at (1, 1).
    pose = Pose(1.0, 1.0, -math.pi / 2)
    ranges = np.array([0.4])
    angles = np.array([0.0])
    (o,) = scan_to_obstacles(ranges, angles, pose, mount=Pose(0.1, 0.0, 0.0))
    assert abs(o.x1_m - 1.0) < 1e-12 and abs(o.y1_m - 0.5) < 1e-12


def test_closest_first_and_capped() -> None:
    pose = Pose(0.0, 0.0, 0.0)
    n = 40
    angles = np.linspace(-1.5, 1.5, n)
    ranges = np.where(np.arange(n) % 2 == 0, 1.0 + np.arange(n) * 0.05, np.inf)
    obs = scan_to_obstacles(ranges, angles, pose, gap_m=0.01, max_obstacles=5)
    assert len(obs) == 5
    d = [_dist(o, 0.0, 0.0) for o in obs]
    assert d == sorted(d)
    assert abs(d[0] - 1.0) < 1e-12


def test_shape_mismatch_is_an_error() -> None:
    try:
        scan_to_obstacles(np.ones(3), np.ones(4), Pose(0, 0, 0))
    except ValueError as exc:
        assert "angles_rad" in str(exc)
    else:
        raise AssertionError("no error")


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.one_of(st.floats(0.0, 7.0), st.just(math.inf), st.just(math.nan)),
             min_size=1, max_size=200),
    st.floats(-math.pi, math.pi),
)
def test_every_valid_return_is_covered(ranges_l: list[float], theta: float) -> None:
    ranges = np.array(ranges_l)
    angles = np.linspace(-2.0, 2.0, ranges.size)
    pose = Pose(0.3, -0.2, theta)
    obs = scan_to_obstacles(ranges, angles, pose, max_obstacles=10_000, tol_m=0.03)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= 0.02) & (ranges < 5.6)
    assert (len(obs) == 0) == (not valid.any())
    for r, a in zip(ranges[valid], angles[valid], strict=True):
        x = pose.x_m + r * math.cos(a + theta)
        y = pose.y_m + r * math.sin(a + theta)
        assert min(_dist(o, x, y) for o in obs) <= 0.03 + 1e-9
    assert len(obs) <= int(valid.sum())


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.05, 6.0), min_size=1, max_size=300), st.integers(1, 20))
def test_capped_result_is_the_closest_of_all(ranges_l: list[float], cap: int) -> None:
    ranges = np.array(ranges_l)
    angles = np.linspace(-2.0, 2.0, ranges.size)
    pose = Pose(0.0, 0.0, 0.0)
    full = scan_to_obstacles(ranges, angles, pose, max_obstacles=100_000)
    capped = scan_to_obstacles(ranges, angles, pose, max_obstacles=cap)
    want = sorted(_dist(o, 0.0, 0.0) for o in full)[:cap]
    got = [_dist(o, 0.0, 0.0) for o in capped]
    assert got == sorted(got)
    np.testing.assert_allclose(got, want, atol=1e-12)


def _reference(ranges: np.ndarray, angles: np.ndarray, pose: Pose, gap_m: float = 0.15,
               tol_m: float = 0.05) -> list[tuple[float, tuple[float, float, float, float]]]:
    """Plain-Python end-point fit of every run, uncapped: (distance, segment) pairs."""
    pts = [(pose.x_m + r * math.cos(a + pose.theta_rad), pose.y_m + r * math.sin(a + pose.theta_rad))
           for r, a in zip(ranges.tolist(), angles.tolist(), strict=True)
           if math.isfinite(r) and 0.02 <= r < 5.6]
    runs: list[list[tuple[float, float]]] = []
    for p in pts:
        if runs and math.dist(runs[-1][-1], p) <= gap_m:
            runs[-1].append(p)
        else:
            runs.append([p])
    out = []

    def fit(run: list[tuple[float, float]], i: int, j: int) -> None:
        (ax, ay), (bx, by) = run[i], run[j]
        ll = math.hypot(bx - ax, by - ay)
        far, k = -1.0, -1
        for m in range(i + 1, j):
            px, py = run[m]
            d = (abs((px - ax) * (by - ay) - (py - ay) * (bx - ax)) / ll if ll > 0
                 else math.hypot(px - ax, py - ay))
            if d > far:
                far, k = d, m
        if k < 0 or far <= tol_m:
            o = Obstacle(ax, ay, bx, by)
            out.append((_dist(o, pose.x_m, pose.y_m), (ax, ay, bx, by)))
        else:
            fit(run, i, k)
            fit(run, k, j)

    for run in runs:
        fit(run, 0, len(run) - 1)
    return sorted(out)


def _room_scan(rng: np.random.Generator) -> tuple[np.ndarray, Pose]:
    """A URG scan in a 6 x 4 m room with a few round robots, from a random pose."""
    from manetd.geometry import raycast_circles
    walls = np.array([[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0], [2, 1, 3, 2.5]], float)
    pose = Pose(float(rng.uniform(0.5, 5.5)), float(rng.uniform(0.5, 3.5)), float(rng.uniform(-3, 3)))
    bodies = rng.uniform((0.3, 0.3), (5.7, 3.7), (6, 2))
    bodies = bodies[np.hypot(bodies[:, 0] - pose.x_m, bodies[:, 1] - pose.y_m) > 0.2]
    ang = URG_ANGLES + pose.theta_rad
    r = np.minimum(raycast(pose.x_m, pose.y_m, ang, walls, 5.6),
                   raycast_circles(pose.x_m, pose.y_m, ang, bodies, 0.06, 5.6))
    r = r + rng.normal(0.0, 0.01, r.shape)
    r[rng.random(r.shape) < 0.05] = np.nan  # error codes
    return r, pose


@pytest.mark.parametrize("seed", range(12))
def test_matches_a_plain_python_end_point_fit(seed: int) -> None:
    """The vectorised fit gives the segments of the textbook recursive one, and the
    capped result is its closest max_obstacles."""
    rng = np.random.default_rng(seed)
    ranges, pose = _room_scan(rng)
    ref = _reference(ranges, URG_ANGLES, pose)
    full = scan_to_obstacles(ranges, URG_ANGLES, pose, max_obstacles=100_000)
    got = sorted((_dist(o, pose.x_m, pose.y_m), (o.x1_m, o.y1_m, o.x2_m, o.y2_m)) for o in full)
    assert len(got) == len(ref)
    np.testing.assert_allclose([g[1] for g in got], [r[1] for r in ref], atol=1e-9)
    capped = scan_to_obstacles(ranges, URG_ANGLES, pose)
    np.testing.assert_allclose([_dist(o, pose.x_m, pose.y_m) for o in capped],
                               [d for d, _ in ref[:16]], atol=1e-9)


def test_many_scans_at_once_equal_each_scan_alone() -> None:
    rng = np.random.default_rng(7)
    scans = [_room_scan(rng) for _ in range(9)]
    ranges = np.array([r for r, _ in scans])
    ranges[0] = np.inf  # scans without a single return
    ranges[3] = np.inf
    ranges[8, :600] = np.inf
    poses = [p for _, p in scans]
    mount = Pose(0.03, -0.01, 0.1)
    for cap in (1, 5, 16, 1000):
        batch = scans_to_obstacles(ranges, URG_ANGLES, poses, mount=mount, max_obstacles=cap)
        assert batch[0] == [] and batch[3] == []
        for k in range(len(scans)):
            alone = scan_to_obstacles(ranges[k], URG_ANGLES, poses[k], mount=mount,
                                      max_obstacles=cap)
            assert batch[k] == alone


def test_many_scans_shape_errors() -> None:
    with pytest.raises(ValueError, match="poses"):
        scans_to_obstacles(np.ones((2, 4)), np.zeros(4), [Pose(0, 0, 0)])
    with pytest.raises(ValueError, match="angles_rad"):
        scans_to_obstacles(np.ones((2, 4)), np.zeros(3), [Pose(0, 0, 0)] * 2)


def test_each_scan_may_have_its_own_beam_order() -> None:
    """Angles (S, n): row s in scan s's order (a scan turned to start elsewhere) gives
    what that scan gives alone."""
    walls = np.array([[0.0, 2.0, 4.0, 2.0], [-1.0, -1.0, -1.0, 3.0]])
    poses = [Pose(2.0, 1.0, math.pi / 2), Pose(0.0, 0.5, math.pi)]
    rows = [raycast(p.x_m, p.y_m, URG_ANGLES + p.theta_rad, walls, 5.6) for p in poses]
    turned = np.roll(URG_ANGLES, 200)
    ranges = np.stack([rows[0], np.roll(rows[1], 200)])
    angles = np.stack([URG_ANGLES, turned])
    got = scans_to_obstacles(ranges, angles, poses)
    assert got[0] == scan_to_obstacles(rows[0], URG_ANGLES, poses[0])
    alone = scan_to_obstacles(np.roll(rows[1], 200), turned, poses[1])
    assert got[1] == alone and alone
