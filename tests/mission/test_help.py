"""The help protocol: a stretched link gets exactly one helper, which goes to the
link's midpoint and is released when no longer needed."""

from __future__ import annotations

import math

import pytest

from manetd.mission.brain import Brain
from manetd.mission.messages import HelpAssign, HelpOffer, HelpRelease, HelpRequest
from manetd.mission.params import BrainParams
from manetd.mission.role import Role

from .mission_world import ToyTeam

POS = {"base": (0.0, 0.0), "r1": (1.0, 0.0), "agent": (18.0, 0.0), "r2": (0.0, 3.0), "r3": (2.0, -2.0)}
MIDPOINT = (9.5, 0.0)  # of the stretched link r1-agent (17 m > 0.75 * 22 m)


def make_team(off_path: tuple[str, ...] = ("r2", "r3")) -> ToyTeam:
    params = BrainParams()
    routes = {
        "agent": {"r1": "r1", "base": "r1", "r2": "r1", "r3": "r1"},
        "r1": {"base": "base", "agent": "agent", "r2": "r2", "r3": "r3"},
        "base": {"r1": "r1", "agent": "r1", "r2": "r2", "r3": "r3"},
        "r2": {"base": "base", "r1": "r1", "agent": "r1", "r3": "r1"},
        "r3": {"base": "base", "r1": "r1", "agent": "r1", "r2": "r1"},
    }
    links = {frozenset(p) for p in [("base", "r1"), ("r1", "agent")]}
    for r in off_path:
        links |= {frozenset((r, "base")), frozenset((r, "r1"))}
    kinds = {"base": "base", "agent": "agent", "r1": "robot", "r2": "robot", "r3": "robot"}
    brains = {n: Brain(n, k, "base", "agent", params) for n, k in kinds.items()}  # type: ignore[arg-type]
    return ToyTeam(brains, dict(POS), move=False, links=links, routes=routes)


def test_stretched_link_gets_exactly_one_helper_the_closest_offerer() -> None:
    team = make_team()
    out = team.run(3.0)
    assert out["r1"].role is Role.ON_PATH and out["r1"].successor == "agent"
    requests = team.messages(HelpRequest)
    assert sorted((s, str(d)) for _, s, d, _ in requests) == [("r1", "r2"), ("r1", "r3")]
    assert len({m.request_id for _, _, _, m in requests}) == 1
    offers = team.messages(HelpOffer)
    assert sorted(s for _, s, _, _ in offers) == ["r2", "r3"]
    assigns = team.messages(HelpAssign)
    assert len(assigns) == 1
    _, sender, dest, msg = assigns[0]
    assert (sender, dest, msg.helper) == ("r1", "r3", "r3")  # r3 is 7.8 m away, r2 10 m
    assert (msg.a, msg.b) == ("r1", "agent")
    assert (msg.x_m, msg.y_m) == pytest.approx(MIDPOINT)
    assert out["r1"].help_requests_sent == 1
    # the helper heads for the midpoint; the other stays off path
    r3 = out["r3"]
    assert r3.role is Role.HELPER and r3.target == pytest.approx(MIDPOINT)
    want = math.atan2(MIDPOINT[1] - POS["r3"][1], MIDPOINT[0] - POS["r3"][0])
    assert abs(math.atan2(r3.vy_mps, r3.vx_mps) - want) < 1e-6
    assert out["r2"].role is Role.OFF_PATH


def test_helper_is_released_when_the_link_is_no_longer_stretched() -> None:
    team = make_team()
    team.run(3.0)
    assert team.last["r3"].role is Role.HELPER
    t0 = team.now_s
    team.positions["agent"] = (10.0, 0.0)  # 9 m < 0.6 * 22 m
    out = team.run(1.0)
    releases = team.messages(HelpRelease, since_s=t0)
    assert [(s, d, m.helper) for _, s, d, m in releases] == [("r1", "r3", "r3")]
    assert out["r3"].role is Role.OFF_PATH
    assert len(team.messages(HelpAssign)) == 1
    assert out["r1"].help_requests_sent == 1


def test_helper_is_released_once_it_is_on_the_path() -> None:
    team = make_team()
    team.run(3.0)
    t0 = team.now_s
    # routing now takes the agent's traffic through the helper
    assert team.routes is not None and team.links is not None
    team.routes["agent"] = {"r3": "r3", "r1": "r3", "base": "r3", "r2": "r3"}
    team.routes["r3"]["agent"] = "agent"
    team.routes["r3"]["base"] = "r1"
    team.links.add(frozenset(("r3", "agent")))
    out = team.run(1.0)
    assert out["r3"].role is Role.ON_PATH
    assert (out["r3"].predecessor, out["r3"].successor) == ("r1", "agent")
    # the helper tells its requester it is done; the requester forgets it, silently
    releases = team.messages(HelpRelease, since_s=t0)
    assert [(s, d, m.helper) for _, s, d, m in releases] == [("r3", "r1", "r3")]
    assert team.brains["r1"].requester.state == "idle"
    assert out["r1"].successor == "r3"


def test_no_offer_no_assignment() -> None:
    team = make_team(off_path=())
    out = team.run(3.0)
    assert team.messages(HelpAssign) == []
    assert team.messages(HelpRequest) == []
    assert out["r1"].help_requests_sent == 0


def test_helper_leaves_an_inner_link_for_the_link_to_the_agent() -> None:
    from manetd.mission.help import HelpResponder

    r = HelpResponder("h", "agent", BrainParams())
    inner = HelpRequest("r1", 7, "r1", "r2", 10.0, 0.0, 0.0)
    offer = r.on_request(inner, 0.0, (8.0, 0.0), free=True)
    assert offer is not None and offer.distance_m == pytest.approx(2.0)
    assert r.on_assign(HelpAssign("r1", 7, "h", "r1", "r2", 10.0, 0.0), 0.4, free=True) == (None, None)
    # another inner link: ignored while helping
    assert r.on_request(HelpRequest("r3", 1, "r3", "r4", 0.0, 0.0, 1.0), 1.0, (8.0, 0.0), free=False) is None
    # the link to the agent: offered, and taken with a word to the first requester
    front = HelpRequest("r2", 3, "r2", "agent", 20.0, 0.0, 2.0)
    assert r.on_request(front, 2.0, (9.0, 0.0), free=False) is not None
    reason, notice = r.on_assign(HelpAssign("r2", 3, "h", "r2", "agent", 20.0, 0.0), 2.3, free=False)
    assert reason is None and notice is not None
    assert notice[0] == "r1" and notice[1] == HelpRelease("h", 7, "h")
    assert r.assignment is not None and r.assignment.sender == "r2"
    # now on a link to the agent: no more switching
    assert r.on_request(HelpRequest("r4", 1, "r4", "agent", 30.0, 0.0, 3.0), 3.0, (9.0, 0.0),
                        free=False) is None


def test_requester_forgets_an_assign_the_helper_never_took() -> None:
    from manetd.mission.help import HelpRequester

    q = HelpRequester("r1", BrainParams(help_confirm_s=1.0, help_retry_s=1.0))
    sent = q.start(0.0, "r1", "agent", (5.0, 0.0), ["h"])
    assert [d for d, _ in sent] == ["h"] and q.requests_sent == 1
    assert q.on_offer(HelpOffer("h", "r1", 1, 3.0)) is None
    res = q.poll(0.3, (5.0, 0.0), Role.OFF_PATH, False, True)
    assert res is not None and isinstance(res[1], HelpAssign) and q.state == "assigned"
    # the assign was lost: h still beacons as a free off-path robot
    assert q.poll(1.0, (5.0, 0.0), Role.OFF_PATH, False, True) is None and q.state == "assigned"
    assert q.poll(1.4, (5.0, 0.0), Role.OFF_PATH, False, True) is None
    assert q.state == "idle" and q.unconfirmed == 1
    # a helper that took it up (beacons as HELPER) is kept
    q.start(2.5, "r1", "agent", (5.0, 0.0), ["h"])
    q.on_offer(HelpOffer("h", "r1", 2, 3.0))
    q.poll(2.9, (5.0, 0.0), Role.OFF_PATH, False, True)
    assert q.poll(10.0, (5.0, 0.0), Role.HELPER, False, True) is None and q.state == "assigned"


def _short_link_requests(agent_was_cut: bool) -> list[HelpRequest]:
    from manetd.geometry import Pose
    from manetd.mission.brain import BrainInputs
    from manetd.mission.messages import Beacon, PathMsg
    from manetd.mission.routeview import RouteView

    r1 = Brain("r1", "robot", "base", "agent", BrainParams())
    routes = RouteView({"base": "base", "agent": "agent", "r2": "r2"})
    sent: list[HelpRequest] = []
    for k in range(30):
        t = k * 0.1
        role = Role.AGENT_HALTED if agent_was_cut and k < 3 else Role.AGENT
        inbox = (Beacon("agent", t, 10.0, 0.0, 0.0, 0.0, 0.0, role, role is Role.AGENT,
                        None, None, None, None),
                 Beacon("base", t, -10.0, 0.0, 0.0, 0.0, 0.0, Role.BASE, False, None, None, None, None),
                 Beacon("r2", t, 0.0, 3.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, None, None),
                 *((PathMsg("agent", "agent", k, t, ("agent",)),) if k >= 3 else ()))
        o = r1.step(t, BrainInputs(Pose(0.0, 0.0, 0.0), routes, inbox))
        sent += [og.msg for og in o.outbox if isinstance(og.msg, HelpRequest)]
    return sent


def test_a_link_to_the_agent_that_broke_asks_for_help_at_any_length() -> None:
    assert _short_link_requests(agent_was_cut=False) == []  # 10 m: nothing to ask
    reqs = _short_link_requests(agent_was_cut=True)  # nobody answers: asked again every 1 s
    assert len(reqs) == 3
    assert {(r.a, r.b, r.links_to_agent, r.x_m, r.y_m) for r in reqs} == {("r1", "agent", 1, 5.0, 0.0)}
