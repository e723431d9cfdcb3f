"""The help protocol: a stretched link gets exactly one helper, which goes to the
link's midpoint and is released when no longer needed."""

from __future__ import annotations

import math

import pytest
from mission_world import ToyTeam

from manetd.mission.brain import Brain
from manetd.mission.messages import HelpAssign, HelpOffer, HelpRelease, HelpRequest
from manetd.mission.params import BrainParams
from manetd.mission.role import Role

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
    releases = team.messages(HelpRelease, since_s=t0)
    assert [d for _, _, d, _ in releases] == ["r3"]
    assert out["r1"].successor == "r3"


def test_no_offer_no_assignment() -> None:
    team = make_team(off_path=())
    out = team.run(3.0)
    assert team.messages(HelpAssign) == []
    assert team.messages(HelpRequest) == []
    assert out["r1"].help_requests_sent == 0
