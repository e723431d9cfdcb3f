"""Point velocity -> unicycle -> wheels: kinematics, saturation, configuration."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from manetd.control import (
    DriveGeometry,
    point_to_unicycle,
    point_velocity_to_wheels,
    saturate,
    unicycle_to_wheels,
    wheels_to_unicycle,
)
from manetd.yamlconf import ConfigError, build

speed = st.floats(-2.0, 2.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi)
R, L, W_MAX = 0.0205, 0.0885, 0.3 / 0.0205


@settings(max_examples=300, deadline=None)
@given(speed, speed, st.floats(0.01, 1.0))
def test_saturate_keeps_direction_and_bounds_speed(vx: float, vy: float, v_max: float) -> None:
    sx, sy = saturate(vx, vy, v_max)
    n = math.hypot(vx, vy)
    assert math.hypot(sx, sy) <= v_max * (1 + 1e-12)
    if n <= v_max:
        assert (sx, sy) == (vx, vy)
    else:
        assert math.hypot(sx, sy) == pytest.approx(v_max, rel=1e-12)
        assert sx * vy - sy * vx == pytest.approx(0.0, abs=1e-12 * n)  # parallel
        assert sx * vx + sy * vy > 0  # same sense


def test_saturate_default_is_the_papers_limit() -> None:
    assert saturate(3.0, 4.0) == pytest.approx((0.12, 0.16))


@pytest.mark.parametrize(
    ("args", "what"),
    [
        ((float("nan"), 0.0, 0.2), "not finite"),
        ((0.0, float("inf"), 0.2), "not finite"),
        ((1.0, 0.0, 0.0), "> 0"),
    ],
)
def test_saturate_rejects_bad_input(args: tuple[float, float, float], what: str) -> None:
    with pytest.raises(ValueError, match=what):
        saturate(*args)


@settings(max_examples=300, deadline=None)
@given(speed, speed, angle, st.floats(0.01, 0.2))
def test_unicycle_moves_the_lookahead_point_as_asked(vx: float, vy: float, theta: float, b: float) -> None:
    """The look-ahead point p + b (cos th, sin th) moves with
    v (cos th, sin th) + b w (-sin th, cos th), which must equal (vx, vy)."""
    v, w = point_to_unicycle(vx, vy, theta, b)
    px_dot = v * math.cos(theta) - b * w * math.sin(theta)
    py_dot = v * math.sin(theta) + b * w * math.cos(theta)
    assert px_dot == pytest.approx(vx, abs=1e-12)
    assert py_dot == pytest.approx(vy, abs=1e-12)


def test_point_to_unicycle_known_values() -> None:
    assert point_to_unicycle(0.1, 0.0, 0.0, 0.05) == pytest.approx((0.1, 0.0))
    # sideways request at heading 0: turn in place towards it (counter-clockwise)
    assert point_to_unicycle(0.0, 0.1, 0.0, 0.05) == pytest.approx((0.0, 2.0))
    with pytest.raises(ValueError, match="lookahead"):
        point_to_unicycle(0.1, 0.0, 0.0, 0.0)


def test_pure_rotation_turns_wheels_opposite_ways() -> None:
    left, right = unicycle_to_wheels(0.0, 1.0, R, L, W_MAX)
    assert left == pytest.approx(-right)
    assert right == pytest.approx(1.0 * L / (2 * R))  # counter-clockwise: right wheel forward
    assert right > 0 > left


def test_straight_motion_turns_both_wheels_alike() -> None:
    left, right = unicycle_to_wheels(0.1, 0.0, R, L, W_MAX)
    assert left == right == pytest.approx(0.1 / R)


@settings(max_examples=300, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-5.0, 5.0))
def test_wheels_forward_kinematics_gives_back_v_w(v: float, w: float) -> None:
    left, right = unicycle_to_wheels(v, w, R, L, 1e9)  # unsaturated
    v2, w2 = wheels_to_unicycle(left, right, R, L)
    assert v2 == pytest.approx(v, abs=1e-12)
    assert w2 == pytest.approx(w, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.floats(-2.0, 2.0), st.floats(-50.0, 50.0), st.floats(1.0, 30.0))
def test_wheel_saturation_keeps_curvature_and_bounds_each_wheel(v: float, w: float, w_max: float) -> None:
    left, right = unicycle_to_wheels(v, w, R, L, w_max)
    assert abs(left) <= w_max * (1 + 1e-12) and abs(right) <= w_max * (1 + 1e-12)
    free_left, free_right = unicycle_to_wheels(v, w, R, L, math.inf)
    v2, w2 = wheels_to_unicycle(left, right, R, L)
    if max(abs(free_left), abs(free_right)) > w_max:
        # the faster wheel runs at the limit, both scaled by the same factor
        assert max(abs(left), abs(right)) == pytest.approx(w_max, rel=1e-12)
        s = max(abs(free_left), abs(free_right)) / w_max
        assert v2 == pytest.approx(v / s, rel=1e-9, abs=1e-12)
        assert w2 == pytest.approx(w / s, rel=1e-9, abs=1e-12)
    else:
        assert (left, right) == (free_left, free_right)
    assume(abs(v) > 1e-3)
    assert w2 / v2 == pytest.approx(w / v, rel=1e-9)  # curvature kept


def test_clipping_each_wheel_alone_would_bend_the_path() -> None:
    """Why the wheels are scaled together: on a curve that saturates the outer
    wheel, per-wheel clipping changes w/v, scaling does not."""
    v, w = 0.25, 2.0
    left, right = unicycle_to_wheels(v, w, R, L, W_MAX)
    free_left, free_right = unicycle_to_wheels(v, w, R, L, math.inf)
    clipped = (max(-W_MAX, min(W_MAX, free_left)), max(-W_MAX, min(W_MAX, free_right)))
    v_s, w_s = wheels_to_unicycle(left, right, R, L)
    v_c, w_c = wheels_to_unicycle(*clipped, R, L)
    assert w_s / v_s == pytest.approx(w / v, rel=1e-12)
    assert abs(w_c / v_c - w / v) > 0.1 * (w / v)


def test_unicycle_to_wheels_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="not finite"):
        unicycle_to_wheels(float("nan"), 0.0, R, L, W_MAX)
    with pytest.raises(ValueError, match="not finite"):
        unicycle_to_wheels(0.1, float("inf"), R, L, W_MAX)
    # a non-positive limit would flip the wheels instead of bounding them
    with pytest.raises(ValueError, match="wheel_max_radps"):
        unicycle_to_wheels(0.1, 0.0, R, L, -1.0)
    with pytest.raises(ValueError, match="wheel_radius_m"):
        unicycle_to_wheels(0.1, 0.0, 0.0, L, W_MAX)
    with pytest.raises(ValueError, match="axle_m"):
        wheels_to_unicycle(1.0, 1.0, R, 0.0)


@settings(max_examples=200, deadline=None)
@given(speed, speed, angle)
def test_point_velocity_to_wheels_is_the_composition(vx: float, vy: float, theta: float) -> None:
    geom = DriveGeometry()
    v, w = point_to_unicycle(vx, vy, theta, geom.lookahead_m)
    expected = unicycle_to_wheels(v, w, geom.wheel_radius_m, geom.axle_m, geom.wheel_max_radps)
    assert point_velocity_to_wheels(vx, vy, theta, geom) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_drive_geometry_defaults_are_khepera_iii() -> None:
    g = DriveGeometry()
    assert g.wheel_radius_m == 0.0205
    assert g.axle_m == 0.0885
    assert g.lookahead_m == 0.05
    assert g.wheel_max_radps * g.wheel_radius_m == pytest.approx(0.3)


def test_drive_geometry_from_configuration() -> None:
    g = build(DriveGeometry, {"axle_m": 0.0886, "lookahead_m": 0.04}, "robot.yaml", "drive")
    assert g == DriveGeometry(axle_m=0.0886, lookahead_m=0.04)
    with pytest.raises(ConfigError, match=r"robot.yaml: drive.axle_m: must be > 0"):
        build(DriveGeometry, {"axle_m": -0.1}, "robot.yaml", "drive")


@pytest.mark.parametrize("field", ["wheel_radius_m", "axle_m", "lookahead_m", "wheel_max_radps"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_drive_geometry_rejects_bad_values(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"DriveGeometry.{field}"):
        DriveGeometry(**{field: value})
