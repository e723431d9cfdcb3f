"""Obstacle avoidance at top priority: when it activates, what it asks, and a drive past a wall."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.control import (
    AvoidanceParams,
    Task,
    goal_task,
    nsb,
    nsb_with_avoidance,
    nsb_with_avoidance_detail,
    saturate,
)
from manetd.geometry import Obstacle
from manetd.yamlconf import ConfigError, build

PARAMS = AvoidanceParams(threshold_m=0.3, d_safe_m=0.18, gain_per_s=2.0)
WALL_X0 = Obstacle(0.0, -1.0, 0.0, 1.0)  # the line x = 0 (for |y| <= 1)


def test_near_obstacle_moved_towards_is_avoided_at_top_priority() -> None:
    px, py = 0.15, 0.2  # 0.15 m from the wall, under the threshold
    tasks = [goal_task(px, py, -1.0, 0.5, 1.0)]  # drives into the wall
    r = nsb_with_avoidance_detail(px, py, tasks, [WALL_X0], PARAMS)
    assert r.active == (0,)
    # the avoidance task is met exactly: r_hat . v = Lambda (d_safe - d)
    assert r.vx == pytest.approx(2.0 * (0.18 - 0.15))
    # the goal keeps the direction the wall leaves free
    assert r.vy == pytest.approx(0.5 - 0.2)
    assert nsb_with_avoidance(px, py, tasks, [WALL_X0], PARAMS) == (r.vx, r.vy)


def test_near_obstacle_moved_away_from_is_ignored() -> None:
    px, py = 0.15, 0.2
    tasks = [goal_task(px, py, 1.0, 0.5, 1.0)]  # away from the wall
    r = nsb_with_avoidance_detail(px, py, tasks, [WALL_X0], PARAMS)
    assert r.active == ()
    assert (r.vx, r.vy) == nsb(tasks)


def test_far_obstacle_moved_towards_is_ignored() -> None:
    px, py = 0.31, 0.2  # beyond the 0.3 m threshold
    tasks = [goal_task(px, py, -1.0, 0.5, 1.0)]
    r = nsb_with_avoidance_detail(px, py, tasks, [WALL_X0], PARAMS)
    assert r.active == ()
    assert (r.vx, r.vy) == nsb(tasks)


def test_moving_along_an_obstacle_does_not_activate_it() -> None:
    px, py = 0.1, 0.2
    tasks = [goal_task(px, py, 0.1, 0.9, 1.0)]  # parallel to the wall: r_hat . v == 0
    assert nsb_with_avoidance_detail(px, py, tasks, [WALL_X0], PARAMS).active == ()


def test_robot_on_the_obstacle_has_no_direction_away() -> None:
    tasks = [goal_task(0.0, 0.2, -1.0, 0.0, 1.0)]
    r = nsb_with_avoidance_detail(0.0, 0.2, tasks, [WALL_X0], PARAMS)
    assert r.active == ()
    assert (r.vx, r.vy) == nsb(tasks)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
    st.floats(-2.0, 2.0), st.floats(-2.0, 2.0),
)
def test_activation_rule(ox: float, oy: float, px: float, py: float, gx: float, gy: float) -> None:
    """A single point obstacle is active exactly when under the threshold and moved towards."""
    tasks = [goal_task(px, py, gx, gy, 1.0)]
    vx, vy = nsb(tasks)
    rx, ry = px - ox, py - oy
    r = nsb_with_avoidance_detail(px, py, tasks, [Obstacle.point(ox, oy)], PARAMS)
    should = math.hypot(rx, ry) < PARAMS.threshold_m and rx * vx + ry * vy < 0.0
    assert r.active == ((0,) if should else ())
    if not should:
        assert (r.vx, r.vy) == (vx, vy)
    else:
        d = math.hypot(rx, ry)
        assert (rx * r.vx + ry * r.vy) / d == pytest.approx(2.0 * (0.18 - d), abs=1e-12)


def test_cascade_activates_an_obstacle_the_first_correction_moves_towards() -> None:
    """Wall A (0.15 m) is hit by the nominal motion; pushing away from A moves the robot
    towards the point B behind it, which activates in the second round."""
    px, py = 0.15, 0.2
    b = Obstacle.point(0.3, 0.35)  # 0.212 m away, behind the robot
    tasks = [goal_task(px, py, -1.0, 0.2, 1.0)]  # straight at A, away from B
    r = nsb_with_avoidance_detail(px, py, tasks, [b, WALL_X0], PARAMS)
    assert r.active == (1, 0)  # closest first: A (index 1), then B
    # A is met exactly; B gets what A leaves free (the y direction)
    assert r.vx == pytest.approx(2.0 * (0.18 - 0.15))
    d_b = math.hypot(0.15, 0.15)
    # v_B = r_hat_B * Lambda (d_safe - d_B), r_hat_B = -(1, 1)/sqrt 2; N_A keeps its y part
    assert r.vy == pytest.approx(-2.0 * (0.18 - d_b) / math.sqrt(2))


def test_closest_obstacle_wins_a_conflict() -> None:
    """Two walls on either side, both too close and both moved towards (colinear rows):
    the closer one's task is met, the farther one gets nothing."""
    px, py = 0.1, 0.0
    far = Obstacle(0.35, -1.0, 0.35, 1.0)  # 0.25 m
    near = WALL_X0  # 0.1 m
    # nominal motion into the near wall; A's correction (+x) then moves into the far wall
    tasks = [goal_task(px, py, -1.0, 0.0, 1.0)]
    r = nsb_with_avoidance_detail(px, py, tasks, [far, near], PARAMS)
    assert r.active == (1, 0)
    assert r.vx == pytest.approx(2.0 * (0.18 - 0.1))
    assert r.vy == pytest.approx(0.0)


def test_many_obstacles_terminate() -> None:
    px, py = 0.0, 0.0
    angles = [i * 2 * math.pi / 40 for i in range(40)]
    ring = [Obstacle.point(0.2 * math.cos(a), 0.2 * math.sin(a)) for a in angles]
    tasks = [goal_task(px, py, 2.0, 1.0, 1.0)]
    r = nsb_with_avoidance_detail(px, py, tasks, ring, PARAMS)
    assert 0 < len(r.active) <= 40
    assert len(set(r.active)) == len(r.active)


def test_drives_around_a_wall_never_closer_than_d_safe() -> None:
    """Closed loop: goal behind a wall segment; the avoidance task keeps the robot at
    d_safe while the goal slides it along the wall and round its end."""
    wall = Obstacle(0.0, -0.3, 0.0, 0.3)
    params = AvoidanceParams(threshold_m=0.3, d_safe_m=0.15, gain_per_s=2.0)
    x, y = -1.0, 0.0
    gx, gy = 1.0, 0.6
    dt = 0.02
    closest = math.inf
    activations = 0
    for _ in range(3000):  # 60 s
        tasks = [goal_task(x, y, gx, gy, 1.0)]
        r = nsb_with_avoidance_detail(x, y, tasks, [wall], params)
        activations += bool(r.active)
        vx, vy = saturate(r.vx, r.vy, 0.2)
        x += vx * dt
        y += vy * dt
        qx, qy = wall.closest_point(x, y)
        closest = min(closest, math.hypot(x - qx, y - qy))
    assert activations > 10  # the wall was in the way
    assert closest >= 0.15 - 2e-3
    assert math.hypot(x - gx, y - gy) < 1e-2


def test_avoidance_params_validation_and_configuration() -> None:
    p = build(AvoidanceParams, {"threshold_m": 0.4, "d_safe_m": 0.2}, "robot.yaml", "avoid")
    assert p == AvoidanceParams(0.4, 0.2, AvoidanceParams().gain_per_s)
    with pytest.raises(ConfigError, match=r"avoid.threshold_m: must be > 0"):
        build(AvoidanceParams, {"threshold_m": 0.0}, "robot.yaml", "avoid")
    for kwargs in ({"threshold_m": -1.0}, {"d_safe_m": float("nan")}, {"gain_per_s": 0.0}):
        with pytest.raises(ValueError, match="AvoidanceParams"):
            AvoidanceParams(**kwargs)


def test_no_obstacles_is_plain_nsb() -> None:
    tasks = [Task(((1.0, 0.0),), (0.3,)), goal_task(0.0, 0.0, 1.0, 1.0, 1.0)]
    assert nsb_with_avoidance(0.0, 0.0, tasks, [], PARAMS) == nsb(tasks)


obstacle_st = st.builds(
    Obstacle,
    st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5),
) | st.builds(Obstacle.point, st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))


@settings(max_examples=400, deadline=None)
@given(
    st.lists(obstacle_st, max_size=8),
    st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0),
)
def test_avoidance_invariants(obstacles: list[Obstacle], px: float, py: float, gx: float, gy: float) -> None:
    """After the call: only obstacles under the threshold are active, closest first;
    the closest active one is met exactly; and the final velocity moves towards no
    near obstacle that stayed inactive (the loop ran until nothing new activated)."""
    tasks = [goal_task(px, py, gx, gy, 1.0)]
    r = nsb_with_avoidance_detail(px, py, tasks, obstacles, PARAMS)
    geo = []
    for ob in obstacles:
        qx, qy = ob.closest_point(px, py)
        geo.append((px - qx, py - qy, math.hypot(px - qx, py - qy)))
    dists = [geo[i][2] for i in r.active]
    assert all(d < PARAMS.threshold_m + 1e-15 for d in dists)
    assert all(a <= b + 1e-15 for a, b in itertools.pairwise(dists))
    if r.active and dists[0] > 1e-9:  # (closer, r's direction is rounding noise)
        rx, ry, d = geo[r.active[0]]
        assert (rx * r.vx + ry * r.vy) / d == pytest.approx(2.0 * (0.18 - d), abs=1e-6)
    for i, (rx, ry, d) in enumerate(geo):
        if i not in r.active and 0.0 < d < PARAMS.threshold_m:
            assert rx * r.vx + ry * r.vy >= -1e-12
