"""What the kernel routing table says, in node names: the Brain's routing input.

Built by ``manetd.net.routes`` from netlink route entries on a robot, and by the
simulator's routing model in simulation. Pure data.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

from manetd.mission.messages import NodeId


@dataclass(frozen=True)
class RouteView:
    """One node's routing table as seen at one instant.

    ``next_hop`` maps every reachable destination to the first hop towards it; a
    one-hop neighbour maps to itself.
    """

    next_hop: Mapping[NodeId, NodeId] = field(default_factory=dict)

    @cached_property
    def neighbours(self) -> frozenset[NodeId]:
        """Destinations one hop away (first hop == destination)."""
        return frozenset(d for d, h in self.next_hop.items() if d == h)

    @cached_property
    def reachable(self) -> frozenset[NodeId]:
        """Every destination with a route."""
        return frozenset(self.next_hop)

    def first_hop(self, dest: NodeId) -> NodeId | None:
        """First hop towards ``dest``, or None without a route."""
        return self.next_hop.get(dest)
