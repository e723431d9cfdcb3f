"""babeld's route selection over a node's view: a strictly cheaper route replaces the
installed one only when it is feasible, and an infeasible one waits for a new sequence
number (babeld 1.12, ``route.c``, ``message.c``, ``source.c``).

Each node ``m`` keeps, per destination ``d``, the feasibility distance of what it last
advertised for ``d``: the sequence number and the lowest metric advertised with it
(updated when it sends updates: every update interval, at once for a new route, and
when a sequence number it asked for arrives). A route through neighbour ``b`` whose
advertised metric (``refmetric``) is below that distance, or that carries a newer
sequence number, is feasible; a one-hop route to ``d`` itself (refmetric 0) always is.
The installed route stays while no feasible route beats it, however its metric rises;
it is dropped when its metric is infinite and no feasible route is left. Without metric
smoothing (``smoothing_half_life_s`` 0) a route beats it when strictly cheaper. With
smoothing, each node keeps every route's smoothed metric (babeld's
``route_smoothed_metric``: the metric's exponential average with that half-life, over
the piecewise-constant metric), and a route beats the installed one only when it is
better in both (babeld's ``consider_route``, its "strong ordering": metric no higher,
smoothed metric lower). A route that appears (none through that neighbour before)
starts at a smoothed metric of at least ``INFINITY / 2`` (``update_route``), so it
replaces a working route only after several half-lives (about 6 for a one-hop
difference: 24 s at babeld's default 4 s), and replaces a lost one at once.

When the cheapest route is infeasible and the installed one costs at least
:data:`REQUEST_MARGIN` more (or is lost), ``m`` asks for a new sequence number of
``d``; the answer reaches every node ``seqno_wait_s`` later (the request and the
update travel through the relays; :data:`SEQNO_WAIT` hello intervals, as measured in
the testbed), which makes every route to ``d`` feasible until the next advertisement.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.babel import INFINITY
from manetd.sim.etx_kernel import shortest_paths

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

SEQNO_WAIT = 1.3
"""Hello intervals from a sequence number request until the new number arrives and
the route it makes feasible is taken (babeld in the testbed with 1 s hellos: the
two-hop route taken 0.1-1.7 s, median 1.3 s, after the direct link's cost passed it)."""
REQUEST_MARGIN = 512
"""babeld asks for a new sequence number when the installed route costs this much more
than an infeasible one (``send_unfeasible_request``), or its metric rose this much."""


class BabelRoutes:
    """Every node's feasibility distances and the sequence numbers of every destination.

    Parameters
    ----------
    n:
        Number of nodes.
    seqno_wait_s:
        Time from a sequence number request to the new number at every node (s).
    smoothing_half_life_s:
        babeld's ``smoothing-half-life`` (s); 0: no smoothing.
    """

    def __init__(self, n: int, seqno_wait_s: float, smoothing_half_life_s: float = 0.0) -> None:
        self.n = n
        self.seqno_wait_s = seqno_wait_s
        self.half_life_s = smoothing_half_life_s
        self.smoothed = np.full((n, n, n), math.inf)
        """[m, d, b]: m's smoothed metric of its route to d through neighbour b (inf: none)."""
        self._via = np.full((n, n, n), math.inf)  # [m, d, b]: that route's metric since ...
        self._via_s = np.zeros((n, n, n))  # ... this time (s)
        self.seqno = np.zeros(n, dtype=np.int64)
        """[d]: d's sequence number as every node knows it."""
        self.fd_seqno = np.full((n, n), -1, dtype=np.int64)
        """[m, d]: the sequence number of m's feasibility distance for d (-1: none)."""
        self.fd_metric = np.full((n, n), math.inf)
        """[m, d]: the lowest metric m advertised for d with that sequence number."""
        self.metric = np.full((n, n), math.inf)
        """[m, d]: the metric of m's installed route to d (inf: none)."""
        self.request_due = np.full(n, math.inf)
        """[d]: when the new sequence number asked for d arrives (inf: none asked)."""
        self.requested = np.zeros((n, n), dtype=bool)
        """[m, d]: m asked for d's new sequence number and advertises d when it comes."""
        self.requests = 0
        """Sequence number requests sent, summed over nodes."""

    def feasible(self, m: int, d: int, first_hop: int, refmetric: float) -> bool:
        return bool(first_hop == d or self.fd_seqno[m, d] < self.seqno[d]
                    or refmetric < self.fd_metric[m, d])

    def advertise(self, m: int, dests: IntArray) -> None:
        """``m`` sends updates for ``dests``: its feasibility distances follow."""
        for d in dests.tolist():
            mu = float(self.metric[m, d])
            if math.isinf(mu):
                continue
            if self.fd_seqno[m, d] < self.seqno[d]:
                self.fd_seqno[m, d] = self.seqno[d]
                self.fd_metric[m, d] = mu
            else:
                self.fd_metric[m, d] = min(float(self.fd_metric[m, d]), mu)

    def arrivals(self, now_s: float) -> IntArray:
        """The destinations whose asked-for sequence number arrives by ``now_s`` (s);
        their number rises."""
        due = (self.request_due <= now_s).nonzero()[0]
        self.seqno[due] += 1
        self.request_due[due] = math.inf
        return due

    def next_due(self) -> float:
        return float(np.min(self.request_due))

    def _request(self, m: int, d: int, now_s: float) -> None:
        if not self.requested[m, d]:
            self.requests += 1
        self.requested[m, d] = True
        if math.isinf(self.request_due[d]):
            self.request_due[d] = now_s + self.seqno_wait_s

    def select(self, m: int, own: FloatArray, topo: FloatArray, installed: IntArray,
               now_s: float) -> tuple[IntArray, IntArray]:
        """Node ``m``'s routes over its view (``own``: its link costs; ``topo``: the
        link costs it holds from the others' updates; metric units, inf no link),
        starting from its ``installed`` first hops (-1 none). Returns the first hops
        and hop counts (-1 without a route); :attr:`metric` holds the metrics."""
        n = self.n
        paths = _Paths(m, own, topo)
        if self.half_life_s > 0.0:
            self._smooth(m, paths, now_s)
        best_metric, best_hops = paths.best
        out_nh = np.full(n, -1, dtype=np.int64)
        out_hops = np.full(n, -1, dtype=np.int64)
        out_metric = np.full(n, math.inf)
        new_routes = []
        for d in range(n):
            if d == m:
                continue
            h0 = int(installed[d])
            choice = self._choose(m, d, h0, paths, now_s)
            if choice < 0:
                continue
            vd, vh = (best_metric, best_hops) if choice == paths.first_hop[d] else paths.through(choice)
            out_nh[d], out_hops[d], out_metric[d] = choice, vh[d], vd[d]
            if h0 < 0:
                new_routes.append(d)
        self.metric[m] = out_metric
        self.advertise(m, np.array(new_routes, dtype=np.int64))
        return out_nh, out_hops

    def _smooth(self, m: int, paths: _Paths, now_s: float) -> None:
        """Bring ``m``'s smoothed metrics up to ``now_s`` (s) over the metrics they had
        since the last call, then take the routes' metrics now (see the module docstring)."""
        via = np.full((self.n, self.n), math.inf)
        for b in paths.neighbours:
            via[:, b] = paths.through(b)[0]
        old, sm = self._via[m], self.smoothed[m]
        held = np.isfinite(old) & np.isfinite(sm)
        decay = np.exp2(-(now_s - self._via_s[m]) / self.half_life_s)
        base = np.where(held, old, 0.0)
        gap = np.where(held, sm, 0.0) - base
        sm = np.where(held, base + gap * decay, sm)
        new_route = ~np.isfinite(old) & np.isfinite(via)
        sm = np.where(new_route, np.maximum(via, INFINITY // 2), sm)
        self.smoothed[m] = np.where(np.isfinite(via), sm, math.inf)
        self._via[m] = via
        self._via_s[m] = now_s

    def _beats(self, m: int, d: int, b: int, mu_b: float, h0: int, mu0: float) -> bool:
        """Whether the route to ``d`` through ``b`` (metric ``mu_b``) may replace the
        installed one through ``h0`` (``mu0``; inf: lost): strictly cheaper without
        smoothing, else no dearer and lower in smoothed metric."""
        if math.isinf(mu0):
            return True
        if self.half_life_s <= 0.0:
            return mu_b < mu0
        return mu_b <= mu0 and bool(self.smoothed[m, d, b] < self.smoothed[m, d, h0])

    def _choose(self, m: int, d: int, h0: int, paths: _Paths, now_s: float) -> int:
        """``m``'s first hop to ``d`` (-1: none) with ``h0`` installed (-1: none):
        the cheapest route if it is feasible and beats the installed one
        (:meth:`_beats`), else the cheapest feasible one that beats it, else the
        installed one while its metric is finite; asks for a new sequence number when
        the cheapest is infeasible and the installed one costs :data:`REQUEST_MARGIN`
        more, or is lost."""
        best = int(paths.first_hop[d])
        mu_best = float(paths.best[0][d])
        if best >= 0 and best == h0:
            return best
        mu0 = float(paths.through(h0)[0][d]) if h0 >= 0 and h0 in paths.neighbours else math.inf
        if best < 0 or mu_best >= mu0:
            if h0 >= 0 and math.isinf(mu0):
                self._request(m, d, now_s)  # the installed route is lost, none left
            return h0 if math.isfinite(mu0) else -1
        best_feasible = self.feasible(m, d, best, mu_best - paths.own[best])
        if best_feasible and self._beats(m, d, best, mu_best, h0, mu0):
            return best
        if not best_feasible and (math.isinf(mu0) or mu0 >= mu_best + REQUEST_MARGIN):
            self._request(m, d, now_s)
        choice, choice_mu = (h0 if math.isfinite(mu0) else -1), mu0
        for b in paths.neighbours:
            mu_b = float(paths.through(b)[0][d])
            if (b not in (best, h0) and mu_b < choice_mu and self.feasible(m, d, b, mu_b - paths.own[b])
                    and self._beats(m, d, b, mu_b, h0, mu0)):
                choice, choice_mu = b, mu_b
        return choice

    def restart(self, m: int) -> None:
        """``m`` restarts: no routes, no feasibility distances, no requests."""
        self.fd_seqno[m] = -1
        self.fd_metric[m] = math.inf
        self.metric[m] = math.inf
        self.requested[m] = False
        self.smoothed[m] = math.inf
        self._via[m] = math.inf


class _Paths:
    """Node ``m``'s cheapest paths over its view (``own``, ``topo``: link costs in
    metric units), overall and through each neighbour."""

    def __init__(self, m: int, own: FloatArray, topo: FloatArray) -> None:
        self.m = m
        self.own = own
        self.topo = topo
        self.neighbours = np.isfinite(own).nonzero()[0].tolist()
        self._via: dict[int, tuple[FloatArray, IntArray]] = {}
        self.first_hop, self.best = self._run(own)

    def _run(self, own: FloatArray) -> tuple[IntArray, tuple[FloatArray, IntArray]]:
        n = own.shape[0]
        dist = np.empty(n)
        nh = np.empty(n, dtype=np.int64)
        hops = np.empty(n, dtype=np.int64)
        shortest_paths(self.m, own, self.topo, dist, nh, hops)
        unreachable = dist >= INFINITY  # babeld's metric stops at INFINITY
        nh[unreachable] = -1
        dist[unreachable] = math.inf
        return nh, (dist, hops)

    def through(self, b: int) -> tuple[FloatArray, IntArray]:
        """The cheapest paths whose first hop is ``b`` (metrics, hop counts)."""
        if b not in self._via:
            only = np.full(self.own.shape[0], math.inf)
            only[b] = self.own[b]
            self._via[b] = self._run(only)[1]
        return self._via[b]
