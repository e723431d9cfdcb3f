"""babeld's link costs from its hello history (manetd.sim.babel): the figures babeld
1.12 computes from its 16-hello register, the IHUs that carry them across, and the
memory of recent misses that makes a link cut soon after a repair cost more sooner."""

from __future__ import annotations

import numpy as np

from manetd.sim.babel import INFINITY, BabelLinks, link_cost, rxcost


def test_rxcost_follows_the_register_as_babeld_computes_it() -> None:
    regs = np.array([0xFFFF, 0x7FFF, 0x3FFF, 0x1FFF, 0xE700, 0x0010, 0x000F])
    # loss-free 256; 1, 2, 3 newest missed; the register babeld's socket showed after a
    # recent cut (e700: 318); one hello among the 12 newest; none
    assert rxcost(regs, np.zeros(7)).tolist() == [256, 341, 512, 1024, 318, INFINITY, INFINITY]
    # a hello 40 s old or more costs more with its age, 180 s is no link
    assert rxcost(np.array([0xFFFF] * 3), np.array([39.9, 60.0, 180.0])).tolist() == [256, 512, INFINITY]


def test_the_link_cost_is_etx_of_both_directions() -> None:
    tx = np.array([256, 256, 468, 100, INFINITY])
    rx = np.array([256, 1024, 318, 200, 256])
    # 468 x 318 / 256 = 581, the cost babeld gave with reach e700
    assert link_cost(tx, rx).tolist() == [256, 1024, 581, 100, INFINITY]


def exchange(links: BabelLinks, t0: float, t1: float, heard: bool = True) -> float:
    """Nodes 0 and 1 send a hello each second from ``t0`` to ``t1`` (s), each heard
    (``heard``) by the other; node 1 checks its neighbours half a second after each."""
    t = t0
    while t <= t1 + 1e-9:
        for s, r in ((0, 1), (1, 0)):
            links.hello(s, np.array([r]) if heard else np.array([], dtype=np.int64), t)
        links.check(1, t + 0.5)
        t += 1.0
    return t


def test_a_missed_hello_counts_at_the_check_07_intervals_after_it_was_due() -> None:
    links = BabelLinks(2, 1.0)
    exchange(links, 0.0, 20.0)
    assert links.reach[1, 0] == 0xFFFF and links.cost[1, 0] == 256
    nobody = np.array([], dtype=np.int64)
    for t in (21.0, 22.0, 23.0):
        links.hello(0, nobody, t)  # sent, not heard
    links.check(1, 21.65)  # the hello due at 21 s is not missed before 21.7 s
    assert links.reach[1, 0] == 0xFFFF
    assert links.check(1, 21.75)
    assert links.reach[1, 0] == 0x7FFF and links.cost[1, 0] == 341
    links.check(1, 23.75)  # two more: the register has lost three, cost 1024
    assert links.reach[1, 0] == 0x1FFF and links.cost[1, 0] == 1024
    links.hello(0, np.array([1]), 24.0)  # the next hello: the misses counted once
    assert links.reach[1, 0] == 0x8FFF


def test_the_txcost_is_the_neighbours_rxcost_from_its_ihus() -> None:
    links = BabelLinks(2, 1.0)
    links.hello(0, np.array([1]), 0.0)
    assert links.exists[1, 0] and links.cost[1, 0] == np.inf  # a hello but no IHU: unusable
    exchange(links, 1.0, 5.0)
    assert 256 < links.txcost[1, 0] < 512  # node 0's register of node 1 is still filling
    exchange(links, 6.0, 20.0)
    assert links.txcost[1, 0] == 256 and links.cost[1, 0] == 256
    # node 1 stops hearing node 0 for a while; node 0 still hears node 1
    for k in range(3):
        links.hello(0, np.array([], dtype=np.int64), 21.0 + k)
        links.hello(1, np.array([0]), 21.0 + k)
        links.check(1, 21.8 + k)
    assert links.rxcosts(0, 23.8)[1] == 256 and links.rxcosts(1, 23.8)[0] == 1024
    # node 1 now misses among its 4 newest: an IHU with every hello, not every third
    links.hello(1, np.array([0]), 24.0)
    assert links.txcost[0, 1] == 1024


def test_a_link_remembers_the_misses_of_the_last_16_hellos() -> None:
    """After a 5 s cut and 4 good hellos a link costs more than a settled one, and two
    more misses take it past a loss-free two-hop path (512), which a settled link only
    reaches: babeld leaves a recently cut link a hello sooner."""
    settled = BabelLinks(2, 1.0)
    exchange(settled, 0.0, 40.0)
    recent = BabelLinks(2, 1.0)
    t = exchange(recent, 0.0, 20.0)
    t = exchange(recent, t, t + 4.0, heard=False)
    exchange(recent, t, t + 3.0)
    assert 256 < recent.cost[1, 0] < 512 and settled.cost[1, 0] == 256
    for links, last in ((settled, 40.0), (recent, t + 3.0)):
        links.hello(0, np.array([], dtype=np.int64), last + 1.0)
        links.hello(0, np.array([], dtype=np.int64), last + 2.0)
        links.check(1, last + 1.75)
        assert 341 <= links.cost[1, 0] < 512
        links.check(1, last + 2.75)
    assert settled.cost[1, 0] == 512
    assert recent.cost[1, 0] > 512


def test_an_empty_register_drops_the_neighbour_and_a_restart_starts_afresh() -> None:
    links = BabelLinks(2, 1.0)
    exchange(links, 0.0, 10.0)
    links.check(1, 10.0 + 0.7 + 11.0)  # 12 missed: no cost, entry still there
    assert links.cost[1, 0] == np.inf and links.exists[1, 0]
    links.check(1, 10.0 + 0.7 + 16.0)
    assert not links.exists[1, 0]
    fresh = BabelLinks(2, 1.0)
    exchange(fresh, 0.0, 10.0)
    fresh.restart(0)
    assert fresh.hello(0, np.array([1]), 11.0).tolist() == [1]  # a new association: feedback
    assert fresh.reach[1, 0] == 0x8000
