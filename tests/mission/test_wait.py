"""The agent does not outrun its chain: with its link to its predecessor stretched to
``hold_fraction * r_max_m`` it waits (role AGENT_WAITING, still sending path messages)
until the chain closes up, or until a relay has stood ready between the two for
``relay_ready_s``; then it goes on and lets the link hand over. On-path relays keep
their own predecessor link under the hold distance."""

from __future__ import annotations

import dataclasses
import math

from manetd.geometry import Pose
from manetd.mission.brain import Brain, BrainInputs, BrainOutputs
from manetd.mission.messages import Beacon, HelpAssign, HelpOffer, HelpRequest, NodeId, PathMsg
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

P = BrainParams(r_max_m=20.0, hold_fraction=0.85, help_release_fraction=0.6, relay_ready_s=2.0)
HOLD = 0.85 * 20.0  # 17 m
ROUTES = RouteView({"r1": "r1", "base": "r1"})
WITH_HELPER = RouteView({"r1": "r1", "base": "r1", "h": "h"})


def bcn(sender: NodeId, t: float, x: float, y: float, role: Role = Role.ON_PATH,
        on_path: bool = True, hop_to_base: NodeId | None = "base") -> Beacon:
    return Beacon(sender, t, x, y, 0.0, 0.0, 0.0, role, on_path, "base" if on_path else None,
                  "agent" if on_path else None, hop_to_base, "agent")


def agent() -> Brain:
    return Brain("agent", "agent", "base", "agent", P, waypoints=[(40.0, 0.0)])


def tick(b: Brain, t: float, x: float, routes: RouteView, pred_x: float,
         helper: tuple[float, float] | None = None, helper_role: Role = Role.HELPER) -> BrainOutputs:
    inbox = [bcn("r1", t, pred_x, 0.0)]
    if helper is not None:
        inbox.append(bcn("h", t, helper[0], helper[1], helper_role, False, "r1"))
    return b.step(t, BrainInputs(Pose(x, 0.0, 0.0), routes, tuple(inbox)))


def test_waits_when_its_predecessor_link_is_stretched_and_resumes_when_it_closes() -> None:
    b = agent()
    out = tick(b, 0.0, HOLD - 0.5, ROUTES, 0.0)
    assert out.role is Role.AGENT and out.vx_mps > 0.1  # below the hold: walks on
    t = 0.1
    for _ in range(50):  # beyond the hold, no relay: waits, 5 s
        out = tick(b, t, HOLD + 0.5, ROUTES, 0.0)
        assert out.role is Role.AGENT_WAITING and (out.vx_mps, out.vy_mps) == (0.0, 0.0)
        assert out.predecessor == "r1" and out.target is None
        t = round(t + 0.1, 9)
    # it still keeps the path alive and announces that it waits
    sent = [og.msg for og in out.outbox]
    assert any(isinstance(m, PathMsg) for m in sent)
    assert any(isinstance(m, Beacon) and m.role is Role.AGENT_WAITING for m in sent)
    # the predecessor closes up to just under the hold: not yet (hysteresis), then on
    out = tick(b, t, HOLD + 0.5, ROUTES, 0.5 + 0.05)
    assert out.role is Role.AGENT_WAITING
    out = tick(b, round(t + 0.1, 9), HOLD + 0.5, ROUTES, 0.5 + 0.01 * 20.0 + 0.05)
    assert out.role is Role.AGENT and out.vx_mps > 0.1


def test_does_not_wait_when_its_next_waypoint_brings_it_closer() -> None:
    b = Brain("agent", "agent", "base", "agent", P, waypoints=[(-10.0, 0.0)])
    out = b.step(0.0, BrainInputs(Pose(HOLD + 2.0, 0.0, 0.0), ROUTES, (bcn("r1", 0.0, 0.0, 0.0),)))
    assert out.role is Role.AGENT and out.vx_mps < -0.1


def test_goes_on_once_a_relay_has_been_ready_in_between_for_relay_ready_s() -> None:
    b = agent()
    x = HOLD + 0.5
    mid = (x / 2.0, 0.5)
    t = 0.0
    # a helper at the midpoint the agent's routing does not list yet: not ready
    for _ in range(30):
        assert tick(b, t, x, ROUTES, 0.0, mid).role is Role.AGENT_WAITING
        t = round(t + 0.1, 9)
    # listed by routing, but too far from the predecessor (beyond 0.6 r_max = 12 m)
    for _ in range(30):
        assert tick(b, t, x, WITH_HELPER, 0.0, (x - 1.0, 0.5)).role is Role.AGENT_WAITING
        t = round(t + 0.1, 9)
    # in between and routed: ready, the agent waits relay_ready_s more, then goes on
    start = t
    while True:
        out = tick(b, t, x, WITH_HELPER, 0.0, mid)
        if out.role is Role.AGENT:
            break
        assert out.role is Role.AGENT_WAITING and t - start < P.relay_ready_s + 0.05
        t = round(t + 0.1, 9)
    assert t - start >= P.relay_ready_s - 1e-9 and out.vx_mps > 0.1
    # and keeps going past the hold while the relay stays ready
    for _ in range(20):
        t = round(t + 0.1, 9)
        x += 0.02
        assert tick(b, t, x, WITH_HELPER, 0.0, (x / 2.0, 0.5)).role is Role.AGENT
    # the relay leaves (out of reach of the predecessor): the agent goes on through the
    # grace (a lapse as short as a flicker of the measure), then waits again
    gone = round(t + 0.1, 9)
    t = gone
    while tick(b, t, x, WITH_HELPER, 0.0, (x, 3.0)).role is Role.AGENT:
        t = round(t + 0.1, 9)
    assert P.relay_ready_grace_s - 0.15 <= t - gone <= P.relay_ready_grace_s + 0.15
    assert tick(b, round(t + 0.1, 9), x, WITH_HELPER, 0.0, (x, 3.0)).role is Role.AGENT_WAITING


def test_an_on_path_robot_is_no_relay_for_the_agent() -> None:
    """A robot already on the path (it carries another link) does not count as ready."""
    b = agent()
    x = HOLD + 0.5
    t = 0.0
    for _ in range(40):
        out = tick(b, t, x, WITH_HELPER, 0.0, (x / 2.0, 0.5), Role.ON_PATH)
        assert out.role is Role.AGENT_WAITING
        t = round(t + 0.1, 9)


def relay_velocity(pred_d: float) -> tuple[float, float]:
    """Velocity of an on-path relay at (pred_d, 0) with its predecessor (the base) at
    the origin and its successor (the agent) far ahead at (pred_d + 19, 0)."""
    r = Brain("r1", "robot", "base", "agent", P)
    routes = RouteView({"base": "base", "agent": "agent"})
    ax = pred_d + 19.0
    path = PathMsg(sender="agent", origin="agent", seq=1, time_s=0.0, hops=("agent",))
    inbox = (bcn("base", 0.0, 0.0, 0.0, Role.BASE, False, None),
             Beacon("agent", 0.0, ax, 0.0, 0.0, 0.0, 0.0, Role.AGENT, True, "r1", None, "r1", None), path)
    r.step(0.0, BrainInputs(Pose(pred_d, 0.0, 0.0), routes, inbox))
    out = r.step(0.1, BrainInputs(Pose(pred_d, 0.0, 0.0), routes, ()))
    assert out.role is Role.ON_PATH and out.predecessor == "base" and out.successor == "agent"
    return out.vx_mps, out.vy_mps


def test_relay_keeps_its_predecessor_link_under_the_hold_distance() -> None:
    # under the hold: to the midpoint, i.e. towards the agent
    vx, _ = relay_velocity(HOLD - 1.0)
    assert vx > 0.1
    # beyond it: back towards the predecessor although the agent pulls ahead
    vx, vy = relay_velocity(HOLD + 1.0)
    assert vx < -0.1 and math.isclose(vy, 0.0, abs_tol=1e-9)


def off_path_robot(policy: str = "agent_link") -> Brain:
    return Brain("h", "robot", "base", "agent", dataclasses.replace(P, off_path_policy=policy))  # type: ignore[arg-type]


AGENT_SAYS_R2 = Beacon("agent", 0.0, 30.0, 0.0, 0.0, 0.0, 0.0, Role.AGENT, True, "r2", None, "r2", None)
NEAR = (bcn("r1", 0.0, 10.0, 0.0), bcn("r2", 0.0, 16.0, 0.0), AGENT_SAYS_R2)
H_ROUTES = RouteView({"base": "r1", "r1": "r1", "r2": "r2", "agent": "agent"})


def test_off_path_robot_waits_at_the_agent_links_midpoint() -> None:
    """agent_link: between the agent and the predecessor its beacon names (r2), not
    between its own first hops (r1 and the agent)."""
    h = off_path_robot()
    out = h.step(0.0, BrainInputs(Pose(12.0, 1.0, 0.0), H_ROUTES, NEAR))
    assert out.role is Role.OFF_PATH and out.target == (23.0, 0.0)
    out = off_path_robot("between_first_hops").step(0.0, BrainInputs(Pose(12.0, 1.0, 0.0), H_ROUTES, NEAR))
    assert out.target == (20.0, 0.0)


def test_helper_of_the_agents_link_follows_the_link_as_it_is_now() -> None:
    """Assigned to r1-agent; since then r2 joined between: to the r2-agent midpoint."""
    h = off_path_robot("between_first_hops")
    req = HelpRequest(sender="r1", request_id=1, a="r1", b="agent", x_m=20.0, y_m=0.0, time_s=0.0,
                      links_to_agent=1)
    out = h.step(0.0, BrainInputs(Pose(12.0, 1.0, 0.0), H_ROUTES, (bcn("r1", 0.0, 10.0, 0.0), req)))
    assert any(isinstance(og.msg, HelpOffer) for og in out.outbox)
    assign = HelpAssign(sender="r1", request_id=1, helper="h", a="r1", b="agent", x_m=20.0, y_m=0.0)
    out = h.step(0.1, BrainInputs(Pose(12.0, 1.0, 0.0), H_ROUTES, (bcn("r1", 0.1, 10.0, 0.0), assign)))
    assert out.role is Role.HELPER
    out = h.step(0.2, BrainInputs(Pose(12.0, 1.0, 0.0), H_ROUTES, NEAR))
    assert out.role is Role.HELPER and out.target == (23.0, 0.0)


def test_turns_back_when_no_relay_comes_within_the_wait_timeout() -> None:
    b = Brain("agent", "agent", "base", "agent", dataclasses.replace(P, agent_wait_timeout_s=3.0),
              waypoints=[(40.0, 0.0)])
    assert tick(b, 0.0, 1.0, ROUTES, 0.0).role is Role.AGENT  # starts at x = 1 m
    t = 0.1
    outs = []
    for _ in range(50):
        outs.append(tick(b, t, HOLD + 0.5, ROUTES, 0.0))
        t = round(t + 0.1, 9)
    assert [o.role for o in outs[:30]] == [Role.AGENT_WAITING] * 30  # 3 s of waiting
    # then its outbound leg ends there: it walks back to its start, not on towards the
    # waypoint it could not reach
    back = outs[31:]
    assert {o.role for o in back} == {Role.AGENT} and all(o.vx_mps < -0.1 for o in back)
    assert all(o.target == (1.0, 0.0) for o in back)
    assert b.waits_timed_out == 1 and b.outbound_end == "no_relay"
    snap = b.snapshot()
    assert snap["waits_timed_out"] == 1 and snap["outbound_end"] == "no_relay"


def test_an_agent_without_a_team_does_not_wait() -> None:
    """Only the base was ever heard: no chain to wait for, it walks on."""
    b = agent()
    routes = RouteView({"base": "base"})
    base = bcn("base", 0.0, 0.0, 0.0, Role.BASE, False, None)
    for k in range(20):
        out = b.step(k * 0.1, BrainInputs(Pose(HOLD + 1.0, 0.0, 0.0), routes, (base,)))
        assert out.role is Role.AGENT and out.vx_mps > 0.1
