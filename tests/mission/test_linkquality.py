"""Link quality from beacon counters: exact ratios for known loss patterns, decay in
silence, sender restarts, counter wrap, the forward figure from the neighbour's
report, bounded memory, reports in turns, and two Brains over a lossy channel."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.geometry import Pose
from manetd.mission.brain import Brain, BrainInputs
from manetd.mission.linkquality import MAX_WINDOW, LinkQualityTable
from manetd.mission.messages import BEACON_SEQ_MODULUS, LQ_SCALE, Beacon, Message
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.yamlconf import ConfigError

P = 0.1  # beacon period (s)


def bcn(sender: str, seq: int, report: dict[str, int] | None = None) -> Beacon:
    ids = tuple(report or {})
    return Beacon(sender, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, None, None,
                  seq % BEACON_SEQ_MODULUS, ids, tuple((report or {})[i] for i in ids))


def feed(t: LinkQualityTable, sender: str, heard: list[int], t0: float = 0.0) -> float:
    """Beacons ``heard`` (counters, sent one period apart from 0) of ``sender``; the
    time (s) of the last one sent."""
    for k in heard:
        t.on_beacon(bcn(sender, k), t0 + k * P)
    return t0 + max(heard) * P


def table(window: int = 10, min_beacons: int = 3, **kw: int) -> LinkQualityTable:
    return LinkQualityTable("me", P, window=window, min_beacons=min_beacons, **kw)


@pytest.mark.parametrize(("heard", "ratio"), [
    (list(range(30)), 1.0),
    (list(range(0, 30, 2)), 0.5),                                  # every other one lost
    ([k for k in range(30) if k % 5 != 4], 0.8),                   # one in five lost
    ([k for k in range(30) if k % 10 < 3], 0.3),                   # bursts: 3 heard, 7 lost
    ([*range(20), 29], 0.1),                                 # the last 9 of the window lost
])
def test_ratio_is_the_share_of_the_window_heard(heard: list[int], ratio: float) -> None:
    t = table()
    end = feed(t, "a", heard)
    assert t.rx_ratio("a", end) == pytest.approx(ratio, abs=1e-12)
    assert t.rx_ratio("a", end + 0.05) == t.rx_ratio("a", end)  # the next beacon is not due yet


def test_until_the_window_fills_the_ratio_covers_the_time_since_first_heard() -> None:
    t = table(window=32, min_beacons=3)
    feed(t, "a", [0, 1])
    assert t.rx_ratio("a", 0.1) is None and t.quality("a", 0.1) is None  # 2 < min_beacons heard
    feed(t, "a", [3, 4])  # 2 lost out of 5 periods since it was first heard
    assert t.rx_ratio("a", 0.4) == pytest.approx(4 / 5)


def test_silence_decays_to_zero_within_the_window_and_the_next_counter_says_what_happened() -> None:
    t = table(window=10)
    end = feed(t, "a", list(range(20)))
    assert t.rx_ratio("a", end + 0.19) == 1.0          # the next beacon less than a period overdue
    assert t.rx_ratio("a", end + 0.25) == pytest.approx(0.9)
    assert t.rx_ratio("a", end + 0.55) == pytest.approx(0.6)
    assert t.rx_ratio("a", end + 1.15) == 0.0          # a whole window overdue
    assert t.rx_ratio("a", end + 60.0) == 0.0
    lossy = table(window=10)
    feed(lossy, "a", list(range(20)))
    # it was only silent (the counter goes on from 20): nothing was lost
    t.on_beacon(bcn("a", 20), end + 0.6)
    assert t.rx_ratio("a", end + 0.6) == 1.0
    # it was beaconing all along: 20..25 lost, 26 heard; of the window 17..26, 4 heard
    lossy.on_beacon(bcn("a", 26), end + 0.7)
    assert lossy.rx_ratio("a", end + 0.7) == pytest.approx(0.4)


def test_a_restarted_sender_counts_the_time_it_was_away_not_its_counter_jump() -> None:
    t = table(window=10)
    end = feed(t, "a", list(range(40, 60)))  # counter at 59
    # back to 0 after 0.4 s (4 periods): 3 beacons missed by the clock, not 68 by the counter
    t.on_beacon(bcn("a", 0), end + 0.4)
    assert t.restarts == 1
    assert t.rx_ratio("a", end + 0.4) == pytest.approx(0.7)
    feed(t, "a", list(range(1, 10)), t0=end + 0.4)
    assert t.rx_ratio("a", end + 0.4 + 0.9) == 1.0 and t.restarts == 1
    # a counter that jumps ahead of the clock is a restart too (never a burst of losses)
    t.on_beacon(bcn("a", 90), end + 0.4 + 1.0)
    assert t.restarts == 2 and t.rx_ratio("a", end + 0.4 + 1.0) == 1.0


def test_counter_wrap_and_duplicates() -> None:
    t = table(window=10)
    heard = list(range(3 * BEACON_SEQ_MODULUS))  # bcn() sends the counter modulo its range
    del heard[BEACON_SEQ_MODULUS + 2]           # one lost just after a wrap
    end = feed(t, "a", heard)
    assert t.rx_ratio("a", end) == 1.0 and t.restarts == 0
    t2 = table(window=10)
    end = feed(t2, "a", [k for k in range(2 * BEACON_SEQ_MODULUS) if k != BEACON_SEQ_MODULUS + 1])
    assert t2.rx_ratio("a", end) == 1.0
    t3 = table(window=10)
    end = feed(t3, "a", [BEACON_SEQ_MODULUS - 3, BEACON_SEQ_MODULUS - 2, BEACON_SEQ_MODULUS + 1])
    assert t3.rx_ratio("a", end) == pytest.approx(3 / 5) and t3.restarts == 0  # 3 of 5 periods
    t3.on_beacon(bcn("a", BEACON_SEQ_MODULUS + 1), end + 0.01)  # the same one again
    assert t3.duplicates == 1 and t3.rx_ratio("a", end + 0.01) == pytest.approx(3 / 5)


def test_after_a_silence_long_enough_to_wrap_the_counter_the_link_is_measured_afresh() -> None:
    t = table(window=10, min_beacons=3)
    end = feed(t, "a", list(range(0, 40, 2)))
    assert t.rx_ratio("a", end) == pytest.approx(0.5)
    later = end + BEACON_SEQ_MODULUS * P
    for i in range(3):  # whatever counter it sends now says nothing about the gap
        t.on_beacon(bcn("a", 41 + i), later + i * P)
    assert t.rx_ratio("a", later + 2 * P) == 1.0 and t.restarts == 0


def test_forward_figure_from_the_neighbours_report_and_etx() -> None:
    t = table()
    for k in range(10):
        t.on_beacon(bcn("a", k), k * P)
    assert t.rx_ratio("a", 0.9) == 1.0
    assert t.tx_ratio("a", 0.9) is None and t.quality("a", 0.9) is None and t.etx("a", 0.9) is None
    t.on_beacon(bcn("a", 10, {"x": 100, "me": 80}), 1.0)
    assert t.tx_ratio("a", 1.0) == pytest.approx(0.8)
    assert t.quality("a", 1.0) == pytest.approx(0.8)
    assert t.etx("a", 1.0) == pytest.approx(1.25)
    t.on_beacon(bcn("a", 12, {"me": 50}), 1.2)  # one of its beacons lost, and it hears half of ours
    assert t.rx_ratio("a", 1.2) == pytest.approx(0.9)  # the window's last 10 periods: 11 lost
    assert t.quality("a", 1.2) == pytest.approx(0.9 * 0.5)
    assert t.etx("a", 1.2) == pytest.approx(1 / 0.45)
    # it stops reporting us (it no longer hears us) but we still hear it: after a window, 0
    for k in range(13, 30):
        t.on_beacon(bcn("a", k, {"x": 90}), k * P)
    assert t.tx_ratio("a", 2.1) == pytest.approx(0.5)  # reported 0.9 s ago, within the window
    assert t.tx_ratio("a", 2.9) == 0.0 and t.quality("a", 2.9) == 0.0 and t.etx("a", 2.9) == math.inf


@settings(max_examples=80, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.integers(1, 4), st.floats(0.05, 0.5), st.none() | st.integers(0, LQ_SCALE)),
                min_size=1, max_size=40),
       st.floats(0.0, 3.0))
def test_quality_is_the_product_of_both_directions(beacons: list[tuple[int, float, int | None]],
                                                   later_s: float) -> None:
    """Whatever the history (gaps, late beacons, reports on us or not), the quality is
    ``rx_ratio * tx_ratio``, None while either is, at any time after the last beacon."""
    t = table(window=10, min_beacons=3)
    seq, now = 0, 0.0
    for gap, dt, figure in beacons:
        seq += gap
        now += dt
        t.on_beacon(bcn("a", seq, None if figure is None else {"x": 70, "me": figure}), now)
        for at in (now, now + later_s):
            rx, tx = t.rx_ratio("a", at), t.tx_ratio("a", at)
            assert t.quality("a", at) == (None if rx is None or tx is None else rx * tx)
    assert t.quality("b", now) is None and t.quality(None, now) is None


def test_estimates_report_measured_neighbours_heard_within_the_window() -> None:
    t = table(window=10, min_beacons=3)
    feed(t, "a", list(range(0, 20, 2)))   # 50 %, last heard at 1.8 s
    feed(t, "b", [0, 1])                  # not measured yet
    feed(t, "c", list(range(10)))         # 100 %, last heard at 0.9 s
    assert t.estimates(1.85) == (("a", "c"), (50, 20))  # c: 8 beacons overdue of 10 -> 0.2
    assert t.estimates(2.05) == (("a",), (50,))        # c silent for more than the window
    assert t.estimates(3.0) == ((), ())


def test_estimates_take_turns_when_more_neighbours_than_a_beacon_reports() -> None:
    t = table(window=10, min_beacons=1, reports_per_beacon=3)
    for i in range(7):
        t.on_beacon(bcn(f"n{i}", 0), 0.0)
    seen: list[str] = []
    for _ in range(7):
        ids, rx = t.estimates(0.0)
        assert len(ids) == 3 and rx == (LQ_SCALE,) * 3
        seen.extend(ids)
    assert sorted(set(seen)) == [f"n{i}" for i in range(7)]
    assert all(seen.count(f"n{i}") == 3 for i in range(7))  # 21 slots shared evenly


def test_reports_in_turns_carry_each_neighbours_own_figure_in_first_heard_order() -> None:
    """Seven neighbours heard at seven different ratios, three a report: every report
    is the next three in the order first heard (wrapping round), each with its own
    figure, the ratio in percent."""
    t = table(window=10, min_beacons=1, reports_per_beacon=3)
    names = [f"n{i}" for i in range(7)]
    for i, n in enumerate(names):  # n_i misses i of the 10 beacons of the window
        feed(t, n, [0, *range(i + 1, 10)])
    now = 0.9
    want = {n: round(t.rx_ratio(n, now) * LQ_SCALE) for n in names}
    assert len(set(want.values())) == 7
    for turn in range(5):
        ids, rx = t.estimates(now)
        start = 3 * turn % 7
        assert ids == tuple(names[(start + i) % 7] for i in range(3))
        assert rx == tuple(want[n] for n in ids)


def test_memory_is_bounded_and_the_longest_silent_is_forgotten() -> None:
    t = table(max_nodes=4)
    for i in range(1000):
        t.on_beacon(bcn(f"n{i}", 0), i * 0.01)
    assert len(t) == 4 and t.forgotten == 996
    assert sorted(t.nodes()) == ["n996", "n997", "n998", "n999"]


def test_constructor_and_params_refuse_unusable_settings() -> None:
    for kw in [dict(window=0), dict(window=MAX_WINDOW + 1), dict(min_beacons=11), dict(max_nodes=0),
               dict(reports_per_beacon=0), dict(reports_per_beacon=33)]:
        with pytest.raises(ValueError):
            LinkQualityTable("me", P, **{"window": 10, "min_beacons": 3, **kw})
    with pytest.raises(ValueError, match="beacon_period_s"):
        LinkQualityTable("me", math.nan)
    with pytest.raises(ConfigError, match="lq_min_beacons"):
        BrainParams(lq_window=8, lq_min_beacons=9).validate()


# --- the Brain ---------------------------------------------------------------------------------

ROUTES = RouteView({"base": "base", "r1": "r1"})


def test_two_brains_over_a_lossy_channel_learn_its_ratio_in_both_directions() -> None:
    """r1 -> base loses 30 % of frames, base -> r1 10 %: each Brain's rx is what reaches
    it, its tx what reaches the other (from the other's report), quality the product."""
    params = BrainParams()
    brains = {"base": Brain("base", "base", "base", "agent", params),
              "r1": Brain("r1", "robot", "base", "agent", params)}
    loss = {("r1", "base"): 0.3, ("base", "r1"): 0.1}
    rnd = random.Random(7)
    inbox: dict[str, list[Message]] = {"base": [], "r1": []}
    rx_seen: dict[str, list[float]] = {"base": [], "r1": []}
    q_seen: list[float] = []
    for k in range(3000):
        now = k * params.beacon_period_s
        sent = {}
        for name, b in brains.items():
            pose = Pose(0.0, 0.0, 0.0) if name == "base" else Pose(5.0, 0.0, 0.0)
            sent[name] = b.step(now, BrainInputs(pose, ROUTES, tuple(inbox[name]))).outbox
        for src, dst in loss:
            inbox[dst] = [o.msg for o in sent[src]
                          if isinstance(o.msg, Beacon) and rnd.random() >= loss[src, dst]]
        if k > 100:
            rx_seen["base"].append(brains["base"].links.rx_ratio("r1", now) or 0.0)
            rx_seen["r1"].append(brains["r1"].links.rx_ratio("base", now) or 0.0)
            q_seen.append(brains["r1"].links.quality("base", now) or 0.0)
    mean = {n: sum(v) / len(v) for n, v in rx_seen.items()}
    assert mean["base"] == pytest.approx(0.7, abs=0.02) and mean["r1"] == pytest.approx(0.9, abs=0.02)
    links = brains["r1"].links
    end = 2999 * params.beacon_period_s
    # r1's forward figure is base's rx of r1 as base reported it (percent, one beacon behind)
    assert links.tx_ratio("base", end) == pytest.approx(brains["base"].links.rx_ratio("r1", end), abs=0.07)
    assert sum(q_seen) / len(q_seen) == pytest.approx(0.63, abs=0.03)
    assert brains["base"].links.etx("r1", end) == pytest.approx(
        1 / (brains["base"].links.rx_ratio("r1", end) * links.rx_ratio("base", end)), rel=0.1)  # type: ignore[operator]
    snap = brains["r1"].snapshot()
    (n,) = snap["neighbours"]  # type: ignore[misc]
    assert n["id"] == "base" and n["rx"] == links.rx_ratio("base", end) and n["etx"] == links.etx("base", end)


def test_the_brain_counts_own_beacons_and_sends_its_report() -> None:
    b = Brain("r1", "robot", "base", "agent", BrainParams())
    seqs: list[int] = []
    for k in range(BEACON_SEQ_MODULUS + 10):
        t = k * 0.1
        out = b.step(t, BrainInputs(Pose(1.0, 0.0, 0.0), ROUTES, (bcn("base", k),)))
        (own,) = [o.msg for o in out.outbox if isinstance(o.msg, Beacon)]
        seqs.append(own.seq)
    assert seqs == [k % BEACON_SEQ_MODULUS for k in range(BEACON_SEQ_MODULUS + 10)]
    assert own.lq_ids == ("base",) and own.lq_rx == (LQ_SCALE,)


HOSTILE_REPORTS = [
    dict(seq=-1), dict(seq=BEACON_SEQ_MODULUS), dict(seq=1.5), dict(seq="3"), dict(seq=True),
    dict(lq_ids=("r1",), lq_rx=()), dict(lq_ids=(), lq_rx=(50,)),
    dict(lq_ids=("r1",), lq_rx=(math.nan,)), dict(lq_ids=("r1",), lq_rx=(math.inf,)),
    dict(lq_ids=("r1",), lq_rx=(LQ_SCALE + 1,)), dict(lq_ids=("r1",), lq_rx=(-1,)),
    dict(lq_ids=("r1",), lq_rx=(0.5,)), dict(lq_ids=("r1",), lq_rx=("90",)),
    dict(lq_ids=("r1",), lq_rx=([1],)),
    dict(lq_ids=tuple(f"n{i}" for i in range(1000)), lq_rx=(50,) * 1000),
    dict(lq_ids=None, lq_rx=None), dict(lq_ids=3, lq_rx=3),
    dict(route_lq=math.nan), dict(route_lq=LQ_SCALE + 1), dict(route_lq=-1), dict(route_lq=0.5),
    dict(route_lq="90"), dict(route_lq=True), dict(route_lq=[1]),
]


@pytest.mark.parametrize("bad", HOSTILE_REPORTS)
def test_hostile_counter_or_report_is_dropped_and_counted_and_changes_nothing(bad: dict[str, object]) -> None:
    import dataclasses

    b = Brain("r1", "robot", "base", "agent", BrainParams())
    for k in range(10):
        b.step(k * 0.1, BrainInputs(Pose(1.0, 0.0, 0.0), ROUTES, (bcn("base", k, {"r1": 70}),)))
    before = (b.links.rx_ratio("base", 0.9), b.links.tx_ratio("base", 0.9), b.table.fresh("base", 0.9))
    hostile = dataclasses.replace(bcn("base", 10), **bad)  # type: ignore[arg-type]

    class Sub(Beacon):  # the generic receive path (a Beacon subclass) checks the same
        __slots__ = ()

    sub = Sub(*[getattr(hostile, f.name) for f in dataclasses.fields(Beacon)])
    b.step(0.95, BrainInputs(Pose(1.0, 0.0, 0.0), ROUTES, (hostile, sub)))
    assert b.dropped == {"bad_link_report": 2}
    after = (b.links.rx_ratio("base", 0.9), b.links.tx_ratio("base", 0.9), b.table.fresh("base", 0.9))
    assert after == before


def test_link_observations_reach_the_brain_and_hostile_ones_are_dropped_and_counted() -> None:
    from manetd.mission.linkquality import LinkObservation

    b = Brain("r1", "robot", "base", "agent", BrainParams())
    good = LinkObservation(lq=0.9, nlq=0.8, etx=1.39, signal_dbm=-70.0)
    pose = Pose(1.0, 0.0, 0.0)
    b.step(0.0, BrainInputs(pose, ROUTES, link_obs={"base": good}))
    assert b.link_obs == {"base": good} and not b.dropped
    assert b.snapshot()["link_obs"] == {"base": good.as_dict()}
    hostile: dict[object, object] = {"base": good, "r2": {"lq": 0.5}, "r3": None, 7: good, "r1": good}
    b.step(0.1, BrainInputs(pose, ROUTES, link_obs=hostile))  # type: ignore[arg-type]
    assert b.link_obs == {"base": good} and b.dropped == {"bad_link_obs": 1}  # own entry ignored
    b.step(0.2, BrainInputs(pose, ROUTES, link_obs=7))  # type: ignore[arg-type]
    assert b.link_obs == {} and b.dropped == {"bad_link_obs": 2}
    b.step(0.3, BrainInputs(pose, ROUTES))
    assert b.link_obs == {}
    with pytest.raises(ValueError, match="lq"):
        LinkObservation(lq=math.nan)
