"""The routing model standing for babeld (``metric: babel``): the link-state model's
hellos, updates and per-node views, with babeld's link costs and route selection.

- Links: each hello feeds the receivers' 16-hello registers and carries the sender's
  IHUs (:class:`manetd.sim.babel.BabelLinks`); every node checks its neighbours on
  babeld's timer (``roughly(1.5 x hello interval)``, sooner after a hello), which
  counts missed hellos. A link counts while its cost is finite; there is no hold time:
  a silent link's cost rises hello by hello, from where its recent history left it.
- Updates: every ``tc_interval_s`` (babeld's ``update-interval``) a node floods its
  link costs (the model's TC, relayed by every node as babeld's routes are), held
  ``topology_hold_s``; the neighbours that hear it also take the entries it holds of
  the others where theirs are older or gone (babeld's update carries all its routes,
  so a node learns a route through a neighbour from that neighbour's update alone);
  each node runs Dijkstra on its view, and babeld's feasibility rules decide which
  route it installs (:class:`manetd.sim.babel_routes.BabelRoutes`): a feasible route
  that beats the installed one (cheaper; with metric smoothing, lower in smoothed
  metric too) replaces it at once, an infeasible one after the sequence number it
  asks for arrives (``SEQNO_WAIT`` hello intervals). Each update also refreshes the
  sender's feasibility distances.

Costs are babeld's metric units (256 a loss-free hop): :attr:`path_cost` holds the
installed routes' metrics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from manetd.geometry import FloatArray
from manetd.mission.messages import NodeId
from manetd.sim.babel import CHECK_FACTOR, BabelLinks, roughly
from manetd.sim.babel_routes import SEQNO_WAIT, BabelRoutes
from manetd.sim.babelconf import Radio, with_smoothing
from manetd.sim.routing import BoolArray, IntArray, LinkStateRouting
from manetd.sim.routing_timers import RoutingTimers

IDLE_CHECK_S = 75.0
"""A node with no neighbours checks them this often (babeld: 1.5 x 50 s)."""


class BabelRouting(LinkStateRouting):
    """Every node's babeld at once (see the module docstring); the parameters are
    :class:`~manetd.sim.routing.LinkStateRouting`'s."""

    def __init__(self, ids: Sequence[NodeId], timers: RoutingTimers,
                 rng: np.random.Generator, start_s: float = 0.0) -> None:
        super().__init__(ids, timers, rng, start_s)
        n = self.n
        self.babel = BabelLinks(n, timers.hello_interval_s)
        self.routes = BabelRoutes(n, SEQNO_WAIT * timers.hello_interval_s,
                                  timers.smoothing_half_life_s or 0.0)
        self._next_check = self._next_hello + CHECK_FACTOR * timers.hello_interval_s
        self._changed = np.zeros(n, dtype=bool)  # link costs changed since the last sensing
        self._arrived = np.zeros(0, dtype=np.int64)  # sequence numbers risen at this step

    def _send_hello(self, s: int, now_s: float, q: FloatArray, hello_change: BoolArray) -> None:
        """``s`` broadcasts its hello and IHUs; who hears it updates its register of
        ``s`` and pulls its neighbour check to ``roughly(1.5 x interval)`` from now."""
        t = self.timers
        rng = self._rng
        got = rng.random(self.n) < q[s]
        got[s] = False
        rx = got.nonzero()[0]
        before = self.babel.cost[rx, s].copy()
        feedback = self.babel.hello(s, rx, now_s)
        self._changed[rx[self.babel.cost[rx, s] != before]] = True
        for j in rx.tolist():
            soon = now_s + roughly(rng, CHECK_FACTOR * t.hello_interval_s)
            self._next_check[j] = min(self._next_check[j], soon)
        self._next_hello[feedback] = now_s  # sent at the next step
        self._next_hello[s] += t.hello_interval_s + rng.uniform(-t.hello_jitter_s, t.hello_jitter_s)
        if self._next_hello[s] <= now_s:
            self._next_hello[s] = now_s + t.hello_interval_s
        self.hellos_sent += 1

    def _sense_neighbours(self, now_s: float, dirty: BoolArray) -> None:
        """The neighbour checks due, the sequence numbers that arrive, and every node's
        usable links (finite cost) at ``now_s`` (s)."""
        t = self.timers
        for j in (self._next_check <= now_s).nonzero()[0].tolist():
            if self.babel.check(j, now_s):
                self._changed[j] = True
            wait = CHECK_FACTOR * t.hello_interval_s if self.babel.exists[j].any() else IDLE_CHECK_S
            self._next_check[j] = now_s + roughly(self._rng, wait)
        self._arrived = self.routes.arrivals(now_s)
        if self._arrived.size:
            dirty[:] = True  # every route to them may be feasible now
        dirty |= self._changed
        self._changed[:] = False
        self.neighbours = np.isfinite(self.babel.cost)
        self._next_expiry = min(float(np.min(self._next_check)), self.routes.next_due())

    def _tc_costs(self, o: int) -> FloatArray | None:
        return np.where(self.neighbours[o], self.babel.cost[o], math.inf)

    def _flood_tc(self, o: int, now_s: float, dirty: BoolArray) -> None:
        """``o``'s update: its link costs to every node, and its feasibility distances;
        the neighbours that hear it (one try) also take what ``o`` knows of the others
        (:meth:`_take_view`)."""
        super()._flood_tc(o, now_s, dirty)
        self.routes.advertise(o, np.arange(self.n))
        got = self._rng.random(self.n) < self._q[o]
        got[o] = False
        for j in got.nonzero()[0].tolist():
            self._take_view(j, o, dirty)

    def _take_view(self, j: int, o: int, dirty: BoolArray) -> None:
        """``j`` takes ``o``'s entries that are fresher than its own (they expire later,
        or ``j`` has none). babeld's update carries every route of its sender, so a node
        that hears a neighbour's update has a route through it to everything that
        neighbour reaches, however long it was cut off; the flooded TC alone would leave
        it without one until every node on the path had flooded again (a link-state
        node needs every link of the path)."""
        exp_o, exp_j = self._topo_exp[o], self._topo_exp[j]
        take = np.isfinite(exp_o) & (~np.isfinite(exp_j) | (exp_o > exp_j))
        take[j] = False
        if not take.any():
            return
        rows = take.nonzero()[0]
        changed = (not np.array_equal(self._topo_cost[j, rows], self._topo_cost[o, rows])
                   or not np.array_equal(self._topo[j, rows], self._topo[o, rows]))
        self._topo[j, rows] = self._topo[o, rows]
        self._topo_cost[j, rows] = self._topo_cost[o, rows]
        self._topo_exp[j, rows] = exp_o[rows]
        if changed:
            dirty[j] = True

    def _relays(self, frontier: IntArray, now_s: float) -> BoolArray:
        """Every node passes on what it hears (babeld re-advertises its routes)."""
        return np.ones((frontier.size, self.n), dtype=bool)

    def _recompute(self, m: int) -> None:
        """Node ``m``'s routes by babeld's rules over its own view."""
        own = np.where(self.neighbours[m], self.babel.cost[m], math.inf)
        nh, hops = self.routes.select(m, own, self._topo_cost[m], self.next_hop[m], self._now)
        self.path_cost[m] = self.routes.metric[m]
        asked = self._arrived[self.routes.requested[m, self._arrived]]
        if asked.size:  # the asked-for number came: an update with it
            self.routes.advertise(m, asked)
            self.routes.requested[m, asked] = False
        self._store(m, nh, hops)

    def restart(self, node: NodeId, now_s: float) -> None:
        """``node``'s babeld restarts: neighbours, routes and feasibility distances
        gone, hello sequence numbers elsewhere (see the base class)."""
        super().restart(node, now_s)
        m = self.index[node]
        self.babel.restart(m)
        self.routes.restart(m)
        self._topo_cost[m] = math.inf
        self._next_check[m] = self._next_hello[m] + CHECK_FACTOR * self.timers.hello_interval_s


def routing_model(ids: Sequence[NodeId], timers: RoutingTimers, rng: np.random.Generator,
                  start_s: float = 0.0, radio: Radio | None = None) -> LinkStateRouting:
    """The model that stands for ``timers``' daemon: :class:`BabelRouting` with
    ``metric: babel``, else olsrd's :class:`~manetd.sim.routing.LinkStateRouting`.
    With the scenario's ``radio``, an unset metric smoothing is the radio's
    (:func:`~manetd.sim.babelconf.with_smoothing`, as the testbed's babeld runs)."""
    if radio is not None:
        timers = with_smoothing(timers, radio)
    cls = BabelRouting if timers.metric == "babel" else LinkStateRouting
    return cls(ids, timers, rng, start_s)
