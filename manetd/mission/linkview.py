"""How one node judges its links: length through the known map's walls, measured
quality (beacons, else the routing daemon's figures), and the weakest link upstream.

:class:`LinkView` is shared by the agent's and the relays' behaviours
(:mod:`manetd.mission.agent`, :mod:`manetd.mission.relay`); it also takes each tick's
``BrainInputs.link_obs`` (:meth:`LinkView.take_obs`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from manetd.mission.linkprior import LinkPrior
from manetd.mission.linkquality import NO_LINK_OBS, LinkObservation, LinkQualityTable
from manetd.mission.messages import LQ_SCALE, NodeId
from manetd.mission.neighbours import NeighbourTable

_OBS_TYPE = {LinkObservation}
_STR_TYPE = {str}


class LinkView:
    """Link judgements of node ``node_id``. ``aware``: ``link_awareness: quality``
    (else no quality is ever measured and lengths are plain distances, the prior
    having no walls); ``drop``: the Brain's drop counter (a reason's name)."""

    def __init__(self, node_id: NodeId, aware: bool, prior: LinkPrior, links: LinkQualityTable,
                 table: NeighbourTable, max_known_nodes: int, drop: Callable[[str], None]) -> None:
        self.node_id = node_id
        self.aware = aware
        self.prior = prior
        self.links = links
        self.table = table
        self.max_known_nodes = max_known_nodes
        self.drop = drop
        self.link_obs: Mapping[NodeId, LinkObservation] = NO_LINK_OBS
        """The last tick's routing daemon and radio view of each neighbour's link."""

    def take_obs(self, obs: Mapping[NodeId, LinkObservation]) -> None:
        """Keep the entries of ``obs`` that are a :class:`LinkObservation` of another
        node (each is checked on construction); drop and count the rest. A mapping
        that is all good is kept as it is (checked again every tick, not copied: the
        simulator hands the same one to every tick between two polls)."""
        try:
            if (len(obs) <= self.max_known_nodes and self.node_id not in obs
                    and {*map(type, obs.values())} == _OBS_TYPE and {*map(type, obs)} == _STR_TYPE):
                self.link_obs = obs
                return
            good = {n: o for n, o in obs.items() if type(o) is LinkObservation and type(n) is str}
            if len(good) > self.max_known_nodes:
                good = dict(sorted(good.items())[:self.max_known_nodes])
        except (AttributeError, TypeError, ValueError):
            good = {}
            self.drop("bad_link_obs")
        else:
            if len(good) != len(obs):
                self.drop("bad_link_obs")
        good.pop(self.node_id, None)
        self.link_obs = good

    def length(self, a: tuple[float, float], b: tuple[float, float]) -> float:
        """A link's length (m) for the distance rules: the effective distance through
        the known map's walls (plain distance without a map or with
        ``link_awareness: distance``)."""
        return self.prior.effective_distance(a, b)

    def quality(self, node: NodeId | None, now_s: float) -> float | None:
        """The measured quality of the link to ``node``: d_f * d_r of beacons, else
        olsrd's LQ * NLQ from ``link_obs``; None while neither has measured it (or with
        ``link_awareness: distance``)."""
        if not self.aware or node is None:
            return None
        q = self.links.quality(node, now_s)
        if q is None:  # not measured from beacons yet: the routing daemon's figure, if any
            o = self.link_obs.get(node)
            if o is not None and o.lq is not None and o.nlq is not None:
                q = o.lq * o.nlq
        return q

    def upstream_quality(self, hop: NodeId | None, now_s: float) -> float:
        """The weakest measured link quality on ``hop``'s route to the base, as ``hop``
        beacons it (``Beacon.route_lq``): 1 where nothing is known (not heard, no
        quality awareness, or its route runs back through this node)."""
        b = self.table.fresh(hop, now_s) if self.aware else None
        if b is None or b.hop_to_base == self.node_id:
            return 1.0
        return b.route_lq / LQ_SCALE

    def route_quality(self, hop: NodeId | None, now_s: float) -> float:
        """The weakest measured link quality on the route through first hop ``hop``
        to the base: the link to ``hop`` (1 until measured) and its upstream figure;
        0 without a route."""
        if hop is None:
            return 0.0
        q = self.quality(hop, now_s)
        up = self.upstream_quality(hop, now_s)
        return up if q is None else min(q, up)
