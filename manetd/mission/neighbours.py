"""What a node knows about the others from their beacons (sans-IO).

A beacon is heard only from a one-hop neighbour, so a node with a beacon younger
than ``timeout_s`` (receiver's clock, s) is a neighbour; older entries are kept as
*last known positions* (targets for the lost-predecessor and returning behaviours)
until the table is full, when the longest-silent node is forgotten. Entries are
updated in place: a beacon costs no allocation beyond its position tuple.
"""

from __future__ import annotations

from collections.abc import Iterator

from manetd.mission.messages import Beacon, NodeId


class NeighbourEntry:
    """Last beacon of one node, when it arrived (receiver's clock, s), and its
    position ``xy`` (m)."""

    __slots__ = ("beacon", "rx_s", "xy")

    def __init__(self, beacon: Beacon, rx_s: float) -> None:
        self.beacon = beacon
        self.rx_s = rx_s
        self.xy = (beacon.x_m, beacon.y_m)


class NeighbourTable:
    """Beacons by sender, with freshness ``timeout_s`` (s) and at most ``max_nodes``
    remembered nodes."""

    def __init__(self, timeout_s: float, max_nodes: int) -> None:
        self.timeout_s = timeout_s
        self.max_nodes = max_nodes
        self._entries: dict[NodeId, NeighbourEntry] = {}

    @property
    def entries(self) -> dict[NodeId, NeighbourEntry]:
        """The entries by node, for reading, and for the Brain's beacon receive path
        to update a known node's entry in place (``beacon``, ``rx_s``, ``xy``); new nodes
        come in only by :meth:`add`."""
        return self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def add(self, beacon: Beacon, now_s: float) -> None:
        """Remember the beacon of a node not in the table, heard at ``now_s`` (s);
        forget the longest-silent node first when the table is full."""
        entries = self._entries
        if len(entries) >= self.max_nodes:
            oldest = min(entries, key=lambda n: entries[n].rx_s)
            del entries[oldest]
        entries[beacon.sender] = NeighbourEntry(beacon, now_s)

    def fresh(self, node: NodeId | None, now_s: float) -> Beacon | None:
        """Beacon of ``node`` if it is younger than the timeout, else None."""
        if node is None:
            return None
        e = self._entries.get(node)
        if e is None or now_s - e.rx_s > self.timeout_s:
            return None
        return e.beacon

    def last_position(self, node: NodeId | None) -> tuple[float, float] | None:
        """Last known position (m) of ``node``, however old, or None if never heard."""
        if node is None:
            return None
        e = self._entries.get(node)
        return None if e is None else e.xy

    def fresh_entries(self, now_s: float) -> Iterator[NeighbourEntry]:
        """Entries younger than the timeout, in the order first heard."""
        limit = now_s - self.timeout_s
        for e in self._entries.values():
            if e.rx_s >= limit:
                yield e

    def fresh_positions(self, now_s: float) -> list[tuple[float, float]]:
        """Positions (m) of the nodes younger than the timeout (the neighbours)."""
        limit = now_s - self.timeout_s
        return [e.xy for e in self._entries.values() if e.rx_s >= limit]

    def age_s(self, node: NodeId, now_s: float) -> float | None:
        """Seconds since ``node`` was last heard, or None if never."""
        e = self._entries.get(node)
        return None if e is None else now_s - e.rx_s

    def nodes(self) -> list[NodeId]:
        """Every remembered node, sorted."""
        return sorted(self._entries)
