"""The Brain's avoidance: control's nsb_with_avoidance_stack with walls and robots as
two obstacle groups. Against nsb_with_avoidance (one group, the oracle) when the
settings agree; robots and walls with their own settings; the Brain's own tick."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.control.avoidance import AvoidanceParams, nsb_with_avoidance, nsb_with_avoidance_stack
from manetd.control.tasks import Task, goal_task
from manetd.geometry import Obstacle, Pose
from manetd.mission.brain import Brain, BrainInputs
from manetd.mission.messages import Beacon
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

C = st.floats(-2.0, 2.0)


def compose_velocity(px: float, py: float, tasks: list[Task], walls: list[Obstacle],
                     robots: list[tuple[float, float]], p: BrainParams,
                     ) -> tuple[float, float, Sequence[Task]]:
    """What Brain.step calls: the two groups with the BrainParams settings."""
    return nsb_with_avoidance_stack(
        px, py, tasks, walls, AvoidanceParams(p.wall_threshold_m, p.wall_d_safe_m, p.avoid_gain_per_s),
        robots, AvoidanceParams(p.robot_threshold_m, p.robot_d_safe_m, p.avoid_gain_per_s))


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


def test_most_critical_first_across_groups() -> None:
    """A robot 0.55 m away (margin 0.05 m) outranks a wall 0.4 m away (margin 0.1 m)."""
    p = BrainParams(wall_threshold_m=0.5, wall_d_safe_m=0.3, robot_threshold_m=0.8, robot_d_safe_m=0.5)
    tasks = [goal_task(0.0, 0.0, 5.0, 5.0, 0.5)]
    _vx, _vy, stack = compose_velocity(0.0, 0.0, tasks, [Obstacle(-1.0, 0.4, 1.0, 0.4)], [(0.55, 0.0)], p)
    assert len(stack) == 3
    assert stack[0].J == ((-1.0, 0.0),)  # away from the robot
    assert stack[1].J[0] == pytest.approx((0.0, -1.0))  # away from the wall


def test_brain_keeps_its_distance_from_a_neighbour_in_its_way() -> None:
    """The agent heading for a waypoint through a robot 0.45 m ahead backs off (the
    robot is inside robot_d_safe_m), and the stack names the avoidance."""
    p = BrainParams()
    b = Brain("agent", "agent", "base", "agent", p, [(10.0, 0.0)])
    rv = RouteView({"base": "base"})
    beacon = Beacon("r1", 0.0, 0.45, 0.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, "base", "agent")
    out = b.step(0.0, BrainInputs(Pose(0.0, 0.0, 0.0), rv, (beacon,)))
    assert out.vx_mps < 0.0  # inside robot_d_safe_m (0.5 m): backs off
    assert len(b.last_stack) == 2 and b.last_stack[0].name == "avoid"
