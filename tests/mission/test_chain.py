"""A chain base - r1 - r2 - agent (plus an off-path r3) given as routing tables and
beacons: roles, predecessor/successor, path forwarding and where each one heads."""

from __future__ import annotations

import json
import math
from typing import Any, cast

import pytest

from manetd.mission.brain import Brain
from manetd.mission.messages import PathMsg
from manetd.mission.params import BrainParams
from manetd.mission.role import Role

from .mission_world import ToyTeam

POS = {"base": (0.0, 0.0), "r1": (8.0, 3.0), "r2": (15.0, -2.0), "agent": (30.0, 0.0),
       "r3": (10.0, -8.0)}
ROUTES = {
    "base": {"r1": "r1", "r2": "r1", "agent": "r1", "r3": "r3"},
    "r1": {"base": "base", "r2": "r2", "agent": "r2", "r3": "r3"},
    "r2": {"r1": "r1", "base": "r1", "agent": "agent", "r3": "r3"},
    "agent": {"r2": "r2", "r1": "r2", "base": "r2", "r3": "r2"},
    "r3": {"base": "base", "r2": "r2", "r1": "r1", "agent": "r2"},
}
LINKS = {frozenset(p) for p in [("base", "r1"), ("r1", "r2"), ("r2", "agent"),
                                ("r3", "base"), ("r3", "r2"), ("r3", "r1")]}


def make_team(policy: str = "between_first_hops") -> ToyTeam:
    params = BrainParams(off_path_policy=policy)  # type: ignore[arg-type]
    kinds = {"base": "base", "agent": "agent", "r1": "robot", "r2": "robot", "r3": "robot"}
    brains = {n: Brain(n, k, "base", "agent", params,  # type: ignore[arg-type]
                       waypoints=[(40.0, 0.0)] if k == "agent" else ())
              for n, k in kinds.items()}
    return ToyTeam(brains, dict(POS), move=False, links=set(LINKS), routes=ROUTES)


def heading_error_rad(vx: float, vy: float, frm: tuple[float, float], to: tuple[float, float]) -> float:
    want = math.atan2(to[1] - frm[1], to[0] - frm[0])
    return abs(math.remainder(math.atan2(vy, vx) - want, 2 * math.pi))


def mid(a: str, b: str) -> tuple[float, float]:
    return ((POS[a][0] + POS[b][0]) / 2, (POS[a][1] + POS[b][1]) / 2)


def test_roles_predecessors_successors_and_targets() -> None:
    team = make_team()
    out = team.run(1.0)
    assert out["base"].role is Role.BASE and (out["base"].vx_mps, out["base"].vy_mps) == (0.0, 0.0)
    assert out["agent"].role is Role.AGENT and out["agent"].predecessor == "r2"
    r1, r2, r3 = out["r1"], out["r2"], out["r3"]
    assert (r1.role, r1.on_path, r1.predecessor, r1.successor) == (Role.ON_PATH, True, "base", "r2")
    assert (r2.role, r2.on_path, r2.predecessor, r2.successor) == (Role.ON_PATH, True, "r1", "agent")
    assert (r3.role, r3.on_path, r3.predecessor, r3.successor) == (Role.OFF_PATH, False, None, None)
    # on path: the midpoint of predecessor and successor, straight at it, at full speed
    assert r1.target == pytest.approx(mid("base", "r2"))
    assert r2.target == pytest.approx(mid("r1", "agent"))
    for name, o in (("r1", r1), ("r2", r2)):
        assert o.target is not None
        assert heading_error_rad(o.vx_mps, o.vy_mps, POS[name], o.target) < 1e-6
        assert math.hypot(o.vx_mps, o.vy_mps) == pytest.approx(0.2)
    # off path, between its first hops towards base (base) and agent (r2)
    assert r3.target == pytest.approx(mid("base", "r2"))
    assert heading_error_rad(r3.vx_mps, r3.vy_mps, POS["r3"], mid("base", "r2")) < 1e-6
    # the agent heads for its first waypoint
    assert heading_error_rad(out["agent"].vx_mps, out["agent"].vy_mps, POS["agent"], (40.0, 0.0)) < 1e-6


def test_path_message_is_forwarded_hop_by_hop_towards_the_base() -> None:
    team = make_team()
    team.run(1.0)
    paths = team.messages(PathMsg)
    dest_of = {s: d for _, s, d, _ in paths}
    assert dest_of == {"agent": "r2", "r2": "r1", "r1": "base"}  # not base, not r3
    last = [m for _, s, _, m in paths if s == "r1"][-1]
    assert last.hops == ("agent", "r2", "r1") and last.origin == "agent" and last.sender == "r1"
    # same sequence numbers all the way down
    seqs = {s: {m.seq for _, s2, _, m in paths if s2 == s} for s in ("agent", "r2", "r1")}
    assert seqs["r1"] <= seqs["r2"] <= seqs["agent"]
    # one path message per 0.1 s period from the agent
    assert len(seqs["agent"]) == 10


def test_off_path_policy_base_first_node_uses_base_and_the_path_node_next_to_it() -> None:
    team = make_team("base_first_node")
    out = team.run(1.0)
    r3 = out["r3"]
    assert r3.role is Role.OFF_PATH
    assert r3.target == pytest.approx(mid("base", "r1"))  # r1 is the path node next to the base
    assert heading_error_rad(r3.vx_mps, r3.vy_mps, POS["r3"], mid("base", "r1")) < 1e-6


def test_beacons_carry_role_and_path_links() -> None:
    team = make_team()
    team.run(1.0)
    snap = team.brains["r3"].snapshot()
    ids = {n["id"]: n for n in cast(list[dict[str, Any]], snap["neighbours"])}
    assert set(ids) == {"base", "r1", "r2"}
    assert ids["r1"]["on_path"] is True and ids["r1"]["role"] == "on_path"
    assert ids["base"]["role"] == "base"
    assert snap["role"] == "off_path"
    for b in team.brains.values():  # what `manetd status` prints
        assert json.loads(json.dumps(b.snapshot()))["node"] == b.node_id
