"""Neighbour expiry, path membership (join, forward, leave), lost predecessor."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

from manetd.geometry import Pose
from manetd.mission.brain import Brain, BrainInputs, BrainOutputs
from manetd.mission.messages import Beacon, Message, PathMsg
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

P = BrainParams(neighbour_timeout_s=1.0, path_timeout_s=1.0)


def beacon(sender: str, t: float, x: float, y: float, role: Role = Role.OFF_PATH) -> Beacon:
    return Beacon(sender, t, x, y, 0.0, 0.0, 0.0, role, role is Role.ON_PATH, None, None, None, None)


def path(seq: int, sender: str = "agent", hops: tuple[str, ...] = ("agent",)) -> PathMsg:
    return PathMsg(sender=sender, origin="agent", seq=seq, time_s=0.0, hops=hops)


ORIGIN = Pose(0.0, 0.0, 0.0)


def step(b: Brain, t: float, routes: RouteView, inbox: Sequence[Message] = (),
         pose: Pose = ORIGIN) -> BrainOutputs:
    return b.step(t, BrainInputs(pose, routes, tuple(inbox)))


def forwarded(o: BrainOutputs) -> list[tuple[str | None, PathMsg]]:
    return [(og.dest, og.msg) for og in o.outbox if isinstance(og.msg, PathMsg)]


def neighbours(snap: dict[str, object]) -> list[dict[str, Any]]:
    return cast(list[dict[str, Any]], snap["neighbours"])


def toward(o: BrainOutputs, to: tuple[float, float], frm: tuple[float, float] = (0.0, 0.0)) -> bool:
    want = math.atan2(to[1] - frm[1], to[0] - frm[0])
    return (math.hypot(o.vx_mps, o.vy_mps) > 0.05
            and abs(math.remainder(math.atan2(o.vy_mps, o.vx_mps) - want, 2 * math.pi)) < 1e-6)


def test_stale_neighbours_expire_from_table_and_collision_avoidance() -> None:
    r1 = Brain("r1", "robot", "base", "agent", P)
    routes = RouteView({"base": "base", "agent": "r3", "r2": "r2", "r3": "r3"})
    base, r3 = (10.0, 0.0), (10.0, 4.0)  # off path: heads for their midpoint (10, 2)
    # r2 sits 0.45 m ahead, inside the 0.5 m safety distance, in the way
    o = step(r1, 0.0, routes, [beacon("base", 0.0, *base, role=Role.BASE), beacon("r2", 0.0, 0.45, 0.0),
                               beacon("r3", 0.0, *r3)])
    assert o.target == (10.0, 2.0)
    assert o.vx_mps < 0.0  # backs off from r2 instead of driving into it
    o = step(r1, 1.0, routes, [beacon("base", 1.0, *base, role=Role.BASE), beacon("r3", 1.0, *r3)])
    assert o.vx_mps < 0.0  # r2 heard 1.0 s ago: still a neighbour
    snap = r1.snapshot()
    assert {n["id"] for n in neighbours(snap)} == {"base", "r2", "r3"}
    o = step(r1, 1.6, routes, [beacon("base", 1.6, *base, role=Role.BASE)])
    snap = r1.snapshot()
    ages = {n["id"]: n["age_s"] for n in neighbours(snap)}
    assert set(ages) == {"base", "r3"} and abs(ages["r3"] - 0.6) < 1e-9
    assert toward(o, (10.0, 2.0))  # r2 expired: no longer an obstacle
    assert "r2" in cast(list[str], snap["known_nodes"])  # last known position kept


def test_path_membership_joins_forwards_and_drops_when_messages_stop() -> None:
    r1 = Brain("r1", "robot", "base", "agent", P)
    routes = RouteView({"base": "base", "agent": "agent"})
    t = 0.0
    for k in range(20):
        t = round(k * 0.1, 9)
        o = step(r1, t, routes, [path(k + 1), beacon("base", t, -10.0, 0.0, Role.BASE),
                                 beacon("agent", t, 10.0, 2.0, Role.AGENT)])
        assert forwarded(o) == [("base", PathMsg("r1", "agent", k + 1, 0.0, ("agent", "r1")))]
        assert (o.role, o.on_path, o.predecessor, o.successor) == (Role.ON_PATH, True, "base", "agent")
    # path messages stop; beacons go on
    seen = []
    for k in range(20, 40):
        t = round(k * 0.1, 9)
        o = step(r1, t, routes, [beacon("base", t, -10.0, 0.0, Role.BASE),
                                 beacon("agent", t, 10.0, 2.0, Role.AGENT)])
        assert forwarded(o) == []
        seen.append((t, o.role, o.on_path, o.successor))
    still = [s for s in seen if s[0] <= 1.9 + 1.0]
    gone = [s for s in seen if s[0] > 1.9 + 1.0 + 1e-9]
    assert all(s[1:] == (Role.ON_PATH, True, "agent") for s in still)
    assert gone and all(s[1:] == (Role.OFF_PATH, False, None) for s in gone)


def test_duplicates_loops_and_foreign_origins_are_not_forwarded() -> None:
    r1 = Brain("r1", "robot", "base", "agent", P)
    routes = RouteView({"base": "base", "r2": "r2", "agent": "r2"})
    o = step(r1, 0.0, routes, [path(5, "r2", ("agent", "r2")), path(5, "r2", ("agent", "r2")),
                               path(4, "r2", ("agent", "r2"))])
    assert len(forwarded(o)) == 1
    o = step(r1, 0.1, routes, [path(6, "r2", ("agent", "r1", "r2")),  # r1 already on it: a loop
                               PathMsg("r2", "intruder", 7, 0.0, ("intruder",)),
                               path(8, "r2", ("agent",) + ("x",) * 70)])
    assert forwarded(o) == []
    d = r1.dropped
    assert d["path_duplicate"] == 2 and d["path_loop"] == 1 and d["path_bad_origin"] == 1
    assert d["path_too_long"] == 1
    # routing loop: own first hop towards the base is the one it came from
    o = step(r1, 0.2, RouteView({"base": "r2", "r2": "r2"}), [path(9, "r2", ("agent", "r2"))])
    assert forwarded(o) == [] and r1.dropped["path_route_loop"] == 1


def test_lost_predecessor_goes_to_its_last_known_position_and_recovers() -> None:
    r1 = Brain("r1", "robot", "base", "agent", P)
    routes = RouteView({"base": "r0", "r0": "r0", "agent": "agent"})
    last = (-8.0, 2.0)
    for k in range(10):
        t = round(k * 0.1, 9)
        o = step(r1, t, routes, [path(k + 1), beacon("r0", t, *last, Role.ON_PATH),
                                 beacon("agent", t, 10.0, 0.0, Role.AGENT)])
    assert o.role is Role.ON_PATH and o.predecessor == "r0"
    roles = []
    for k in range(10, 30):  # r0 falls silent at 0.9 s; the agent keeps going
        t = round(k * 0.1, 9)
        o = step(r1, t, routes, [path(k + 1), beacon("agent", t, 10.0, 0.0, Role.AGENT)])
        roles.append((t, o.role))
    assert all(r is Role.ON_PATH for t, r in roles if t <= 1.9)
    assert all(r is Role.LOST_PREDECESSOR for t, r in roles if t > 1.9 + 1e-9)
    assert o.target == last and o.predecessor == "r0" and toward(o, last)
    # the route to the base goes away too: still heading for r0's last position
    o = step(r1, 3.0, RouteView({"agent": "agent"}), [path(31)])
    assert o.role is Role.LOST_PREDECESSOR and toward(o, last)
    # r0 is back
    o = step(r1, 3.1, routes, [path(32), beacon("r0", 3.1, -7.0, 2.0, Role.ON_PATH)])
    assert o.role is Role.ON_PATH and o.target == ((-7.0 + 10.0) / 2, 1.0)
