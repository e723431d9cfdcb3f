"""The routing model with olsrd's etx_ff metric: LQ from hellos, ETX paths, the
hand-over before a link breaks, and the timers of configs/olsrd.conf."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from manetd.sim.radio import ShadowingRadio
from manetd.sim.routing import LinkStateRouting
from manetd.sim.routing_timers import SPF_BACKOFF_S, RoutingTimers
from manetd.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
ETX = RoutingTimers(metric="etx")


def run(rt: LinkStateRouting, q: np.ndarray, t0: float, t1: float, dt: float = 0.1) -> None:
    for k in range(round((t1 - t0) / dt) + 1):
        rt.step(t0 + k * dt, q)


def triangle(direct: float) -> np.ndarray:
    """a - b - c with perfect links, a - c with broadcast delivery ``direct``."""
    return np.array([[0.0, 1.0, direct], [1.0, 0.0, 1.0], [direct, 1.0, 0.0]])


def test_etx_prefers_two_good_hops_over_one_bad_one() -> None:
    firsts = []
    for seed in range(5):
        rt = LinkStateRouting(["a", "b", "c"], ETX, np.random.default_rng(seed))
        run(rt, triangle(0.4), 0.0, 60.0)
        firsts.append(rt.route_view("a").first_hop("c"))
        assert rt.hops[0, 2] == 2
        assert 1.9 < rt.path_cost[0, 2] < 2.2  # two links of ETX ~1
    assert firsts == ["b"] * 5
    # hop count takes the direct link however bad it is
    rt = LinkStateRouting(["a", "b", "c"], RoutingTimers(), np.random.default_rng(0))
    run(rt, triangle(0.4), 0.0, 60.0)
    assert rt.route_view("a").first_hop("c") == "c"


def test_etx_keeps_a_good_direct_link() -> None:
    rt = LinkStateRouting(["a", "b", "c"], ETX, np.random.default_rng(1))
    run(rt, triangle(1.0), 0.0, 60.0)
    assert rt.route_view("a").first_hop("c") == "c"
    assert rt.path_cost[0, 2] == pytest.approx(1.0)


def test_lq_is_the_share_of_hellos_heard_over_the_window() -> None:
    """On a link that delivers 70 % of frames both ways, LQ and NLQ settle near 0.7 and
    the cost near 1 / 0.49 (both directions' losses count)."""
    lqs, costs = [], []
    for seed in range(8):
        rt = LinkStateRouting(["a", "b"], ETX, np.random.default_rng(seed))
        q = np.array([[0.0, 0.7], [0.7, 0.0]])
        for k in range(1200):
            rt.step(k * 0.1, q)
            if k >= 600 and k % 50 == 0 and "b" in rt.link_quality("a"):
                lq, nlq = rt.link_quality("a")["b"]
                lqs.append((lq, nlq))
                costs.append(rt.etx.cost[0, 1] if rt.etx is not None else 0.0)
    lq_mean = np.mean([x[0] for x in lqs])
    nlq_mean = np.mean([x[1] for x in lqs])
    assert lq_mean == pytest.approx(0.7, abs=0.06)
    assert nlq_mean == pytest.approx(0.7, abs=0.06)
    assert np.median(costs) == pytest.approx(1 / 0.49, rel=0.2)


def test_a_new_link_starts_low_as_etx_ff_quick_start_does() -> None:
    """A perfect link's LQ starts at t / (t + 12) (4 buckets of 3 lost packets ahead
    of the window): measured on olsrd with 0.5 s hellos, 0.44 six seconds after start;
    it reaches 1 once the 32-bucket window has filled."""
    timers = RoutingTimers(metric="etx", hello_interval_s=0.5, hello_jitter_s=0.05)
    rt = LinkStateRouting(["a", "b"], timers, np.random.default_rng(2))
    q = np.array([[0.0, 1.0], [1.0, 0.0]])
    run(rt, q, 0.0, 6.0)
    lq6 = rt.link_quality("a")["b"][0]
    assert 0.3 < lq6 < 0.6
    run(rt, q, 6.1, 20.0)
    lq20 = rt.link_quality("a")["b"][0]
    assert lq6 < lq20 < 1.0
    run(rt, q, 20.1, 40.0)
    assert rt.link_quality("a")["b"] == (1.0, 1.0)


def test_lost_hellos_lower_lq_before_the_link_expires() -> None:
    rt = LinkStateRouting(["a", "b"], ETX, np.random.default_rng(4))
    up = np.array([[0.0, 1.0], [1.0, 0.0]])
    run(rt, up, 0.0, 40.0)
    assert rt.link_quality("a")["b"][0] == 1.0
    run(rt, np.zeros((2, 2)), 40.1, 44.0)  # silent for 4 s: still an entry (6 s validity)
    lq, _ = rt.link_quality("a")["b"]
    assert lq < 0.95  # missed hellos counted from time, not only from sequence gaps
    assert rt.route_view("a").first_hop("b") == "b"
    run(rt, np.zeros((2, 2)), 44.1, 48.0)
    assert rt.link_quality("a") == {} and rt.route_view("a").first_hop("b") is None


def test_a_route_waits_for_olsrds_spf_backoff() -> None:
    """olsrd computes its routes at most once a second and, with link quality, at
    about every hello (each resets the 2-hop costs it carries): a neighbour that
    expires within that second of the last computation is routed around only at the
    first hello after it. Three nodes, the direct link cut ten times: the route moves
    to the relay from 0 to a second and a hello after the neighbour expired."""
    rt = LinkStateRouting(["a", "b", "c"], ETX, np.random.default_rng(5))
    q = triangle(1.0)
    dt = 0.01
    t = 0.0

    def until(cond: Callable[[], bool], limit_s: float = 60.0) -> float:
        nonlocal t
        end = t + limit_s
        while not cond():
            t += dt
            rt.step(t, q)
            assert t < end, "timed out"
        return t

    lags = []
    for _ in range(10):
        until(lambda: rt.route_view("a").first_hop("c") == "c", 120.0)
        until(lambda start=t: t >= start + 40.0)  # the direct link's etx_ff window full again
        q[0, 2] = q[2, 0] = 0.0
        expired = until(lambda: not rt.neighbours[0, 2])
        lags.append(until(lambda: rt.route_view("a").first_hop("c") == "b") - expired)
        q[0, 2] = q[2, 0] = 1.0
    latest = SPF_BACKOFF_S + ETX.hello_interval_s + ETX.hello_jitter_s + dt
    assert all(0.0 <= lag <= latest for lag in lags), lags
    assert sum(lag > 0.1 for lag in lags) >= 3, lags  # the backoff was running at some expiries


def test_etx_hands_over_to_a_relay_before_the_direct_link_breaks() -> None:
    """The agent walks away from the base past a relay halfway: with ETX its route
    moves to the relay while the direct link still exists (in the transitional
    region); with hop count only once the direct link is lost."""
    radio_seed = 3

    def handover(metric: str) -> tuple[float, float]:
        radio = ShadowingRadio(33.0, np.zeros((0, 4)), np.random.default_rng(radio_seed),
                               sigma_db=0.0, fading_m=3.3)
        timers = RoutingTimers(metric=metric)
        rt = LinkStateRouting(["base", "relay", "agent"], timers, np.random.default_rng(7),
                              start_s=-40.0)
        xy = np.array([[0.0, 0.0], [20.0, 0.0], [5.0, 0.0]])
        t = -40.0
        while t < 0.0:
            rt.step(t, radio.quality(xy))
            t += 0.1
        while t < 400.0:
            xy[2, 0] = 5.0 + 0.1 * t
            q = radio.quality(xy)
            rt.step(t, q)
            if rt.route_view("agent").first_hop("base") == "relay":
                return float(xy[2, 0]), float(q[2, 0])
            t += 0.1
        raise AssertionError("no hand-over")

    x_etx, q_etx = handover("etx")
    x_hop, q_hop = handover("hop_count")
    assert q_etx > 0.3  # the direct link still carried most frames
    assert x_etx < x_hop - 2.0  # 20 s earlier at 0.1 m/s (2.8 m with the shipped timers)
    assert q_hop < 0.3


def test_the_defaults_are_configs_olsrd_conf() -> None:
    """The model stands for the daemon the robots run: its defaults are that file's."""
    text = (ROOT / "configs" / "olsrd.conf").read_text()

    def value(key: str) -> str:
        found = re.search(rf"^\s*{key}\s+(\S+)", text, re.MULTILINE)
        assert found is not None, key
        return found.group(1).strip('"')

    t = RoutingTimers()
    assert t.hello_interval_s == float(value("HelloInterval"))
    assert t.neighbour_hold_s == float(value("HelloValidityTime"))
    assert t.tc_interval_s == float(value("TcInterval"))
    assert t.topology_hold_s == float(value("TcValidityTime"))
    assert value("LinkQualityLevel") == "2" and value("LinkQualityAlgorithm") == "etx_ff"
    assert t.lq_fisheye == (value("LinkQualityFishEye") == "1")
    assert t.lq_window == 32  # etx_ff's LQ_FF_WINDOW: LinkQualityAging does not apply
    assert "UseHysteresis" not in text and t.hellos_to_detect == 1
    # the scenarios that stand for olsrd take its metric and timers from the file
    for name in ("corridor_realistic", "two_turns"):
        scn = load_scenario(ROOT / "configs" / "scenarios" / f"{name}.yaml").scenario
        conf = str((ROOT / "configs" / "olsrd.conf").resolve())
        assert scn.routing == RoutingTimers(metric="etx", daemon_config=conf)


def test_bad_routing_keys_are_rejected_naming_the_key(write_scenario, corridor_data) -> None:  # type: ignore[no-untyped-def]
    from manetd.yamlconf import ConfigError

    for change, key in [({"metric": "ett"}, "routing.metric"),
                        ({"lq_window": 2}, "routing.lq_window"),
                        ({"hello_interval_s": 0.0}, "routing.hello_interval_s")]:
        data = dict(corridor_data)
        data["routing"] = {**corridor_data["routing"], **change}
        with pytest.raises(ConfigError) as exc:
            load_scenario(write_scenario(data))
        assert exc.value.key == key


def test_etx_kernels_compiled_and_plain_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    """manetd.sim.jit compiles the etx_ff timer and the Dijkstra when numba is installed;
    the plain Python code (what runs without numba) gives the same tables and LQ."""
    from manetd.sim import etx, etx_kernel, routing
    from manetd.sim.jit import plain

    ids = [f"n{k}" for k in range(7)]
    rng = np.random.default_rng(9)
    xy0 = rng.uniform(0.0, 45.0, (7, 2))

    def run() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        radio = ShadowingRadio(33.0, np.zeros((0, 4)), np.random.default_rng(1), sigma_db=4.0)
        rt = LinkStateRouting(ids, ETX, np.random.default_rng(2))
        for k in range(600):
            xy = xy0 + np.array([[0.02 * k * (i % 3 - 1), 0.01 * k] for i in range(7)])
            rt.step(k * 0.1, radio.quality(xy))
        assert rt.etx is not None
        return rt.next_hop.copy(), rt.path_cost.copy(), rt.etx.smooth_lq.copy()

    compiled = run()
    for name, fn in list(vars(etx_kernel).items()):
        if hasattr(fn, "py_func"):
            monkeypatch.setattr(etx_kernel, name, plain(fn))
    monkeypatch.setattr(etx, "lq_tick", plain(etx_kernel.lq_tick))
    monkeypatch.setattr(routing, "shortest_paths", plain(etx_kernel.shortest_paths))
    py = run()
    assert (compiled[0] >= 0).sum() > 20  # the tables are not empty
    assert np.array_equal(compiled[0], py[0])
    assert np.array_equal(compiled[1], py[1])
    assert np.array_equal(compiled[2], py[2])
