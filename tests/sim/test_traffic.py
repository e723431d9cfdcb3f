"""Message delivery over the radio and telemetry forwarding along each node's table."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from manetd.mission.messages import HelpRelease
from manetd.sim.radio import DiskRadio
from manetd.sim.traffic import MessageBus, Telemetry


@dataclass(frozen=True)
class Out:
    dest: str | None
    msg: HelpRelease


def msg(sender: str, k: int = 0) -> HelpRelease:
    return HelpRelease(sender=sender, request_id=k, helper="x")


def test_broadcast_reaches_every_node_in_range_and_no_other() -> None:
    ids = ["a", "b", "c", "d"]
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [24.0, 0.0], [40.0, 0.0]])
    q = DiskRadio(25.0).quality(xy)
    bus = MessageBus(ids, np.random.default_rng(0), 0.05, 3)
    bus.begin_tick(q)
    bus.send(0, [Out(None, msg("a"))])
    assert bus.take(1) == []  # not before the end of the tick
    bus.deliver()
    assert [len(bus.take(i)) for i in range(4)] == [0, 1, 1, 0]
    assert bus.take(1) == []  # taken once


def test_unicast_to_a_node_out_of_range_is_lost() -> None:
    ids = ["a", "b", "c"]
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [40.0, 0.0]])
    bus = MessageBus(ids, np.random.default_rng(0), 0.05, 3)
    bus.begin_tick(DiskRadio(25.0).quality(xy))
    bus.send(0, [Out("c", msg("a")), Out("b", msg("a", 1)), Out("zz", msg("a", 2))])
    bus.deliver()
    assert bus.take(2) == []
    assert [m.request_id for m in bus.take(1)] == [1]
    c = bus.counters
    assert (c.unicast_sent, c.unicast_lost_out_of_range, c.unknown_dest) == (3, 1, 1)


def test_broadcast_loss_follows_the_delivery_ratio() -> None:
    ids = ["a", "b"]
    q = DiskRadio(25.0, loss_probability=0.3).quality(np.array([[0.0, 0.0], [5.0, 0.0]]))
    bus = MessageBus(ids, np.random.default_rng(4), 0.05, 3)
    bus.begin_tick(q)
    bus.send(0, [Out(None, msg("a", k)) for k in range(4000)])
    bus.deliver()
    assert len(bus.take(1)) / 4000 == pytest.approx(0.7, abs=0.03)


class Table:
    """First hops by index: {(node, dest): hop}."""

    def __init__(self, hops: dict[tuple[int, int], int]) -> None:
        self.hops = hops

    def first_hop_index(self, m: int, dest: int) -> int:
        return self.hops.get((m, dest), -1)


def telemetry(rate: float = 10.0) -> Telemetry:
    return Telemetry(source=3, sink=0, rate_hz=rate, rng=np.random.default_rng(0),
                     min_quality=0.05, mac_retries=3, hop_limit=8)


CHAIN = np.array([[0.0, 0.0], [20.0, 0.0], [40.0, 0.0], [60.0, 0.0]])


def test_telemetry_follows_each_nodes_own_table_hop_by_hop() -> None:
    q = DiskRadio(25.0).quality(CHAIN)
    tel = telemetry()
    tel.step(0.95, Table({(3, 0): 2, (2, 0): 1, (1, 0): 0}), q)
    assert tel.sent == 10 and tel.lost == 0
    assert set(tel.hops) == {3}
    assert [t for t in tel.send_s][:3] == pytest.approx([0.0, 0.1, 0.2])


def test_telemetry_is_lost_at_a_missing_route_or_link_or_loop() -> None:
    q = DiskRadio(25.0).quality(CHAIN)
    tel = telemetry()
    tel.step(0.0, Table({(3, 0): 2, (2, 0): 1}), q)  # r1 has no route to the base
    tel.step(0.1, Table({(3, 0): 2, (2, 0): 0}), q)  # r2's stale table: base out of range
    tel.step(0.2, Table({(3, 0): 2, (2, 0): 3}), q)  # a loop of stale tables
    assert tel.lost_by_reason() == {"no_route": 1, "no_link": 1, "radio": 0, "hop_limit": 1}
    assert tel.longest_outage_s() == pytest.approx(0.3)


def test_longest_outage_and_losses_per_second() -> None:
    tel = telemetry()
    tel.send_s = [k / 10 for k in range(30)]
    tel.reason = [-1] * 5 + [0] * 12 + [-1] * 3 + [2] * 4 + [-1] * 6
    tel.hops = [1] * 30
    assert tel.longest_outage_s() == pytest.approx(1.2)
    assert tel.lost_per_second(3.0).tolist() == [5, 7, 4]


def test_connected_over_several_hops_and_not_across_a_gap() -> None:
    ids = ["a", "b", "c", "d", "e"]
    # a - b - c chain within 25 m hops; d too far from c; e alone far away
    xy = np.array([[0.0, 0.0], [20.0, 0.0], [40.0, 0.0], [70.0, 0.0], [200.0, 0.0]])
    bus = MessageBus(ids, np.random.default_rng(0), 0.05, 3)
    bus.begin_tick(DiskRadio(25.0).quality(xy))
    assert bus.connected(0, 2) and bus.connected(2, 0)
    assert not bus.connected(0, 3)
    assert not bus.connected(4, 0)
    assert bus.connected(3, 3)
    xy[3, 0] = 60.0  # now within range of c: a reaches d over three hops
    bus.begin_tick(DiskRadio(25.0).quality(xy))
    assert bus.connected(0, 3) and not bus.connected(0, 4)


def test_the_bus_and_a_trace_count_the_same_graph_as_connected() -> None:
    """One breadth-first search (:func:`manetd.sim.tracemetrics.joined`) for the
    simulator's live figure, a trace's and the testbed's."""
    from manetd.sim.tracemetrics import Tally, connected

    rng = np.random.default_rng(5)
    for _ in range(50):
        n = int(rng.integers(2, 9))
        xy = rng.uniform(0.0, 80.0, (n, 2))
        q = DiskRadio(25.0).quality(xy)
        bus = MessageBus([str(i) for i in range(n)], rng, 0.05, 3)
        bus.begin_tick(q)
        link = q >= 0.05
        for a in range(n):
            for b in range(n):
                assert bus.connected(a, b) == connected(link, a, b)
    t = Tally()
    t.add(10.0, True, False, 0.3)
    t.add(25.0, False, True, None)  # nothing moves: the clearance stays
    assert (t.connected_fraction, t.route_fraction, t.max_agent_distance_m, t.min_clearance_m) == (
        0.5, 0.5, 25.0, 0.3)
