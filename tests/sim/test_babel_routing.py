"""The routing model standing for babeld (metric: babel): a cut link is left when its
cost, from its last 16 hellos, passes the two-hop path's and that path is feasible; a
link cut soon after a repair is left sooner (its register and the feasibility distance
still hold the last cut); babeld's route selection rules; a restarted babeld recovers."""

from __future__ import annotations

import dataclasses
import math
import statistics
from pathlib import Path

import numpy as np

from manetd.sim.babel import HELLO_SLACK
from manetd.sim.babel_routes import SEQNO_WAIT, BabelRoutes
from manetd.sim.babel_routing import BabelRouting, routing_model
from manetd.sim.babelconf import JITTER, model_fields
from manetd.sim.routing import LinkStateRouting
from manetd.sim.routing_timers import RoutingTimers
from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario
from manetd.sim.switchtime import model_switch_times

SHIPPED = RoutingTimers(**model_fields(
    (Path(__file__).resolve().parents[2] / "configs" / "babeld.conf").read_text()))
INF = math.inf


def test_a_settled_link_is_left_after_the_third_miss_and_a_new_seqno() -> None:
    """40 s after the repair the register is full and the feasibility distance is a
    loss-free hop: the two-hop route (512) is cheaper only at the third miss (1024), and
    feasible only once the sequence number asked for then has come."""
    times = model_switch_times(SHIPPED, 10, rest_s=40.0)
    interval = SHIPPED.hello_interval_s
    # the last hello before the cut may be up to 1.25 intervals before it
    earliest = (3 + HELLO_SLACK - (1 + JITTER)) * interval + SEQNO_WAIT * interval
    assert min(times) >= earliest - 0.02, times
    assert 4.5 <= statistics.median(times) <= 6.0, times


def test_a_link_cut_soon_after_a_repair_is_left_sooner() -> None:
    """No rest: the register still holds the last cut's misses (the cost passes 512 a
    miss or two sooner) and the last advertisement was of the two-hop route (512), so
    the relay's route (256 from the relay) is feasible at once: babeld switched after
    2.70 s in the median in the testbed, 5.65 s after a 40 s rest."""
    settled = statistics.median(model_switch_times(SHIPPED, 10, rest_s=40.0))
    recent = model_switch_times(SHIPPED, 10, rest_s=0.0)
    assert statistics.median(recent) < settled - 1.5, (recent, settled)
    assert min(recent) < (3 + HELLO_SLACK) * SHIPPED.hello_interval_s - 1.0, recent


def test_the_model_for_babel_is_babelrouting() -> None:
    rng = np.random.default_rng(0)
    assert type(routing_model(["a", "b"], SHIPPED, rng)) is BabelRouting
    assert type(routing_model(["a", "b"], RoutingTimers(), rng)) is LinkStateRouting


def line_view() -> tuple[np.ndarray, np.ndarray]:
    """Node 0 with neighbours 1 (cost 256) and 2 (cost 300); 1 and 2 reach 3."""
    own = np.array([INF, 256.0, 300.0, INF])
    topo = np.full((4, 4), INF)
    for a, b, c in ((1, 3, 256.0), (2, 3, 256.0), (1, 0, 256.0), (2, 0, 300.0), (3, 1, 256.0),
                    (3, 2, 256.0)):
        topo[a, b] = c
    return own, topo


def test_a_cheaper_route_replaces_the_installed_one_only_when_feasible() -> None:
    routes = BabelRoutes(4, seqno_wait_s=1.3)
    own, topo = line_view()
    nh, hops = routes.select(0, own, topo, np.full(4, -1), 0.0)
    assert nh.tolist() == [-1, 1, 2, 1] and hops[3] == 2
    assert routes.fd_metric[0, 3] == 512  # a new route is advertised at once
    # the route through 2 (300 + 256) is cheaper now, and 2 advertises 256 < 512: feasible
    own[1] = 400.0
    nh, _ = routes.select(0, own, topo, nh, 1.0)
    assert nh[3] == 2 and routes.metric[0, 3] == 556
    # as if 0 had last advertised 3 at 256: 1's route (400 + 256, 1 advertising 256) is
    # infeasible, so the dearer installed one stays, and a new sequence number is asked
    routes.fd_metric[0, 3] = 256.0
    own[2] = 2000.0
    nh, _ = routes.select(0, own, topo, nh, 2.0)
    assert nh[3] == 2 and routes.metric[0, 3] == 2256
    assert routes.request_due[3] == 2.0 + 1.3  # 2256 >= 656 + 512
    assert routes.arrivals(3.2).size == 0
    assert 3 in routes.arrivals(3.3).tolist()
    nh, _ = routes.select(0, own, topo, nh, 3.3)
    assert nh[3] == 1 and routes.metric[0, 3] == 656


def test_an_equal_route_does_not_replace_the_installed_one() -> None:
    routes = BabelRoutes(4, seqno_wait_s=1.0)
    own, topo = line_view()
    own[2] = 256.0
    topo[2, 0] = 256.0
    installed = np.array([-1, 1, 2, 2])
    nh, _ = routes.select(0, own, topo, installed, 0.0)
    assert nh[3] == 2  # 1 is as cheap (512): babeld keeps what it has


def test_a_restarted_babeld_loses_its_routes_and_gets_them_back() -> None:
    ids = ["base", "relay", "agent"]
    rt = BabelRouting(ids, SHIPPED, np.random.default_rng(3))
    q = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])  # a line
    t = 0.0
    while t < 60.0:
        rt.step(t, q)
        t += 0.05
    assert rt.route_view("agent").first_hop("base") == "relay"
    assert rt.path_cost[2, 0] == 512
    rt.restart("relay", t)
    assert rt.route_view("relay").first_hop("base") is None
    back = None
    while t < 120.0:
        rt.step(t, q)
        if back is None and rt.route_view("agent").first_hop("base") == "relay" \
                and rt.route_view("relay").first_hop("base") == "base":
            back = t
        t += 0.05
    assert back is not None and rt.path_cost[2, 0] < 1024


def settled_then_a_cheaper_neighbour(half_life_s: float) -> tuple[BabelRoutes, np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """Node 0 routes to 3 through 1 (700 + 256) for 100 s; at t = 0 neighbour 2
    appears, whose route (300 + 256) is cheaper and feasible (2 advertises 256 < 956)."""
    routes = BabelRoutes(4, seqno_wait_s=1.0, smoothing_half_life_s=half_life_s)
    own, topo = line_view()
    own[1], own[2] = 700.0, INF
    nh = np.full(4, -1)
    for t in (-100.0, -50.0, -1.0):
        nh, _ = routes.select(0, own, topo, nh, t)
    assert nh[3] == 1 and routes.metric[0, 3] == 956
    own[2] = 300.0
    return routes, own, topo, nh


def test_without_smoothing_a_cheaper_new_route_is_taken_at_once() -> None:
    routes, own, topo, nh = settled_then_a_cheaper_neighbour(0.0)
    nh, _ = routes.select(0, own, topo, nh, 0.0)
    assert nh[3] == 2


def test_with_smoothing_a_new_route_waits_until_its_smoothed_metric_is_lower() -> None:
    """babeld starts a new route's smoothed metric at INFINITY / 2 and switches only when
    both metrics are lower: 556 + (32767 - 556) x 2^(-t / 4) falls below the installed
    route's settled 956 after 4 log2(32211 / 400) = 25.3 s."""
    routes, own, topo, nh = settled_then_a_cheaper_neighbour(4.0)
    for t in (0.0, 4.0, 12.0, 24.5):
        nh, _ = routes.select(0, own, topo, nh, t)
        assert nh[3] == 1, t
        assert routes.smoothed[0, 3, 2] == 556 + (32767 - 556) * 2 ** (-t / 4.0)
    nh, _ = routes.select(0, own, topo, nh, 26.0)
    assert nh[3] == 2 and routes.metric[0, 3] == 556


def test_with_smoothing_a_lost_route_is_replaced_at_once() -> None:
    routes, own, topo, nh = settled_then_a_cheaper_neighbour(4.0)
    nh, _ = routes.select(0, own, topo, nh, 0.0)
    assert nh[3] == 1
    own[1] = INF  # the link to 1 is gone: its routes are infinite
    nh, _ = routes.select(0, own, topo, nh, 1.0)
    assert nh[3] == 2
    assert math.isinf(routes.smoothed[0, 3, 1])


def test_with_smoothing_a_route_that_got_dearer_is_left_when_its_average_passes() -> None:
    """Both routes settled (through 1: 512, through 2: 556); 1's link cost jumps to
    1024 (route 1280): babeld leaves it only when its smoothed metric, 512 + 768 x
    (1 - 2^(-t / 4)), passes 556: after 4 log2(768 / 724) = 0.34 s, at the next look."""
    routes = BabelRoutes(4, seqno_wait_s=1.0, smoothing_half_life_s=4.0)
    own, topo = line_view()
    nh = np.full(4, -1)
    for t in (-100.0, -50.0, -1.0):
        nh, _ = routes.select(0, own, topo, nh, t)
    assert nh[3] == 1
    routes.fd_metric[0, 3] = 300.0  # 2's route (2 advertises 256) stays feasible
    own[1] = 1024.0
    nh, _ = routes.select(0, own, topo, nh, 0.0)
    assert nh[3] == 1  # its smoothed metric is still 512
    nh, _ = routes.select(0, own, topo, nh, 0.2)
    assert nh[3] == 1  # 512 + 768 x (1 - 2^-0.05) = 538 < 556
    nh, _ = routes.select(0, own, topo, nh, 0.5)
    assert nh[3] == 2


def test_a_node_cut_off_past_the_route_hold_gets_its_route_from_one_neighbours_update() -> None:
    """base - r1 - r2 - agent, every link delivering 60 % of frames; the agent is cut
    from r2 for 60 s (its routes and the others' links expire: 24 s hold). babeld's
    update carries all its sender's routes, so the agent has a route again once it
    hears r2's (one frame in 0.6, every 4 s); waiting for base's and r1's own updates
    to cross three and two lossy hops took 6.8-54 s (median 14 s) over these seeds."""
    ids = ["base", "r1", "r2", "agent"]
    q = np.zeros((4, 4))
    for a in range(3):
        q[a, a + 1] = q[a + 1, a] = 0.6
    cut = q.copy()
    cut[2, 3] = cut[3, 2] = 0.0
    waits = []
    for seed in range(10):
        rt = BabelRouting(ids, SHIPPED, np.random.default_rng(seed))
        t = 0.0
        for until, links in ((60.0, q), (120.0, cut)):
            while t < until:
                rt.step(t, links)
                t += 0.05
        assert rt.route_view("agent").first_hop("base") is None
        t0 = t
        while rt.route_view("agent").first_hop("base") != "r2" and t < t0 + 120.0:
            rt.step(t, q)
            t += 0.05
        waits.append(t - t0)
    assert statistics.median(waits) < 10.0, waits
    assert max(waits) < 20.0, waits


def test_the_simulators_model_smooths_as_the_testbeds_babeld_for_the_radio() -> None:
    """Unset in the scenario, the half-life is the radio's (what the testbed gives
    babeld): 4 s on corridor_realistic's fading links, 0 on the corridor's hard disk."""
    scenarios = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
    for name, half_life in (("corridor_realistic", 4.0), ("corridor", 0.0)):
        loaded = load_scenario(scenarios / f"{name}.yaml")
        scn = dataclasses.replace(loaded.scenario, routing=SHIPPED)
        sim = Simulation(dataclasses.replace(loaded, scenario=scn))
        assert isinstance(sim.routing, BabelRouting)
        assert sim.routing.routes.half_life_s == half_life, name
    given = dataclasses.replace(SHIPPED, smoothing_half_life_s=2.0)  # the scenario's own
    scn = dataclasses.replace(loaded.scenario, routing=given)
    sim = Simulation(dataclasses.replace(loaded, scenario=scn))
    assert isinstance(sim.routing, BabelRouting) and sim.routing.routes.half_life_s == 2.0
