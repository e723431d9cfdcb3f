"""Obstacles from a scan: validity filter, frames, simplification, ranking."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.geometry import Obstacle, Pose, raycast
from manetd.hw.obstacles import scan_to_obstacles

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
