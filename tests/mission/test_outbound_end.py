"""The agent's outbound leg always ends, and it says why (``Brain.outbound_end``):
``goal_reached`` at its last waypoint, ``no_relay`` when it waited at the hold for
``agent_wait_timeout_s`` (tests/mission/test_wait.py), ``link_lost`` when it lost its
route to the base with no chain to bring it back (alone, or for the
``agent_max_link_losses``-th time). Then it comes back by its waypoints to its start."""

from __future__ import annotations

import dataclasses

from manetd.geometry import Pose
from manetd.mission.brain import Brain, BrainInputs, BrainOutputs
from manetd.mission.messages import Beacon, NodeId
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.mission.waypoints import WaypointRoute

P = BrainParams(r_max_m=20.0, agent_reconnect_timeout_s=1.0, agent_max_link_losses=2)
START = (2.0, 0.0)
WAYPOINTS = [(30.0, 0.0), (60.0, 0.0)]
NO_ROUTES = RouteView({})


def bcn(sender: NodeId, t: float, x: float, role: Role, on_path: bool) -> Beacon:
    return Beacon(sender, t, x, 0.0, 0.0, 0.0, 0.0, role, on_path, "base" if on_path else None,
                  None, "base", "agent")


class Walker:
    """Drives one agent Brain: integrates its point velocity (a perfect base)."""

    def __init__(self, params: BrainParams = P) -> None:
        self.b = Brain("agent", "agent", "base", "agent", params, waypoints=WAYPOINTS)
        self.x, self.t = START[0], 0.0

    def tick(self, routes: RouteView, inbox: tuple[Beacon, ...] = ()) -> BrainOutputs:
        out = self.b.step(self.t, BrainInputs(Pose(self.x, 0.0, 0.0), routes, inbox))
        self.x += out.vx_mps * 0.1
        self.t = round(self.t + 0.1, 9)
        return out

    def run(self, seconds: float, routes: RouteView, inbox: tuple[Beacon, ...] = ()) -> list[BrainOutputs]:
        return [self.tick(routes, inbox) for _ in range(round(seconds / 0.1))]


def test_turn_back_goes_back_by_the_waypoints_already_passed() -> None:
    r = WaypointRoute([(10.0, 0.0), (20.0, 0.0), (30.0, 0.0)], 0.3)
    assert r.target(0.0, 0.0) == (10.0, 0.0) and r.outbound
    assert r.target(10.0, 0.0) == (20.0, 0.0)
    assert r.turn_back() and not r.outbound
    assert r.target(15.0, 0.0) == (10.0, 0.0)  # back by w0 ...
    assert r.target(10.0, 0.0) == (0.0, 0.0)  # ... to the start
    assert r.target(0.0, 0.0) is None and r.done
    assert not r.turn_back()  # the way back cannot end


def test_turn_back_before_the_first_waypoint_heads_for_the_start() -> None:
    r = WaypointRoute([(10.0, 0.0)], 0.3)
    assert not r.turn_back()  # not started: the start is not known yet
    r.target(1.0, 0.0)
    assert r.turn_back() and r.target(5.0, 0.0) == (1.0, 0.0)


def test_the_last_waypoint_reached_ends_the_outbound_leg_as_goal_reached() -> None:
    w = Walker()
    routes = RouteView({"base": "base"})
    base = bcn("base", 0.0, 0.0, Role.BASE, False)
    for _ in range(3000):
        w.tick(routes, (base,))
        if w.b.outbound_end is not None:
            break
    assert w.b.outbound_end == "goal_reached" and abs(w.x - 60.0) < 0.5
    w.run(400.0, routes, (base,))
    assert abs(w.x - START[0]) <= P.waypoint_tolerance_m and w.b.route.done


def test_alone_a_lost_route_ends_the_outbound_leg_and_it_comes_back_to_its_start() -> None:
    w = Walker()
    base = bcn("base", 0.0, 0.0, Role.BASE, False)
    w.run(20.0, RouteView({"base": "base"}), (base,))
    x_lost = w.x
    outs = w.run(2.0, NO_ROUTES)  # route gone: halts, then returns
    assert outs[0].role is Role.AGENT_HALTED and outs[-1].role is Role.AGENT_RETURNING
    assert w.b.outbound_end == "link_lost" and w.b.link_losses == 1
    # it walks home by its waypoints (not to the base's position), with or without a route
    w.run(60.0, NO_ROUTES)
    w.run(200.0, RouteView({"base": "base"}), (base,))
    assert w.x < x_lost and abs(w.x - START[0]) <= P.waypoint_tolerance_m
    assert w.b.snapshot()["outbound_end"] == "link_lost"


def test_with_a_team_a_lost_route_is_waited_out_until_the_losses_run_out() -> None:
    """A relay's daemon restart drops the route for a while: the agent returns towards
    its predecessor and, when the route is back, goes out again; only the
    ``agent_max_link_losses``-th loss ends the outbound leg."""
    w = Walker()
    routes = RouteView({"base": "r1", "r1": "r1"})
    for _ in range(100):
        w.tick(routes, (bcn("r1", w.t, w.x - 5.0, Role.ON_PATH, True),))
    w.run(3.0, NO_ROUTES)  # loss 1: halted, then back towards r1
    assert w.b.link_losses == 1 and w.b.outbound_end is None
    outs = w.run(5.0, routes, (bcn("r1", w.t, w.x - 5.0, Role.ON_PATH, True),))
    assert outs[-1].role is Role.AGENT and outs[-1].vx_mps > 0.1  # out again
    w.run(3.0, NO_ROUTES)  # loss 2 of 2: home
    assert w.b.link_losses == 2 and w.b.outbound_end == "link_lost"
    outs = w.run(5.0, routes, (bcn("r1", w.t, w.x - 5.0, Role.ON_PATH, True),))
    assert outs[-1].role is Role.AGENT and outs[-1].vx_mps < -0.1


def test_a_returning_agent_that_reaches_its_predecessors_last_position_goes_home() -> None:
    """No route comes back where the chain was last heard: the leg ends there."""
    w = Walker(dataclasses.replace(P, agent_max_link_losses=5))
    routes = RouteView({"base": "r1", "r1": "r1"})
    for _ in range(100):
        w.tick(routes, (bcn("r1", w.t, 8.0, Role.ON_PATH, True),))
    w.run(200.0, NO_ROUTES)
    assert w.b.outbound_end == "link_lost" and w.b.link_losses == 1
    assert abs(w.x - START[0]) <= P.waypoint_tolerance_m


def test_the_outbound_time_limit_turns_the_agent_back_in_time() -> None:
    # 0.2 m/s for 50 s takes it 10 m out, far from its last waypoint: the limit ends the
    # outbound leg there and it comes back to its start
    w = Walker(dataclasses.replace(P, agent_outbound_limit_s=50.0))
    routes = RouteView({"base": "base"})
    base = bcn("base", 0.0, 0.0, Role.BASE, False)
    w.run(49.9, routes, (base,))
    assert w.b.outbound_end is None and w.x > START[0] + 8.0
    far = w.x
    w.run(0.2, routes, (base,))
    assert w.b.outbound_end == "time_limit" and w.x <= far + 0.05
    w.run(80.0, routes, (base,))
    assert abs(w.x - START[0]) <= P.waypoint_tolerance_m and w.b.route.done
    # without a limit (0) it keeps going out
    w = Walker()
    w.run(60.0, routes, (base,))
    assert w.b.outbound_end is None and w.x > START[0] + 10.0
