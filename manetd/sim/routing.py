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
- Each node computes hop-count shortest paths over ITS OWN view (own neighbours +
  TC sets it holds), so tables are stale in different ways: a new multi-hop route
  appears only after hellos detect the link and a TC from it reaches the node.

Sans-IO: :meth:`LinkStateRouting.step` takes the time and the radio's delivery
matrix; randomness comes from the generator passed in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.mission.messages import NodeId
from manetd.net.routeview import RouteView
from manetd.yamlconf import ConfigError

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class RoutingTimers:
    """Timers of the routing model (s). Defaults: olsrd's ratios with a 1 s hello."""

    hello_interval_s: float = field(default=1.0, metadata={"gt": 0.0, "unit": "s"})
    hello_jitter_s: float = field(default=0.1, metadata={"ge": 0.0, "unit": "s"})
    """Each interval is drawn uniformly in ``interval +- jitter`` (both HELLO and TC)."""
    hellos_to_detect: int = field(default=2, metadata={"ge": 1})
    neighbour_hold_s: float = field(default=3.0, metadata={"gt": 0.0, "unit": "s"})
    tc_interval_s: float = field(default=2.0, metadata={"gt": 0.0, "unit": "s"})
    topology_hold_s: float = field(default=6.0, metadata={"gt": 0.0, "unit": "s"})

    def validate(self) -> None:
        if self.hello_jitter_s >= self.hello_interval_s:
            raise ConfigError("", "hello_jitter_s", "must be below hello_interval_s",
                              "use a jitter of about a tenth of the interval")
        if self.neighbour_hold_s <= self.hello_interval_s:
            raise ConfigError("", "neighbour_hold_s", "must exceed hello_interval_s, or every "
                              "neighbour expires between two hellos", "use 3 x hello_interval_s")
        if self.topology_hold_s <= self.tc_interval_s:
            raise ConfigError("", "topology_hold_s", "must exceed tc_interval_s",
                              "use 3 x tc_interval_s")


class LinkStateRouting:
    """Every node's routing daemon at once.

    Parameters
    ----------
    ids:
        Node names in roster order (matrix index order).
    timers:
        Hello/TC periods and hold times (s).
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
        self.table_changes = 0
        """Routing tables recomputed with a different result, summed over nodes."""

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

    # --- time --------------------------------------------------------------------
    def step(self, now_s: float, q: FloatArray) -> None:
        """Advance every daemon to ``now_s`` (s): send the hellos and TCs due, expire
        what timed out, recompute the tables that changed. ``q`` (N, N) is the
        radio's broadcast delivery ratio per pair (0 = out of range)."""
        self._q = q
        if now_s < self._next_event:
            return  # nothing sent, nothing expires: every table stays as it is
        t = self.timers
        rng = self._rng
        n = self.n
        dirty = np.zeros(n, dtype=bool)
        due = (self._next_hello <= now_s).nonzero()[0]
        for s in due.tolist():
            got = rng.random(n) < q[s]
            got[s] = False
            rx = got.nonzero()[0]
            if rx.size:
                fresh = now_s - self._heard_last[rx, s] <= t.neighbour_hold_s
                self._heard_count[rx, s] = np.where(fresh, self._heard_count[rx, s] + 1, 1)
                self._heard_last[rx, s] = now_s
                # s lists j in its hello if s heard j within the hold time
                self._sym[rx, s] = now_s - self._heard_last[s, rx] <= t.neighbour_hold_s
            self._next_hello[s] += t.hello_interval_s + rng.uniform(-t.hello_jitter_s,
                                                                     t.hello_jitter_s)
            if self._next_hello[s] <= now_s:  # a long step: do not send a burst
                self._next_hello[s] = now_s + t.hello_interval_s
            self.hellos_sent += 1
        if due.size or now_s >= self._next_expiry:
            nb = ((self._heard_count >= t.hellos_to_detect)
                  & (now_s - self._heard_last <= t.neighbour_hold_s) & self._sym)
            dirty |= np.logical_or.reduce(nb != self.neighbours, axis=1)
            self.neighbours = nb
            # until the next hello, neighbours change only when one expires
            last = self._heard_last[nb]
            self._next_expiry = (float(np.minimum.reduce(last)) + t.neighbour_hold_s + 1e-9
                                 if last.size else math.inf)
        for o in (self._next_tc <= now_s).nonzero()[0].tolist():
            self._flood_tc(o, now_s, dirty)
            self._next_tc[o] += t.tc_interval_s + rng.uniform(-t.hello_jitter_s, t.hello_jitter_s)
            if self._next_tc[o] <= now_s:
                self._next_tc[o] = now_s + t.tc_interval_s
            self.tcs_sent += 1
        expired = self._topo_exp < now_s
        if np.count_nonzero(expired):
            mm, oo = np.nonzero(expired)
            self._topo[mm, oo, :] = False
            self._topo_exp[mm, oo] = math.inf
            dirty[mm] = True
        for m in dirty.nonzero()[0].tolist():
            self._recompute(m)
        least = np.minimum.reduce
        self._next_event = min(float(least(self._next_hello)), float(least(self._next_tc)),
                               float(least(self._topo_exp, axis=None)) + 1e-9, self._next_expiry)

    def _flood_tc(self, o: int, now_s: float, dirty: BoolArray) -> None:
        """Flood o's neighbour set over symmetric links; each hop is a broadcast."""
        n = self.n
        adv = self.neighbours[o].copy()
        got = np.zeros(n, dtype=bool)
        got[o] = True
        frontier = np.array([o])
        rng = self._rng
        accepts = self.neighbours.T  # [f, k]: k accepts messages from its neighbour f
        while frontier.size:
            # every node of the frontier rebroadcasts once; each copy is its own frame
            heard = (rng.random((frontier.size, n)) < self._q[frontier]) & accepts[frontier]
            new = np.logical_or.reduce(heard, axis=0) & ~got
            got |= new
            frontier = new.nonzero()[0]
        got[o] = False
        rx = got.nonzero()[0]
        if rx.size == 0:
            return
        differs = np.logical_or.reduce(self._topo[rx, o, :] != adv, axis=1)
        self._topo[rx, o, :] = adv
        self._topo_exp[rx, o] = now_s + self.timers.topology_hold_s
        dirty[rx[differs]] = True

    def _recompute(self, m: int) -> None:
        """Breadth-first hop-count shortest paths from m over m's own view."""
        n = self.n
        adj = self._topo[m].copy()
        adj[m] = self.neighbours[m]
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
        if not np.array_equal(nh, self.next_hop[m]):
            self.table_changes += 1
            self._views[m] = None
        self.next_hop[m] = nh
        self.hops[m] = hops
