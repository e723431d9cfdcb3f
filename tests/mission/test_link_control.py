"""Control by link quality (``link_awareness: quality``): the agent waits on a link
measured weak however short it is, its predecessor asks for help when it waits, a
relay counts as ready only on links measured good, and the known map makes a link
through a wall count as longer. ``link_awareness: distance`` keeps the paper's rules."""

from __future__ import annotations

import dataclasses
import math

from manetd.geometry import Pose
from manetd.mission.brain import Brain, BrainInputs, BrainOutputs
from manetd.mission.messages import BEACON_SEQ_MODULUS, LQ_SCALE, Beacon, HelpRequest, NodeId
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.sim.scenario import load_scenario

from .test_linkprior import L_WALLS

P = BrainParams(r_max_m=20.0, relay_ready_s=1.0, stretch_fraction=0.85)  # holds by distance
HOLD = 0.85 * 20.0
ROUTES = RouteView({"base": "r1", "r1": "r1", "h": "h"})


def bcn(sender: NodeId, t: float, x: float, y: float, seq: int, role: Role = Role.ON_PATH,
        on_path: bool = True, reports: dict[str, int] | None = None,
        route_lq: int = LQ_SCALE) -> Beacon:
    rep = reports or {}
    return Beacon(sender, t, x, y, 0.0, 0.0, 0.0, role, on_path, "base" if on_path else None,
                  "agent" if on_path else None, "base" if sender != "base" else None, "agent",
                  seq % BEACON_SEQ_MODULUS, tuple(rep), tuple(rep.values()), route_lq)


def run_agent(params: BrainParams, x: float, every: int, seconds: float = 6.0,
              walls: tuple[tuple[float, float, float, float], ...] = (),
              y: float = 0.0, pred_xy: tuple[float, float] = (0.0, 0.0),
              goal: tuple[float, float] = (60.0, 0.0), route_lq: int = LQ_SCALE) -> list[BrainOutputs]:
    """The agent standing at (x, y) with its predecessor r1 at ``pred_xy``; r1 beacons
    every tick but only one in ``every`` reaches the agent, and r1 reports hearing all
    of the agent's and ``route_lq`` (percent) as the weakest link of its route."""
    b = Brain("agent", "agent", "base", "agent", params, waypoints=[goal], walls=walls)
    outs = []
    for k in range(round(seconds / 0.1)):
        t = round(k * 0.1, 9)
        heard = k % every == 0
        inbox = (bcn("r1", t, *pred_xy, k, reports={"agent": 100}, route_lq=route_lq),) if heard else ()
        outs.append(b.step(t, BrainInputs(Pose(x, y, 0.0), ROUTES, inbox)))
    return outs


def test_the_agent_waits_on_a_short_link_measured_weak() -> None:
    # 10 m, well below the 17 m hold, but only a third of r1's beacons arrive: 0.33 < lq_hold
    outs = run_agent(P, 10.0, every=3)
    assert outs[-1].role is Role.AGENT_WAITING
    # the same link measured good: it walks on
    assert run_agent(P, 10.0, every=1)[-1].role is Role.AGENT


def test_distance_awareness_ignores_the_measured_quality() -> None:
    outs = run_agent(dataclasses.replace(P, link_awareness="distance"), 10.0, every=3)
    assert outs[-1].role is Role.AGENT


def test_a_wall_between_the_agent_and_its_predecessor_counts_as_distance() -> None:
    # the L corridor: r1 in the first leg at (8, 0), the agent round the corner at (20, 9):
    # 15.6 m apart (below the hold) but through the corner's two walls
    walls = tuple(L_WALLS)
    outs = run_agent(P, 20.0, every=1, walls=walls, y=9.0, pred_xy=(8.0, 0.0), goal=(20.0, 28.0))
    assert outs[-1].role is Role.AGENT_WAITING
    # without the map it would walk on into the shadow
    assert run_agent(P, 20.0, every=1, y=9.0, pred_xy=(8.0, 0.0), goal=(20.0, 28.0))[-1].role is Role.AGENT


def test_the_predecessor_asks_for_help_when_the_agent_waits_on_its_link() -> None:
    r1 = Brain("r1", "robot", "base", "agent", P)
    routes = RouteView({"base": "base", "agent": "agent", "h": "h"})
    from manetd.mission.messages import PathMsg

    sent: list[object] = []
    for k in range(30):
        t = round(k * 0.1, 9)
        inbox = (bcn("base", t, 0.0, 0.0, k, Role.BASE, False),
                 bcn("agent", t, 18.0, 0.0, k, Role.AGENT_WAITING if k >= 10 else Role.AGENT, True),
                 bcn("h", t, 5.0, 1.0, k, Role.OFF_PATH, False),
                 PathMsg("agent", "agent", k + 1, t, ("agent",)))
        out = r1.step(t, BrainInputs(Pose(9.0, 0.0, 0.0), routes, inbox))
        sent.extend(og.msg for og in out.outbox)
    # 9 m each way, measured perfect: only the agent's wait makes the link ask
    reqs = [m for m in sent if isinstance(m, HelpRequest)]
    assert reqs and reqs[0].b == "agent" and reqs[0].time_s >= 1.0
    r1d = Brain("r1", "robot", "base", "agent", dataclasses.replace(P, link_awareness="distance"))
    sent = []
    for k in range(30):
        t = round(k * 0.1, 9)
        inbox = (bcn("base", t, 0.0, 0.0, k, Role.BASE, False),
                 bcn("agent", t, 18.0, 0.0, k, Role.AGENT_WAITING, True),
                 bcn("h", t, 5.0, 1.0, k, Role.OFF_PATH, False),
                 PathMsg("agent", "agent", k + 1, t, ("agent",)))
        sent.extend(og.msg for og in r1d.step(t, BrainInputs(Pose(9.0, 0.0, 0.0), routes, inbox)).outbox)
    assert not [m for m in sent if isinstance(m, HelpRequest)]


def test_a_waiting_agent_on_a_good_link_gets_its_helper_up_the_path() -> None:
    """r1's link to the agent measures perfect and the agent waits, but r1 hears only a
    third of the base's beacons (0.33 < lq_hold): the agent waits on that link (the
    route quality r1 beacons), so r1 asks for help there, not on the agent's link."""
    from manetd.mission.messages import PathMsg

    r1 = Brain("r1", "robot", "base", "agent", P)
    routes = RouteView({"base": "base", "agent": "agent", "h": "h"})
    sent: list[object] = []
    for k in range(50):  # both links measured by 2.5 s, when the agent starts waiting
        t = round(k * 0.1, 9)
        inbox: tuple[object, ...] = (
            bcn("agent", t, 18.0, 0.0, k, Role.AGENT_WAITING if k >= 25 else Role.AGENT, True,
                reports={"r1": 100}),
            bcn("h", t, 5.0, 1.0, k, Role.OFF_PATH, False),
            PathMsg("agent", "agent", k + 1, t, ("agent",)))
        if k % 3 == 0:
            inbox += (bcn("base", t, 0.0, 0.0, k, Role.BASE, False, reports={"r1": 100}),)
        out = r1.step(t, BrainInputs(Pose(9.0, 0.0, 0.0), routes, inbox))  # type: ignore[arg-type]
        sent.extend(og.msg for og in out.outbox)
    reqs = [m for m in sent if isinstance(m, HelpRequest)]
    assert reqs and all(m.b == "base" for m in reqs), reqs


def relay_lets_agent_go(params: BrainParams, helper_hears_r1: int, x: float = HOLD + 1.0,
                        helper_x: float | None = None, flicker_s: float = 0.0) -> bool:
    """The agent at ``x`` waits beyond the hold; a free robot h stands at ``helper_x``
    (the link's midpoint by default) and reports ``helper_hears_r1`` % of r1's beacons
    (every other ``flicker_s`` only, 50 % in between). Does the agent go on?"""
    b = Brain("agent", "agent", "base", "agent", params, waypoints=[(60.0, 0.0)])
    hx = x / 2 if helper_x is None else helper_x
    out = None
    for k in range(60):
        t = round(k * 0.1, 9)
        hears = helper_hears_r1 if not flicker_s or int(t / flicker_s) % 2 == 0 else 50
        inbox = (bcn("r1", t, 0.0, 0.0, k, reports={"agent": 100}),
                 bcn("h", t, hx, 0.5, k, Role.OFF_PATH, False,
                     reports={"agent": 100, "r1": hears}))
        out = b.step(t, BrainInputs(Pose(x, 0.0, 0.0), ROUTES, inbox))
    assert out is not None
    return out.role is Role.AGENT


def test_a_relay_is_ready_only_on_links_measured_good() -> None:
    assert relay_lets_agent_go(P, 100)
    assert not relay_lets_agent_go(P, 50)  # it hears half of r1's beacons: 0.25 < lq_ready
    assert relay_lets_agent_go(dataclasses.replace(P, link_awareness="distance"), 50)


def test_a_relay_whose_measure_flickers_about_lq_ready_becomes_ready() -> None:
    # ready for 0.6 s, then 0.6 s not (its report of r1 dips to 50 %), over and over:
    # never the 1 s of relay_ready_s in a row, but the lapses are shorter than the grace
    assert P.relay_ready_s > 0.6 and P.relay_ready_grace_s > 0.6
    assert relay_lets_agent_go(P, 100, flicker_s=0.6)
    assert not relay_lets_agent_go(dataclasses.replace(P, relay_ready_grace_s=0.0), 100,
                                   flicker_s=0.6)


def test_a_relay_about_the_middle_of_a_link_too_long_for_the_reach_is_ready() -> None:
    # 26 m: no robot is within the 12 m reach (0.6 * r_max) of both ends. One at the
    # middle with both links measured good lets the agent go on; it waited for good before
    reach = P.help_release_fraction * P.r_max_m
    assert 2 * reach < 26.0
    assert relay_lets_agent_go(P, 100, x=26.0)
    assert not relay_lets_agent_go(P, 50, x=26.0)  # its link to r1 measured poor
    assert not relay_lets_agent_go(P, 100, x=26.0, helper_x=8.0)  # 18 m from the agent
    # distance awareness measures nothing: the reach alone decides, as before
    assert not relay_lets_agent_go(dataclasses.replace(P, link_awareness="distance"), 100, x=26.0)


def test_a_link_measured_good_stretches_past_the_distance_hold() -> None:
    stretchy = dataclasses.replace(P, stretch_fraction=1.0)  # the shadowing scenarios' hold
    # 18 m (the hold is 17), every beacon heard both ways: the measure has the say
    assert run_agent(stretchy, HOLD + 1.0, 1)[-1].role is Role.AGENT
    # held by distance (a disk radio): it waits; measured 0.8 < lq_stretch: it waits
    assert run_agent(P, HOLD + 1.0, 1)[-1].role is Role.AGENT_WAITING
    assert run_agent(stretchy, HOLD + 1.0, 5, seconds=4.0)[-1].role is Role.AGENT_WAITING
    # past the stretched hold too (21 m > 1.0 * r_max): the distance bounds it
    assert run_agent(stretchy, 21.0, 1)[-1].role is Role.AGENT_WAITING
    assert stretchy.hold_m(0.95) == 20.0 and stretchy.hold_m(0.85) == HOLD
    assert stretchy.hold_m(None) == HOLD  # not measured: the prior


def test_the_scenario_radio_sets_the_brains_link_prior() -> None:
    root = "configs/scenarios/"
    disk = load_scenario(root + "corridor.yaml").brain_params
    assert disk.prior_wall_loss_db == 0.0 and disk.stretch_fraction == disk.hold_fraction
    assert load_scenario(root + "corridor_realistic.yaml").brain_params.stretch_fraction == 1.0
    walls = load_scenario(root + "corridor_walls.yaml")
    assert walls.brain_params.prior_wall_loss_db == walls.scenario.radio.wall_loss_db == 6.0
    assert walls.brain_params.prior_path_loss_exponent == walls.scenario.radio.path_loss_exponent


def cut_off_robot(params: BrainParams, seconds: float = 3.0) -> BrainOutputs:
    """r3 in the L corridor's second leg at (19, 4.5); its first hop towards the base,
    r2, was last heard at (14, 1) in the first leg: 6.1 m away, but through the
    corner's two walls. Then every route is gone (r2 out of range)."""
    b = Brain("r3", "robot", "base", "agent", params, walls=tuple(L_WALLS))
    b.step(0.0, BrainInputs(Pose(19.0, 4.5, 0.0), RouteView({"base": "r2", "r2": "r2"}),
                            (bcn("r2", 0.0, 14.0, 1.0, 0, Role.OFF_PATH, False),)))
    out = b.step(0.1, BrainInputs(Pose(19.0, 4.5, 0.0), RouteView({"base": "r2", "r2": "r2"})))
    for k in range(2, round(seconds / 0.1)):
        out = b.step(round(k * 0.1, 9), BrainInputs(Pose(19.0, 4.5, 0.0), RouteView({})))
    return out


def test_a_cut_off_robot_behind_a_corner_goes_back_round_it() -> None:
    out = cut_off_robot(P)
    assert out.role is Role.OFF_PATH and out.target == (14.0, 1.0)
    # round the corner point, not into the wall between: down the second leg first
    assert out.vy_mps < 0.0 and abs(out.vy_mps) > abs(out.vx_mps)
    # the paper's rules: 6.1 m is within reach, it stays where it is
    still = cut_off_robot(dataclasses.replace(P, link_awareness="distance"))
    assert (still.vx_mps, still.vy_mps) == (0.0, 0.0)


def relay_between(params: BrainParams, agent_every: int, seconds: float = 4.0,
                  base_every: int = 1) -> BrainOutputs:
    """r1 on the path at (9, 0), between the base at (0, 0) and the agent at (18, 0).
    One in ``base_every`` of the base's beacons reaches r1, one in ``agent_every`` of
    the agent's; both ends report hearing all of r1's."""
    from manetd.mission.messages import PathMsg

    r1 = Brain("r1", "robot", "base", "agent", params)
    routes = RouteView({"base": "base", "agent": "agent"})
    out = None
    for k in range(round(seconds / 0.1)):
        t = round(k * 0.1, 9)
        inbox: tuple[object, ...] = (PathMsg("agent", "agent", k + 1, t, ("agent",)),)
        if k % base_every == 0:
            inbox += (bcn("base", t, 0.0, 0.0, k, Role.BASE, False, reports={"r1": 100}),)
        if k % agent_every == 0:
            inbox += (bcn("agent", t, 18.0, 0.0, k, Role.AGENT, True, reports={"r1": 100}),)
        out = r1.step(t, BrainInputs(Pose(9.0, 0.0, 0.0), routes, inbox))  # type: ignore[arg-type]
    assert out is not None
    return out


def test_a_relay_stands_nearer_the_end_of_its_weaker_link() -> None:
    # both links 9 m; the agent's measures 0.5, the base's 1.0: the relay moves towards
    # the agent, by relay_balance_gain x 0.5 = 0.25 of the link, bounded to 0.2
    out = relay_between(P, agent_every=2)
    assert out.role is Role.ON_PATH and out.target is not None
    assert abs(out.target[0] - (0.5 + P.relay_balance_max) * 18.0) < 1e-6 and abs(out.target[1]) < 1e-6
    assert out.vx_mps > 0.0
    # both links measured alike: the midpoint, and no pull either way
    even = relay_between(P, agent_every=1)
    assert even.target == (9.0, 0.0) and abs(even.vx_mps) < 1e-6
    # the paper's rule (distance only) and a zero gain keep the midpoint
    for params in (dataclasses.replace(P, link_awareness="distance"),
                   dataclasses.replace(P, relay_balance_gain=0.0)):
        assert relay_between(params, agent_every=2).target == (9.0, 0.0)


def test_a_relay_closes_up_on_a_weak_predecessor_link_only_if_the_other_is_better() -> None:
    # the base's link measures 0.33 (< lq_hold): with the agent's at 1.0 the relay
    # closes up on the base (quality hold) ...
    out = relay_between(P, agent_every=1, base_every=3)
    assert out.vx_mps < -0.05
    # ... but with the agent's weaker still (0.25) closing up would weaken the weaker
    # link: it stands off the middle towards the agent instead
    out = relay_between(P, agent_every=4, base_every=3)
    assert out.vx_mps > 0.0 and out.target is not None and out.target[0] > 9.0


def test_a_waiting_agent_backs_off_on_a_link_measured_very_weak() -> None:
    # a third of r1's beacons: 0.33, below lq_hold (wait) and agent_backoff_lq (0.35)
    out = run_agent(P, 10.0, every=3)[-1]
    assert out.role is Role.AGENT_WAITING and out.target == (0.0, 0.0) and out.vx_mps < -0.05
    # below lq_hold but above the back-off threshold: it waits where it stands
    out = run_agent(dataclasses.replace(P, agent_backoff_lq=0.3), 10.0, every=3)[-1]
    assert out.role is Role.AGENT_WAITING and (out.vx_mps, out.vy_mps) == (0.0, 0.0)


def test_the_agent_waits_on_a_weak_link_farther_up_its_path() -> None:
    # its own link (10 m, every beacon heard both ways) is good; r1 beacons that its
    # route to the base has a link measured 0.45 (< lq_path_hold): the agent waits
    # where it stands, and at 0.30 (< agent_backoff_lq) it backs towards r1
    out = run_agent(P, 10.0, every=1, route_lq=45)[-1]
    assert out.role is Role.AGENT_WAITING and (out.vx_mps, out.vy_mps) == (0.0, 0.0)
    out = run_agent(P, 10.0, every=1, route_lq=30)[-1]
    assert out.role is Role.AGENT_WAITING and out.target == (0.0, 0.0) and out.vx_mps < -0.05
    # a good path, or the paper's rule (distance only): it walks on
    assert run_agent(P, 10.0, every=1, route_lq=60)[-1].role is Role.AGENT
    assert run_agent(dataclasses.replace(P, link_awareness="distance"), 10.0, every=1,
                     route_lq=30)[-1].role is Role.AGENT


def route_lq_of_r1(base_every: int, base_route_lq: int, hop: str = "base") -> int:
    """r1's own beacon after 4 s: its first hop towards the base is ``hop``, whose
    beacons reach r1 one in ``base_every`` and report hearing all of r1's."""
    r1 = Brain("r1", "robot", "base", "agent", P)
    routes = RouteView({"base": hop, hop: hop} if hop != "none" else {})
    own = None
    for k in range(40):
        t = round(k * 0.1, 9)
        inbox = (bcn(hop if hop != "none" else "base", t, 0.0, 0.0, k, Role.ON_PATH, True,
                     reports={"r1": 100}, route_lq=base_route_lq),) if k % base_every == 0 else ()
        out = r1.step(t, BrainInputs(Pose(9.0, 0.0, 0.0), routes, inbox))
        own = [o.msg for o in out.outbox if isinstance(o.msg, Beacon)] or own
    assert own
    return own[-1].route_lq


def test_a_node_beacons_the_weakest_measured_link_of_its_route() -> None:
    # its own link measured 1.0, its first hop's route 0.8: 80
    assert route_lq_of_r1(1, 80, hop="r2") == 80
    # its own link measured 0.5 (half of r2's beacons heard), r2's route 0.8: 50
    assert route_lq_of_r1(2, 80, hop="r2") == 50
    # no route to the base: 0
    assert route_lq_of_r1(1, 80, hop="none") == 0


def test_the_agent_takes_the_outer_line_of_a_turn_to_keep_its_first_hop_in_sight() -> None:
    # r1 back in the first leg of the L; the agent turning up the second leg. Straight
    # on, a metre ahead, the line to r1 grazes the inner corner (18, 2): the wall would
    # cut a good link at once. Aside towards the outer wall r1 stays in sight.
    kw = dict(walls=tuple(L_WALLS), y=1.0, pred_xy=(6.0, 0.0), goal=(20.0, 14.0), seconds=1.0)
    out = run_agent(P, 19.5, 1, **kw)[-1]  # type: ignore[arg-type]
    assert out.role is Role.AGENT and out.target is not None and out.target[0] > 20.0
    assert out.vx_mps > abs(out.vy_mps) * 0.5  # heading out towards the outer line
    straight = run_agent(dataclasses.replace(P, agent_sight_offset_m=0.0), 19.5, 1,
                         **kw)[-1]  # type: ignore[arg-type]
    assert straight.target == (20.0, 14.0) and straight.vx_mps < 0.1 * straight.vy_mps


def test_off_path_robots_leave_a_short_agent_link_for_the_next_one_up_the_chain() -> None:
    # the agent on its way home 1 m from r1, r1 21 m from the base: a free robot at the
    # middle of the agent's link would stand in the agent's way (and no relay is wanted
    # there); it takes r1's link to the base instead
    def target(agent_x: float) -> tuple[float, float] | None:
        b = Brain("h", "robot", "base", "agent", P)
        routes = RouteView({"base": "r1", "r1": "r1", "agent": "agent"})
        out = None
        for k in range(20):
            t = round(k * 0.1, 9)
            agent = Beacon("agent", t, agent_x, 0.0, 0.0, 0.0, 0.0, Role.AGENT, True, "r1", None,
                           "r1", None, k % BEACON_SEQ_MODULUS)
            inbox = (bcn("base", t, 0.0, 0.0, k, Role.BASE, False), agent,
                     bcn("r1", t, 21.0, 0.0, k))
            out = b.step(t, BrainInputs(Pose(20.0, 1.0, 0.0), routes, inbox))
        assert out is not None and out.role is Role.OFF_PATH
        return out.target

    far = target(26.0)  # a 5 m link: its middle
    assert far is not None and math.isclose(far[0], 23.5, abs_tol=0.5)
    near = target(22.0)  # 1 m: the middle of r1's link to the base
    assert near is not None and math.isclose(near[0], 10.5, abs_tol=0.5)
