"""compose_velocity against control's nsb_with_avoidance (the oracle) when walls and
robots share the same settings; robots and walls with their own settings."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.control.nsb import AvoidanceParams, nsb_with_avoidance
from manetd.control.tasks import goal_task
from manetd.geometry import Obstacle
from manetd.mission.avoidance import compose_velocity
from manetd.mission.params import BrainParams

C = st.floats(-2.0, 2.0)


@settings(max_examples=200, deadline=None)
@given(goal=st.tuples(C, C), walls=st.lists(st.tuples(C, C, C, C), max_size=4),
       robots=st.lists(st.tuples(C, C), max_size=4))
def test_matches_nsb_with_avoidance_when_settings_agree(
    goal: tuple[float, float], walls: list[tuple[float, float, float, float]],
    robots: list[tuple[float, float]],
) -> None:
    p = BrainParams(wall_threshold_m=0.8, wall_d_safe_m=0.4, robot_threshold_m=0.8, robot_d_safe_m=0.4,
                    avoid_gain_per_s=2.0)
    px, py = 0.1, -0.2
    tasks = [goal_task(px, py, goal[0], goal[1], 0.5)]
    obs = [Obstacle(*w) for w in walls]
    pts = [Obstacle.point(x, y) for x, y in robots]
    dists = sorted(math.hypot(px - q[0], py - q[1]) for q in (o.closest_point(px, py) for o in obs + pts))
    if any(b - a < 1e-9 for a, b in itertools.pairwise(dists)):
        return  # equal distances: the two may order ties differently
    vx, vy, _ = compose_velocity(px, py, tasks, obs, robots, p)
    ox, oy = nsb_with_avoidance(px, py, tasks, obs + pts, AvoidanceParams(0.8, 0.4, 2.0))
    assert (vx, vy) == pytest.approx((ox, oy), abs=1e-9)


def test_robots_and_walls_use_their_own_distances() -> None:
    p = BrainParams(wall_threshold_m=0.5, wall_d_safe_m=0.3, robot_threshold_m=1.0, robot_d_safe_m=0.8)
    tasks = [goal_task(0.0, 0.0, 5.0, 0.0, 0.5)]
    # a robot 0.7 m ahead: inside its 0.8 m safety distance -> pushed back
    vx, _, stack = compose_velocity(0.0, 0.0, tasks, [], [(0.7, 0.0)], p)
    assert vx < 0.0 and len(stack) == 2
    # a wall 0.7 m ahead: outside the 0.5 m wall threshold -> ignored
    vx, _, stack = compose_velocity(0.0, 0.0, tasks, [Obstacle(0.7, -1.0, 0.7, 1.0)], [], p)
    assert vx > 0.0 and len(stack) == 1
    # moving away from a close robot does not activate it
    vx, _, stack = compose_velocity(0.0, 0.0, tasks, [], [(-0.5, 0.0)], p)
    assert vx > 0.0 and len(stack) == 1
