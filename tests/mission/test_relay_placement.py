"""A relay stands at a free point of the known map: not in a door recess, a wall or
outside the corridor, when its link's midpoint falls there (corridor_ekf seed 3: a
relay between robots on both sides of the turn went for the midpoint behind the north
wall, and it and a helper froze in a door recess for 170 s)."""

from __future__ import annotations

import math

import pytest

from manetd.geometry import Obstacle, Pose
from manetd.mission.brain import Brain, BrainInputs
from manetd.mission.linkprior import LinkPrior
from manetd.mission.messages import Beacon
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

# an L-shaped corridor 4 m wide: along +x to x = 22, then up +y (inner corner (18, 2)),
# with a door recess 1 m wide and 0.3 m deep in the north wall at x = 11.5 .. 12.5
WALLS = [(0.0, -2.0, 0.0, 2.0), (0.0, 2.0, 11.5, 2.0), (11.5, 2.0, 11.5, 2.3), (11.5, 2.3, 12.5, 2.3),
         (12.5, 2.3, 12.5, 2.0), (12.5, 2.0, 18.0, 2.0), (18.0, 2.0, 18.0, 30.0),
         (0.0, -2.0, 22.0, -2.0), (22.0, -2.0, 22.0, 30.0)]
PRED = (4.0, 0.0)  # the agent's predecessor, in the first leg
AGENT = (20.0, 14.0)  # round the turn: the link's midpoint (12, 7) is behind the recess


def _clearance(p: tuple[float, float]) -> float:
    return min(math.dist(p, Obstacle(*w).closest_point(*p)) for w in WALLS)


def _settle(params: BrainParams, duration_s: float = 150.0) -> tuple[tuple[float, float], Brain]:
    """A free robot placing itself on the agent's link (off-path policy agent_link),
    from (10, 0) below the recess; its laser sees every wall."""
    r = Brain("r4", "robot", "base", "agent", params, walls=WALLS)
    routes = RouteView({"base": "r1", "r1": "r1", "agent": "agent"})
    obstacles = tuple(Obstacle(*w) for w in WALLS)
    x, y = 10.0, 0.0
    for k in range(round(duration_s / 0.1)):
        t = k * 0.1
        inbox = (Beacon("r1", t, *PRED, 0.0, 0.0, 0.0, Role.ON_PATH, True, "base", "agent", "base", "agent",
                        seq=k),
                 Beacon("agent", t, *AGENT, 0.0, 0.0, 0.0, Role.AGENT, True, "r1", None, "r1", None,
                        seq=k))
        o = r.step(t, BrainInputs(Pose(x, y, 0.0), routes, inbox, obstacles))
        x += o.vx_mps * 0.1
        y += o.vy_mps * 0.1
        assert _clearance((x, y)) > 0.1  # never into a wall
    return (x, y), r


@pytest.mark.parametrize("wall_loss_db", [0.0, 6.0], ids=["disk radio", "walls cost 6 dB"])
def test_a_relay_whose_midpoint_lies_behind_a_recess_stands_on_free_ground(wall_loss_db: float) -> None:
    params = BrainParams(prior_wall_loss_db=wall_loss_db)
    p, r = _settle(params)
    assert r.role is Role.OFF_PATH and r.target is not None
    # out of the recess and off the wall: at least the clearance from every wall ...
    assert p[1] < 2.0 - 0.5 and _clearance(p) > params.relay_wall_clearance_m - 0.2, p
    # ... and still between the two ends: on the link's bisector
    assert abs(math.dist(p, PRED) - math.dist(p, AGENT)) < 0.5
    # the robot got to its target, a free point of the map, and stays there
    assert math.dist(p, r.target) < 0.3
    assert r.prior.free_point(r.target, PRED, AGENT)


def test_a_disk_radio_prior_keeps_distances_but_places_and_routes_by_the_walls() -> None:
    disk = LinkPrior(WALLS, wall_loss_db=0.0)
    # walls cost a disk link nothing ...
    assert disk.walls == () and disk.effective_distance((10.0, 0.0), AGENT) == pytest.approx(
        math.dist((10.0, 0.0), AGENT))
    # ... a free midpoint is the relay point ...
    assert disk.relay_point((2.0, 0.0), (10.0, 0.0)) == (6.0, 0.0)
    # ... one behind the walls moves along the bisector to the nearest free point
    p = disk.relay_point(PRED, AGENT)
    assert p != (12.0, 7.0) and disk.free_point(p, PRED, AGENT)
    assert math.dist(p, PRED) == pytest.approx(math.dist(p, AGENT), abs=1e-9)
    assert _clearance(p) >= disk.clearance_m
    # a midpoint at the recess's mouth, too close to its jambs, moves off them
    q = disk.relay_point((10.0, 1.8), (14.0, 1.8))
    assert q[0] == pytest.approx(12.0) and q[1] < 1.8 and _clearance(q) >= disk.clearance_m
    # a node heads round the corner for a target out of sight, not into the wall
    step = disk.via((10.0, 0.0), AGENT)
    assert step != AGENT and disk.in_sight((10.0, 0.0), step) and disk.in_sight(step, AGENT)
