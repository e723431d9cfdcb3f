"""A node pinned by avoidance between a wall and another robot steps aside and gets
round; without the step aside it stays stuck (the purely local NSB stack cannot
resolve it)."""

from __future__ import annotations

import math

from manetd.geometry import Obstacle, Pose
from manetd.mission.brain import Brain, BrainInputs
from manetd.mission.messages import Beacon
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

# the inside of a corridor's turn: a wall along y = 0.5, then one going up at 30 degrees
WALLS = (Obstacle(-10.0, 0.5, 0.3, 0.5), Obstacle(0.3, 0.5, 20.0, 11.87))
BLOCKER = (0.5, 0.27)  # a relay sitting in the corner, right in the way
GOAL = (11.5, 5.5)  # round the corner


def walk(params: BrainParams, duration_s: float = 60.0) -> tuple[float, float, Brain]:
    agent = Brain("agent", "agent", "base", "agent", params, waypoints=[GOAL])
    routes = RouteView({"r9": "r9", "base": "r9"})
    x, y = 0.0, 0.2
    for k in range(round(duration_s / 0.1)):
        t = k * 0.1
        b = Beacon("r9", t, *BLOCKER, 0.0, 0.0, 0.0, Role.ON_PATH, True, "base", "agent", "base", "agent")
        o = agent.step(t, BrainInputs(Pose(x, y, 0.0), routes, (b,), WALLS))
        x += o.vx_mps * 0.1
        y += o.vy_mps * 0.1
        assert math.hypot(x - BLOCKER[0], y - BLOCKER[1]) > 0.4  # never runs into it
        for w in WALLS:  # nor into a wall
            qx, qy = w.closest_point(x, y)
            assert math.hypot(x - qx, y - qy) > 0.1 and (y < 0.5 or x > 0.3)
    return x, y, agent


def test_pinned_node_steps_aside_and_gets_round() -> None:
    x, _, agent = walk(BrainParams())
    assert agent.bypasses >= 1
    assert x > 3.0


def test_without_stepping_aside_it_stays_pinned() -> None:
    x, _, agent = walk(BrainParams(stuck_time_s=1e6))
    assert agent.bypasses == 0
    assert x < 1.0
