"""The link-state routing model: detection by hellos, hold times, stale tables."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from manetd.sim import olsr_kernel
from manetd.sim import routing as routing_mod
from manetd.sim.jit import plain
from manetd.sim.radio import DiskRadio
from manetd.sim.routing import LinkStateRouting
from manetd.sim.routing_timers import RoutingTimers

TIMERS = RoutingTimers(hello_interval_s=1.0, hello_jitter_s=0.0, hellos_to_detect=2,
                       neighbour_hold_s=3.0, tc_interval_s=2.0, topology_hold_s=6.0)


def run_until(rt: LinkStateRouting, xy: np.ndarray, t0: float, t1: float, cond=None,
              dt: float = 0.1) -> float | None:
    q = DiskRadio(25.0).quality(xy)
    k = 0
    while t0 + k * dt <= t1 + 1e-9:
        t = t0 + k * dt
        rt.step(t, q)
        if cond is not None and cond(rt):
            return t
        k += 1
    return None


def chain(n: int, spacing: float = 20.0) -> np.ndarray:
    return np.column_stack([np.arange(n) * spacing, np.zeros(n)])


def test_multi_hop_route_takes_hellos_and_a_tc_to_appear() -> None:
    ids = ["base", "r1", "r2", "agent"]
    rt = LinkStateRouting(ids, TIMERS, np.random.default_rng(3))
    t = run_until(rt, chain(4), 0.0, 30.0, lambda r: r.route_view("agent").first_hop("base"))
    assert t is not None
    # two hellos to detect the links, then a TC from r1 (3 hops away) must reach the agent
    assert t >= TIMERS.hello_interval_s * (TIMERS.hellos_to_detect - 1)
    assert t > 1.0
    v = rt.route_view("agent")
    assert v.first_hop("base") == "r2"
    assert v.neighbours == frozenset({"r2"})
    assert rt.hops[3, 0] == 3
    assert rt.route_view("base").first_hop("agent") == "r1"


def test_hop_count_shortest_path_is_chosen() -> None:
    ids = ["a", "b", "c", "d"]
    # a-b-d and a-c-d exist, and also a direct a-d: one hop wins
    xy = np.array([[0.0, 0.0], [12.0, 5.0], [12.0, -5.0], [24.0, 0.0]])
    rt = LinkStateRouting(ids, TIMERS, np.random.default_rng(1))
    run_until(rt, xy, 0.0, 20.0)
    assert rt.route_view("a").first_hop("d") == "d"
    xy[3] = [30.0, 0.0]  # now 30 m from a: two hops through b or c
    run_until(rt, xy, 20.1, 40.0)
    assert rt.route_view("a").first_hop("d") in {"b", "c"}
    assert rt.hops[0, 3] == 2


def test_broken_link_stays_in_the_table_until_the_hold_time() -> None:
    ids = ["a", "b"]
    xy = np.array([[0.0, 0.0], [10.0, 0.0]])
    rt = LinkStateRouting(ids, TIMERS, np.random.default_rng(2))
    run_until(rt, xy, 0.0, 10.0)
    assert rt.route_view("a").first_hop("b") == "b"
    xy[1] = [40.0, 0.0]
    lost = run_until(rt, xy, 10.1, 30.0, lambda r: r.route_view("a").first_hop("b") is None)
    assert lost is not None
    # the last hello was heard at most one interval before the cut; dropped after the hold
    assert TIMERS.neighbour_hold_s - TIMERS.hello_interval_s - 0.2 <= lost - 10.1
    assert lost - 10.1 <= TIMERS.neighbour_hold_s + 0.2


def test_remote_tables_are_stale_until_topology_news_arrives() -> None:
    ids = ["base", "r1", "r2", "agent"]
    xy = chain(4)
    rt = LinkStateRouting(ids, TIMERS, np.random.default_rng(5))
    run_until(rt, xy, 0.0, 20.0)
    assert rt.route_view("base").first_hop("agent") == "r1"
    xy[3] = [100.0, 0.0]  # agent walks out of r2's range
    # r2 notices first (its own neighbour expires); the base learns it from r2's next TC
    t_r2 = run_until(rt, xy, 20.1, 40.0, lambda r: r.route_view("r2").first_hop("agent") is None)
    assert t_r2 is not None
    assert rt.route_view("base").first_hop("agent") == "r1"  # stale at that instant
    t_base = run_until(rt, xy, t_r2 + 0.1, 60.0,
                       lambda r: r.route_view("base").first_hop("agent") is None)
    assert t_base is not None and t_base > t_r2


def test_hellos_lost_on_a_poor_link_delay_detection() -> None:
    ids = ["a", "b"]
    xy = np.array([[0.0, 0.0], [10.0, 0.0]])
    times = []
    for seed in range(20):
        rt = LinkStateRouting(ids, TIMERS, np.random.default_rng(seed))
        q = DiskRadio(25.0, loss_probability=0.6).quality(xy)
        for k in range(400):
            rt.step(k * 0.1, q)
            if rt.route_view("a").first_hop("b"):
                times.append(k * 0.1)
                break
    clean = []
    for seed in range(20):
        rt = LinkStateRouting(ids, TIMERS, np.random.default_rng(seed))
        q = DiskRadio(25.0).quality(xy)
        for k in range(400):
            rt.step(k * 0.1, q)
            if rt.route_view("a").first_hop("b"):
                clean.append(k * 0.1)
                break
    assert len(clean) == 20
    assert np.mean(times) > np.mean(clean) + 0.5


def test_route_view_is_cached_until_the_table_changes() -> None:
    ids = ["a", "b"]
    rt = LinkStateRouting(ids, TIMERS, np.random.default_rng(0))
    run_until(rt, np.array([[0.0, 0.0], [5.0, 0.0]]), 0.0, 10.0)
    v1 = rt.route_view("a")
    run_until(rt, np.array([[0.0, 0.0], [5.0, 0.0]]), 10.1, 12.0)
    assert rt.route_view("a") is v1


def bfs_by_levels(m: int, own: np.ndarray, topo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hop-count search as numpy levels (the model's code before the kernel): the
    oracle of :func:`manetd.sim.hop_kernel.hop_paths`."""
    n = own.shape[0]
    adj = topo.copy()
    adj[m] = own
    adj[:, m] = False
    nh = np.full(n, -1, dtype=np.int64)
    hops = np.full(n, -1, dtype=np.int64)
    visited = np.zeros(n, dtype=bool)
    visited[m] = True
    frontier = adj[m].nonzero()[0]
    nh[frontier] = frontier
    hops[frontier] = 1
    visited[frontier] = True
    level = 1
    while frontier.size:
        level += 1
        sub = adj[frontier] & ~visited
        cols = np.logical_or.reduce(sub, axis=0).nonzero()[0]
        if cols.size == 0:
            break
        parent = frontier[np.argmax(sub[:, cols], axis=0)]
        nh[cols] = nh[parent]
        hops[cols] = level
        visited[cols] = True
        frontier = cols
    return nh, hops


def test_hop_paths_kernel_equals_the_level_search_compiled_and_plain() -> None:
    """Random views (asymmetric, dense and sparse, self-loops, m listed by others):
    first hops and hop counts as the numpy level search gives them, ties included,
    compiled and as plain Python."""
    from manetd.sim.hop_kernel import hop_paths
    from manetd.sim.jit import plain

    rng = np.random.default_rng(18)
    reached = 0
    for trial in range(300):
        n = int(rng.integers(1, 40))
        density = float(rng.choice([0.02, 0.08, 0.2, 0.6]))
        topo = rng.random((n, n)) < density
        own = rng.random(n) < density
        m = int(rng.integers(0, n))
        want = bfs_by_levels(m, own, topo)
        for fn in (hop_paths, plain(hop_paths)):
            nh = np.empty(n, dtype=np.int64)
            hops = np.empty(n, dtype=np.int64)
            fn(m, own, topo, nh, hops)
            assert np.array_equal(nh, want[0]), trial
            assert np.array_equal(hops, want[1]), trial
        reached += int((want[1] > 1).sum())
    assert reached > 500  # many multi-hop routes were compared, not only direct ones


@pytest.mark.parametrize("metric", ["hop_count", "etx"])
def test_the_plain_olsrd_kernels_are_the_same_model(metric: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without numba the routing model runs its kernels as plain Python: the same
    draws, tables, neighbours and topology as compiled, over lossy links that come
    and go (a team walking apart and back)."""
    timers = dataclasses.replace(TIMERS, hello_jitter_s=0.1, metric=metric)
    ids = [f"n{k}" for k in range(9)]

    def run() -> tuple[np.ndarray, ...]:
        rt = LinkStateRouting(ids, timers, np.random.default_rng(8))
        for k in range(600):
            xy = chain(9, 10.0 + 15.0 * abs(math.sin(k / 150.0)))
            rt.step(0.1 * k, DiskRadio(25.0, loss_probability=0.2).quality(xy))
        return rt.next_hop, rt.hops, rt.neighbours, rt._topo, rt._topo_exp, np.array([rt.table_changes])

    compiled = run()
    for name in ("hear_hello", "sense_neighbours", "tc_hop", "store_tc", "expire_topology", "least"):
        monkeypatch.setattr(routing_mod, name, plain(getattr(olsr_kernel, name)))
    for a, b in zip(compiled, run(), strict=True):
        assert np.array_equal(a, b)
    assert compiled[-1][0] > 20  # the tables did change along the way
