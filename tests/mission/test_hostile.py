"""Hostile but well-typed inputs: the Brain never raises, counts what it drops, keeps
what it had, and its outputs stay sane."""

from __future__ import annotations

import math
from typing import Any, cast

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manetd.geometry import Obstacle, Pose
from manetd.mission.brain import Brain, BrainInputs
from manetd.mission.messages import (
    Beacon,
    HelpAssign,
    HelpOffer,
    HelpRelease,
    HelpRequest,
    Message,
    PathMsg,
)
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

NAMES = st.sampled_from(["base", "agent", "r1", "r2", "r3", "", "ghost", "r1\x00"])
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([1e308, -1e308, 0.0, 1e-300])
OK_FLOAT = st.floats(-50.0, 50.0)
FLOAT = OK_FLOAT | ANY_FLOAT
MAYBE_NAME = st.none() | NAMES
INT = st.integers(-(2**63), 2**63)

MESSAGES: st.SearchStrategy[Message] = st.one_of(
    st.builds(Beacon, NAMES, FLOAT, FLOAT, FLOAT, FLOAT, FLOAT, FLOAT, st.sampled_from(Role),
              st.booleans(), MAYBE_NAME, MAYBE_NAME, MAYBE_NAME, MAYBE_NAME),
    st.builds(PathMsg, NAMES, NAMES, INT, FLOAT, st.lists(NAMES, max_size=6).map(tuple)),
    st.builds(HelpRequest, NAMES, INT, NAMES, NAMES, FLOAT, FLOAT, FLOAT, INT),
    st.builds(HelpOffer, NAMES, NAMES, INT, FLOAT),
    st.builds(HelpAssign, NAMES, INT, NAMES, NAMES, NAMES, FLOAT, FLOAT),
    st.builds(HelpRelease, NAMES, INT, NAMES),
)
ROUTES = st.dictionaries(NAMES, NAMES, max_size=6).map(RouteView)
TICK = st.tuples(st.lists(MESSAGES, max_size=8), ROUTES,
                 st.lists(st.builds(Obstacle, OK_FLOAT, OK_FLOAT, OK_FLOAT, OK_FLOAT), max_size=3))


def finite_fields(msg: Message) -> bool:
    return all(math.isfinite(v) for v in vars_of(msg) if isinstance(v, float))


def vars_of(msg: Message) -> list[object]:
    return [getattr(msg, s) for s in msg.__slots__]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["base", "agent", "robot"]), ticks=st.lists(TICK, min_size=1, max_size=12))
def test_never_raises_and_outputs_stay_sane(kind: str, ticks: list[Any]) -> None:
    p = BrainParams()
    me = {"base": "base", "agent": "agent", "robot": "r1"}[kind]
    brain = Brain(me, kind, "base", "agent", p, waypoints=[(5.0, 5.0)])  # type: ignore[arg-type]
    for k, (inbox, routes, obstacles) in enumerate(ticks):
        o = brain.step(k * 0.1, BrainInputs(Pose(1.0, 2.0, 0.3), routes, tuple(inbox), tuple(obstacles)))
        assert math.isfinite(o.vx_mps) and math.isfinite(o.vy_mps)
        assert math.hypot(o.vx_mps, o.vy_mps) <= p.v_max_mps + 1e-12
        for og in o.outbox:
            assert og.msg.sender == me and og.dest != me
            assert finite_fields(og.msg)
            if isinstance(og.msg, PathMsg):
                assert og.msg.hops.count(me) == 1 and og.dest not in og.msg.hops
    assert brain.snapshot()["node"] == me


def test_bad_beacon_changes_nothing_and_is_counted() -> None:
    brain = Brain("r1", "robot", "base", "agent", BrainParams())
    routes = RouteView({"base": "base"})
    good = Beacon("base", 0.0, 3.0, 4.0, 0.0, 0.0, 0.0, Role.BASE, False, None, None, None, None)
    brain.step(0.0, BrainInputs(Pose(0.0, 0.0, 0.0), routes, (good,)))
    for bad in (Beacon("base", 0.1, math.nan, 4.0, 0.0, 0.0, 0.0, Role.BASE, False, None, None, None, None),
                Beacon("base", 0.1, 3.0, math.inf, 0.0, 0.0, 0.0, Role.BASE, False, None, None, None, None),
                Beacon("base", 0.1, 3.0, 4.0, 0.0, 1e309, 0.0, Role.BASE, False, None, None, None, None),
                Beacon("base", 0.1, 3e7, 4.0, 0.0, 0.0, 0.0, Role.BASE, False, None, None, None, None)):
        brain.step(0.1, BrainInputs(Pose(0.0, 0.0, 0.0), routes, (bad,)))
    assert brain.table.last_position("base") == (3.0, 4.0)
    assert brain.table.age_s("base", 0.1) == 0.1
    assert brain.dropped["non_finite"] == 4


def test_ill_typed_beacon_is_dropped_as_malformed_and_the_rest_of_its_run_kept() -> None:
    """A beacon whose fields are of the wrong type (built in-process, past the codec)
    is dropped and counted, and the beacons beside it in the inbox still count."""
    brain = Brain("r1", "robot", "base", "agent", BrainParams())
    routes = RouteView({"base": "base"})

    def beacon(sender: str, x: Any, seq: Any = 0) -> Beacon:
        return Beacon(sender, 0.0, x, 4.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, None, None, seq)

    inbox = (beacon("r2", 3.0), beacon("r3", "3.0"), beacon("r4", None), beacon("r5", 1.0, seq="7"),
             beacon("base", 5.0))
    brain.step(0.0, BrainInputs(Pose(0.0, 0.0, 0.0), routes, inbox))
    assert brain.dropped == {"malformed": 2, "bad_link_report": 1}
    assert sorted(brain.table.entries) == ["base", "r2"] and sorted(brain.links.nodes()) == ["base", "r2"]


def test_foreign_help_messages_are_ignored() -> None:
    brain = Brain("r1", "robot", "base", "agent", BrainParams())
    routes = RouteView({"base": "base", "agent": "base"})
    pose = Pose(0.0, 0.0, 0.0)
    inbox: tuple[object, ...] = (
        HelpAssign("r9", 1, "r2", "r9", "agent", 5.0, 5.0),   # for someone else
        HelpAssign("r9", 2, "r1", "r9", "agent", 5.0, 5.0),   # for us, but we never offered
        HelpRelease("r9", 3, "r1"),                           # nothing to release
        HelpOffer("r2", "r1", 1, 3.0),                        # we never asked
        object(),                                             # not a message
    )
    o = brain.step(0.0, BrainInputs(pose, routes, cast(tuple[Message, ...], inbox)))
    assert o.role is Role.OFF_PATH and brain.responder.assignment is None
    d = brain.dropped
    assert (d["help_assign_not_for_us"], d["help_assign_unoffered"], d["help_release_unknown"],
            d["help_offer_stale"], d["unknown_message"]) == (1, 1, 1, 1, 1)


def test_table_stays_bounded_under_a_flood_of_senders() -> None:
    brain = Brain("r1", "robot", "base", "agent", BrainParams(max_known_nodes=16))
    routes = RouteView({})
    for k in range(10):
        inbox = tuple(Beacon(f"n{k}-{i}", 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False,
                             None, None, None, None) for i in range(20))
        brain.step(k * 0.1, BrainInputs(Pose(0.0, 0.0, 0.0), routes, inbox))
    assert len(brain.table) == 16
    assert all(n.startswith("n9-") for n in brain.table.nodes())


def test_bad_pose_stops_and_sends_no_beacon() -> None:
    brain = Brain("r1", "robot", "base", "agent", BrainParams())
    o = brain.step(0.0, BrainInputs(Pose(math.nan, 0.0, 0.0), RouteView({"base": "base"})))
    assert (o.vx_mps, o.vy_mps, o.outbox) == (0.0, 0.0, ())
    assert brain.dropped["bad_pose"] == 1


def test_one_beacon_object_is_checked_once_per_tick_but_judged_by_each_receiver(monkeypatch: Any) -> None:
    """The simulator hands every receiver of a broadcast the same Beacon: its figures
    are checked once a tick, while each receiver still drops its own beacon and a
    position beyond its own max_coordinate_m."""
    import manetd.mission.inbox as inbox

    calls: list[str] = []  # senders only: a reference kept here would count as a sharer
    original = inbox.beacon_problem

    def counted(b: Beacon) -> str | None:
        calls.append(b.sender)
        return original(b)

    monkeypatch.setattr(inbox, "beacon_problem", counted)
    far = Beacon("r2", 0.0, 300.0, 1.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, None, None)
    near = Beacon("r3", 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, None, None)
    wide = [Brain(n, "robot", "base", "agent", BrainParams()) for n in ("r1", "r4", "r5")]
    small = Brain("r6", "robot", "base", "agent", BrainParams(max_coordinate_m=100.0))
    own = Brain("r3", "robot", "base", "agent", BrainParams())
    routes = RouteView({})
    for t in (0.0, 0.1):
        for b in (*wide, small, own):
            b.step(t, BrainInputs(Pose(0.0, 0.0, 0.0), routes, (far, near)))
    assert len(calls) == 4  # far and near once each tick, not once per receiver
    assert all(set(b.table.nodes()) == {"r2", "r3"} for b in wide)
    assert small.table.nodes() == ["r3"] and small.dropped["non_finite"] == 2
    assert own.table.nodes() == ["r2"] and own.dropped["own_message"] == 2
    # a daemon's beacons, decoded for its one Brain and held by nothing else, are
    # checked each time and not kept
    calls.clear()
    for t in (0.2, 0.3):
        wide[0].step(t, BrainInputs(Pose(0.0, 0.0, 0.0), routes, tuple(
            Beacon("r7", t, 1.0, 1.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, None, None)
            for _ in range(2))))
    assert len(calls) == 4 and not inbox._checked
