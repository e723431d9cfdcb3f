"""A toy world for mission tests: ideal radio, distance-cost routing, point robots.

Links exist between nodes closer than ``r_max_m`` (m) unless ``links`` fixes them.
Routing is shortest path with link cost d^2 (so relays in between are preferred,
as link-quality metrics do); messages sent at one tick arrive at the next tick's
inbox of the destination if the link exists (``dest`` None: every linked node).
Positions move by the commanded point velocity times ``dt_s`` when ``move`` is set.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TypeVar

from manetd.geometry import Obstacle, Pose
from manetd.mission.brain import Brain, BrainInputs, BrainOutputs, Outgoing
from manetd.mission.messages import Message, NodeId
from manetd.mission.routeview import RouteView

M = TypeVar("M")


def shortest_first_hops(
    src: NodeId, nodes: Iterable[NodeId], cost: Mapping[tuple[NodeId, NodeId], float]
) -> dict[NodeId, NodeId]:
    """First hop from ``src`` to every reachable node (Dijkstra; ties by name)."""
    adj: dict[NodeId, list[tuple[NodeId, float]]] = {n: [] for n in nodes}
    for (a, b), c in cost.items():
        adj[a].append((b, c))
    best: dict[NodeId, float] = {src: 0.0}
    first: dict[NodeId, NodeId] = {}
    heap: list[tuple[float, NodeId, NodeId]] = [(0.0, src, src)]
    done: set[NodeId] = set()
    while heap:
        d, n, hop = heapq.heappop(heap)
        if n in done:
            continue
        done.add(n)
        if n != src:
            first[n] = hop
        for m, c in sorted(adj[n]):
            nd = d + c
            if m not in done and nd < best.get(m, math.inf):
                best[m] = nd
                heapq.heappush(heap, (nd, m, m if n == src else hop))
    return first


@dataclass
class ToyTeam:
    brains: dict[NodeId, Brain]
    positions: dict[NodeId, tuple[float, float]]
    r_max_m: float = 22.0
    dt_s: float = 0.1
    move: bool = True
    links: set[frozenset[NodeId]] | None = None
    """Fixed set of links (unordered pairs); None: by distance."""
    routes: dict[NodeId, dict[NodeId, NodeId]] | None = None
    """Fixed routing tables; None: computed from the links every tick."""
    obstacles: dict[NodeId, list[Obstacle]] = field(default_factory=dict)
    now_s: float = 0.0
    inboxes: dict[NodeId, list[Message]] = field(default_factory=dict)
    last: dict[NodeId, BrainOutputs] = field(default_factory=dict)
    sent: list[tuple[float, NodeId, Outgoing]] = field(default_factory=list)
    """Every message sent: (time s, sender node, outgoing)."""

    def linked(self, a: NodeId, b: NodeId) -> bool:
        if a == b:
            return False
        if self.links is not None:
            return frozenset((a, b)) in self.links
        (ax, ay), (bx, by) = self.positions[a], self.positions[b]
        return math.hypot(ax - bx, ay - by) < self.r_max_m

    def route_views(self) -> dict[NodeId, RouteView]:
        if self.routes is not None:
            return {n: RouteView(dict(self.routes.get(n, {}))) for n in self.brains}
        cost: dict[tuple[NodeId, NodeId], float] = {}
        names = sorted(self.brains)
        for a in names:
            for b in names:
                if self.linked(a, b):
                    (ax, ay), (bx, by) = self.positions[a], self.positions[b]
                    cost[(a, b)] = (ax - bx) ** 2 + (ay - by) ** 2 + 1.0
        return {n: RouteView(shortest_first_hops(n, names, cost)) for n in names}

    def tick(self) -> dict[NodeId, BrainOutputs]:
        views = self.route_views()
        outs: dict[NodeId, BrainOutputs] = {}
        for name in sorted(self.brains):
            x, y = self.positions[name]
            o = self.brains[name].step(self.now_s, BrainInputs(
                pose=Pose(x, y, 0.0), routes=views[name], inbox=tuple(self.inboxes.get(name, ())),
                obstacles=tuple(self.obstacles.get(name, ()))))
            outs[name] = o
        self.inboxes = {n: [] for n in self.brains}
        for name, o in outs.items():
            for og in o.outbox:
                self.sent.append((self.now_s, name, og))
                dests = [og.dest] if og.dest is not None else sorted(self.brains)
                for d in dests:
                    if d in self.brains and self.linked(name, d):
                        self.inboxes[d].append(og.msg)
            if self.move:
                x, y = self.positions[name]
                self.positions[name] = (x + o.vx_mps * self.dt_s, y + o.vy_mps * self.dt_s)
        self.last = outs
        self.now_s = round(self.now_s + self.dt_s, 9)
        return outs

    def run(self, duration_s: float) -> dict[NodeId, BrainOutputs]:
        for _ in range(round(duration_s / self.dt_s)):
            self.tick()
        return self.last

    def messages(
        self, kind: type[M], since_s: float = -math.inf
    ) -> list[tuple[float, NodeId, NodeId | None, M]]:
        """Messages of type ``kind`` sent since ``since_s``: (time s, sender, dest, message)."""
        return [(t, s, og.dest, og.msg) for t, s, og in self.sent
                if isinstance(og.msg, kind) and t >= since_s]
