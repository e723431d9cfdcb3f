"""Model of a proactive link-state routing daemon (olsrd-like), one table per node.

What it reproduces, because the Brain reacts to it:

- Link sensing by HELLO broadcasts every ``hello_interval_s`` (with jitter), each
  received with the radio's broadcast delivery ratio. Node j counts i as a
  neighbour once it heard ``hellos_to_detect`` consecutive hellos from i (none
  missed for longer than ``neighbour_hold_s``) and i's last hello listed j (the
  link is symmetric). The neighbour is dropped ``neighbour_hold_s`` after the last
  hello heard.
- Topology by TC messages every ``tc_interval_s``: each node floods its neighbour
  set; a TC travels hop by hop over symmetric links, each hop a broadcast with
  the radio's delivery ratio. Every receiver keeps the set until
  ``topology_hold_s`` after it last heard that origin.
- Each node computes shortest paths over ITS OWN view (own neighbours + TC sets it
  holds), so tables are stale in different ways: a new multi-hop route appears
  only after hellos detect the link and a TC from it reaches the node.

``metric`` names the path cost:

- ``hop_count``: breadth-first hop count (olsrd without link quality, RFC 3626).
- ``etx``: olsrd's ``LinkQualityLevel 2`` with the ``etx_ff`` plugin
  (:mod:`manetd.sim.etx`): each node measures LQ from the packets (hellos and TC
  frames) it hears of each neighbour in one-second buckets over a window, takes NLQ
  from the neighbour's hellos, and its link cost is ETX = 1 / (LQ x NLQ); broken
  links (LQ or NLQ below 0.1) are not used nor advertised. TCs carry each
  advertised link's cost; a node runs Dijkstra over its own view, using an edge
  only when its reverse is known too (olsrd's SPF ignores edges without an inverse
  edge, its own links to neighbours included). With ``lq_fisheye`` a TC's TTL
  cycles through 2, 8, 2, 16, 2, 8, 2, 255 hops (``LinkQualityFishEye 1``).
  olsrd's SPF backoff is modelled too (``spf_backoff_s``, 1 s): a node runs its
  route computation at most once a second, and with link quality every hello from a
  neighbour that lists another symmetric neighbour counts as a change (olsrd resets
  and re-adds the 2-hop path costs it carries), so the computation runs about once
  a second and a change that comes within a second of the last run (a neighbour
  that expires, a TC) is dropped: the table follows at the first such hello after
  the second is over (``olsr_spf.c``, ``process_package.c``), or a hello interval
  after it when none comes (:mod:`manetd.sim.spf_backoff`).
- ``babel``: babeld's link costs and route selection, in
  :class:`manetd.sim.babel_routing.BabelRouting`.

The metric and timers are :class:`~manetd.sim.routing_timers.RoutingTimers`
(defaults: ``configs/olsrd.conf``'s).

Sans-IO: :meth:`LinkStateRouting.step` takes the time and the radio's delivery
matrix; randomness comes from the generator passed in. With ``hop_count`` the
model draws exactly what it drew before ``etx`` existed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.mission.messages import NodeId
from manetd.mission.routeview import RouteView
from manetd.sim.etx import LQ_BUCKET_S, EtxFF
from manetd.sim.etx_kernel import shortest_paths
from manetd.sim.hop_kernel import hop_paths
from manetd.sim.olsr_kernel import expire_topology, hear_hello, least, sense_neighbours, store_tc, tc_hop
from manetd.sim.routing_timers import RoutingTimers
from manetd.sim.spf_backoff import SpfBackoff

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


_NO_COST = np.zeros(0)
"""The costs of a hop-count TC (none)."""
FISHEYE_TTL = (2, 8, 2, 16, 2, 8, 2, 255)
"""olsrd's TC TTLs in turn with ``LinkQualityFishEye 1`` (``lq_packet.c``)."""


class LinkStateRouting:
    """Every node's routing daemon at once.

    Parameters
    ----------
    ids:
        Node names in roster order (matrix index order).
    timers:
        Metric, hello/TC periods and hold times (s).
    rng:
        Random generator for frame loss and jitter.
    start_s:
        Time (s) of the first :meth:`step`; daemons start with random phases.
    """

    def __init__(self, ids: Sequence[NodeId], timers: RoutingTimers,
                 rng: np.random.Generator, start_s: float = 0.0) -> None:
        self.ids = tuple(ids)
        self.index = {n: i for i, n in enumerate(self.ids)}
        self.timers = timers
        self._rng = rng
        n = len(self.ids)
        self.n = n
        t = timers
        self._next_hello = start_s + rng.uniform(0.0, t.hello_interval_s, n)
        self._next_tc = start_s + rng.uniform(0.0, t.tc_interval_s, n)
        self._heard_last = np.full((n, n), -math.inf)  # [j, i]: j heard i at
        self._heard_count = np.zeros((n, n), dtype=np.int64)
        self._sym = np.zeros((n, n), dtype=bool)  # [j, i]: i's last hello listed j
        self.neighbours: BoolArray = np.zeros((n, n), dtype=bool)
        """[j, i]: j counts i as a symmetric one-hop neighbour."""
        self._fresh = np.zeros(n, dtype=bool)  # a hello's receivers: heard its sender lately
        self._listed = np.zeros(n, dtype=bool)  # a hello's receivers: its sender lists them
        self._topo = np.zeros((n, n, n), dtype=bool)  # [m, o, x]: m holds "o links to x"
        self._topo_exp = np.full((n, n), math.inf)  # [m, o]: m's entry for o expires (inf: none)
        self.next_hop: IntArray = np.full((n, n), -1, dtype=np.int64)
        """[m, d]: index of m's first hop towards d, -1 without a route."""
        self.hops: IntArray = np.full((n, n), -1, dtype=np.int64)
        """[m, d]: hop count of m's route to d, -1 without a route."""
        self._views: list[RouteView | None] = [None] * n
        self._q: FloatArray = np.zeros((n, n))
        self._next_expiry = -math.inf
        self._next_event = -math.inf
        self.hellos_sent = 0
        self.tcs_sent = 0
        self.tc_receptions = 0
        """TC messages taken in (a node's first copy of each), summed over nodes."""
        self.table_changes = 0
        """Routing tables recomputed with a different result, summed over nodes."""
        self.etx: EtxFF | None = None
        """etx_ff link quality of every node's links (metric ``etx``), else None."""
        self.path_cost: FloatArray = np.full((n, n), math.inf)
        """[m, d]: ETX of m's route to d (metric ``etx``; inf without a route)."""
        self._next_lq = np.full(n, math.inf)
        self._now = -math.inf  # time of the last step that did something
        self._topo_cost = np.full((n, n, n) if t.metric != "hop_count" else (0, 0, 0), math.inf)
        """[m, o, x]: cost of "o links to x" in the TC m holds from o (inf: none; etx, babel)."""
        if t.metric == "etx":
            self.etx = EtxFF(n, t.lq_window)
            self._seq = np.zeros(n, dtype=np.int64)  # each node's packet counter
            self._ttl_index = np.zeros(n, dtype=np.int64)
            self._next_lq = self._next_hello.copy()  # the LQ timer starts with the daemon
            self._spf = SpfBackoff(n, t.spf_backoff_s, t.hello_interval_s)

    # --- queries -----------------------------------------------------------------
    def route_view(self, node: NodeId) -> RouteView:
        """``node``'s routing table as the Brain sees it (cached until it changes)."""
        m = self.index[node]
        v = self._views[m]
        if v is None:
            row = self.next_hop[m]
            ids = self.ids
            v = RouteView({ids[d]: ids[h] for d, h in enumerate(row.tolist()) if h >= 0})
            self._views[m] = v
        return v

    def first_hop_index(self, m: int, dest: int) -> int:
        return int(self.next_hop[m, dest])

    def link_quality(self, node: NodeId) -> dict[NodeId, tuple[float, float]]:
        """``node``'s link entries as olsrd's jsoninfo ``/links`` lists them: per
        neighbour (LQ, NLQ) in 0..1, smoothed; empty with ``hop_count``."""
        if self.etx is None:
            return {}
        m = self.index[node]
        e = self.etx
        alive = self._link_entries()[m]
        return {self.ids[i]: (int(e.smooth_lq[m, i]) / 255.0, int(e.smooth_nlq[m, i]) / 255.0)
                for i in alive.nonzero()[0].tolist()}

    def _link_entries(self) -> BoolArray:
        """[j, i]: j holds a link entry for i (heard a hello within the hold time)."""
        return np.asarray(self._heard_last >= self._now - self.timers.neighbour_hold_s)

    # --- time --------------------------------------------------------------------
    def step(self, now_s: float, q: FloatArray) -> None:
        """Advance every daemon to ``now_s`` (s): send the hellos and TCs due, expire
        what timed out, recompute the tables that changed. ``q`` (N, N) is the
        radio's broadcast delivery ratio per pair (0 = out of range)."""
        self._q = q
        if now_s < self._next_event:
            return  # nothing sent, nothing expires: every table stays as it is
        self._now = now_s
        n = self.n
        etx = self.etx
        dirty = np.zeros(n, dtype=bool)
        hello_change = np.zeros(n, dtype=bool)  # etx: heard a hello that olsrd counts as a change
        due = (self._next_hello <= now_s).nonzero()[0]
        for s in due.tolist():
            self._send_hello(s, now_s, q, hello_change)
        if due.size or now_s >= self._next_expiry:
            self._sense_neighbours(now_s, dirty)
        if etx is not None:
            self._lq_timers(now_s, etx, dirty)
        t = self.timers
        for o in (self._next_tc <= now_s).nonzero()[0].tolist():
            self._flood_tc(o, now_s, dirty)
            self._next_tc[o] += t.tc_interval_s + self._rng.uniform(-t.hello_jitter_s, t.hello_jitter_s)
            if self._next_tc[o] <= now_s:
                self._next_tc[o] = now_s + t.tc_interval_s
            self.tcs_sent += 1
        self._expire_topology(now_s, dirty)
        recompute = self._recompute
        if etx is not None:
            recompute = self._recompute_etx
            dirty = self._spf.runs(now_s, dirty, hello_change)
        for m in dirty.nonzero()[0].tolist():
            recompute(m)
        self._next_event = min(least(self._next_hello), least(self._next_tc),
                               least(self._topo_exp) + 1e-9, self._next_expiry, least(self._next_lq),
                               self._spf.due() if etx is not None else math.inf)

    def _send_hello(self, s: int, now_s: float, q: FloatArray, hello_change: BoolArray) -> None:
        """Node ``s`` broadcasts its hello at ``now_s`` (s): who hears it (delivery
        ratios ``q``) counts it, learns whether ``s`` lists them (symmetric), and
        (etx) counts the packet and marks in ``hello_change`` a hello that carries
        2-hop costs; then ``s``'s next hello is drawn."""
        t = self.timers
        rng = self._rng
        etx = self.etx
        fresh, listed = self._fresh, self._listed
        # who hears it, their counts and times, whether s lists them: one loop kernel
        rx = hear_hello(s, rng.random(self.n), q[s], now_s, t.neighbour_hold_s, self._heard_last,
                        self._heard_count, self._sym, fresh, listed)
        if rx.size:
            if etx is not None:
                fresh, listed = fresh[:rx.size], listed[:rx.size]
                self._seq[s] += 1
                etx.count(rx[fresh], s, int(self._seq[s]), now_s)
                etx.create(rx[~fresh], s, now_s)
                etx.heard_hello(rx, s, listed)
                # s lists a symmetric neighbour besides the receiver: its 2-hop costs
                others = np.count_nonzero(self.neighbours[s]) - self.neighbours[s, rx]
                hello_change[rx[self.neighbours[rx, s] & (others > 0)]] = True
        elif etx is not None:
            self._seq[s] += 1
        self._next_hello[s] += t.hello_interval_s + rng.uniform(-t.hello_jitter_s, t.hello_jitter_s)
        if self._next_hello[s] <= now_s:  # a long step: do not send a burst
            self._next_hello[s] = now_s + t.hello_interval_s
        self.hellos_sent += 1

    def _sense_neighbours(self, now_s: float, dirty: BoolArray) -> None:
        """Every node's symmetric neighbours at ``now_s`` (s) from the hellos it heard;
        a node whose set changed is marked in ``dirty``."""
        t = self.timers
        # until the next hello, neighbours change only when one expires
        self._next_expiry = sense_neighbours(now_s, t.hellos_to_detect, t.neighbour_hold_s,
                                             self._heard_last, self._heard_count, self._sym,
                                             self.neighbours, dirty)

    def _expire_topology(self, now_s: float, dirty: BoolArray) -> None:
        """Drop the TC entries whose hold time is over at ``now_s`` (s); their holders
        are marked in ``dirty``."""
        expire_topology(now_s, self._topo_exp, self._topo, self._topo_cost, dirty)

    def _lq_timers(self, now_s: float, etx: EtxFF, dirty: BoolArray) -> None:
        """Every node's one-second etx_ff timer that is due: LQ, hysteresis, costs."""
        due = (self._next_lq <= now_s).nonzero()[0]
        if due.size == 0:
            return
        alive = self._link_entries()
        etx.drop(alive)  # entries gone (HelloValidityTime): no cost
        for j in due.tolist():
            if etx.tick(j, alive[j], self._heard_last[j], now_s, self.timers.hello_interval_s):
                dirty[j] = True
            self._next_lq[j] += LQ_BUCKET_S
            if self._next_lq[j] <= now_s:
                self._next_lq[j] = now_s + LQ_BUCKET_S

    def _flood_tc(self, o: int, now_s: float, dirty: BoolArray) -> None:
        """Flood o's neighbour set over symmetric links; each hop is a broadcast."""
        n = self.n
        etx = self.etx
        adv = self.neighbours[o].copy()
        cost = self._tc_costs(o)
        if cost is not None:
            adv &= np.isfinite(cost)  # broken links are not advertised
        ttl = n
        if etx is not None:
            if self.timers.lq_fisheye:
                ttl = FISHEYE_TTL[int(self._ttl_index[o]) % len(FISHEYE_TTL)]
                self._ttl_index[o] += 1
            alive = self._link_entries()
        got = np.zeros(n, dtype=bool)
        got[o] = True
        frontier = np.array([o], dtype=np.int64)
        rng = self._rng
        hop = 0
        while frontier.size and hop < ttl:
            hop += 1
            # every node of the frontier rebroadcasts once; each copy is its own frame
            draws = rng.random((frontier.size, n))
            if etx is not None:
                air = draws < self._q[frontier]
                for k, f in enumerate(frontier.tolist()):
                    self._seq[f] += 1
                    rx = (air[k] & alive[:, f]).nonzero()[0]
                    rx = rx[rx != f]
                    etx.count(rx, f, int(self._seq[f]), now_s)
            frontier = tc_hop(draws, frontier, self._q, self.neighbours, got)
        got[o] = False
        rx = got.nonzero()[0]
        self.tc_receptions += rx.size
        if rx.size == 0:
            return
        store_tc(rx, o, adv, _NO_COST if cost is None else cost, self._topo, self._topo_cost, self._topo_exp,
                 now_s + self.timers.topology_hold_s, dirty)

    def _tc_costs(self, o: int) -> FloatArray | None:
        """The link costs ``o``'s TC carries (N,; inf: not listed), None by hop count."""
        return None if self.etx is None else np.where(self.neighbours[o], self.etx.cost[o], math.inf)

    def _store(self, m: int, nh: IntArray, hops: IntArray) -> None:
        if not np.array_equal(nh, self.next_hop[m]):
            self.table_changes += 1
            self._views[m] = None
        self.next_hop[m] = nh
        self.hops[m] = hops

    def _recompute(self, m: int) -> None:
        """Breadth-first hop-count shortest paths from m over m's own view
        (:func:`manetd.sim.hop_kernel.hop_paths`)."""
        n = self.n
        nh = np.empty(n, dtype=np.int64)
        hops = np.empty(n, dtype=np.int64)
        hop_paths(m, self.neighbours[m], self._topo[m], nh, hops)
        self._store(m, nh, hops)

    def _recompute_etx(self, m: int) -> None:
        """Dijkstra on ETX from m over m's own view: its own links' costs (symmetric
        neighbours, not broken) and the TC edges it holds, each edge only with its
        reverse edge known (olsrd's SPF; :func:`manetd.sim.etx_kernel.shortest_paths`)."""
        assert self.etx is not None
        n = self.n
        own = np.where(self.neighbours[m], self.etx.cost[m], math.inf)
        dist = np.empty(n)
        nh = np.empty(n, dtype=np.int64)
        hops = np.empty(n, dtype=np.int64)
        shortest_paths(m, own, self._topo_cost[m], dist, nh, hops)
        self.path_cost[m] = dist
        self._store(m, nh, hops)

    # --- faults ------------------------------------------------------------------
    def restart(self, node: NodeId, now_s: float) -> None:
        """``node``'s routing daemon restarts at ``now_s`` (s): it forgets its
        neighbours and topology, its table (and so its kernel routes) empties, and it
        starts hello and TC timers afresh. The others keep it until its next hello,
        which lists none of them (it has heard no one yet), so they drop it as a
        symmetric neighbour; the tables refill as hellos and TCs come in again."""
        m = self.index[node]
        t = self.timers
        self._heard_last[m, :] = -math.inf
        self._heard_count[m, :] = 0
        self._sym[m, :] = False
        self.neighbours[m, :] = False
        self._topo[m] = False
        self._topo_exp[m] = math.inf
        if np.count_nonzero(self.next_hop[m] >= 0):
            self.table_changes += 1
        self.next_hop[m] = -1
        self.hops[m] = -1
        self._views[m] = None
        self._next_hello[m] = now_s + self._rng.uniform(0.0, t.hello_interval_s)
        self._next_tc[m] = now_s + self._rng.uniform(0.0, t.tc_interval_s)
        self.path_cost[m] = math.inf
        if self.etx is not None:  # its link entries and the TCs it held go too
            self.etx.forget(m)
            self._topo_cost[m] = math.inf
            self._seq[m] = 0  # its packet sequence numbers start again
            self._spf.reset(m)
            self._next_lq[m] = self._next_hello[m]
        self._next_event = -math.inf
        self._next_expiry = -math.inf
