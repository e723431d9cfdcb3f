"""What the logger does with one datagram, apart from the socket (no I/O of its own).

:class:`Ingest` decodes, rejects bad datagrams by reason (counted, never stored as
telemetry), classifies good ones per run (:class:`~manetd.telemetry.seqtrack.RunTracker`)
and buffers them in the :class:`~manetd.telemetry.store.PacketStore`. A run first
seen since this logger started is seeded from the rows already committed, so a
restarted logger classifies late and duplicate packets as before and counts the
packets it missed while down as lost.
"""

from __future__ import annotations

from dataclasses import dataclass

from manetd.telemetry.seqtrack import Arrival, RunTracker
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import REASONS, WireError, decode


@dataclass(slots=True)
class Counts:
    """Counters over an interval or a whole session."""

    received: int = 0
    lost: int = 0  # newly missing sequence numbers (net of late arrivals)
    duplicates: int = 0
    reordered: int = 0
    rejected: int = 0


class Ingest:
    """Datagram handling for one logger session; ``store`` buffers the rows."""

    def __init__(self, store: PacketStore) -> None:
        self.store = store
        self.trackers: dict[int, RunTracker] = {}
        self.total = Counts()
        self.interval = Counts()
        self.rejects: dict[str, int] = dict.fromkeys(REASONS, 0)
        self.last_reject = ""

    def tracker(self, run_id: int) -> RunTracker:
        """The run's tracker, seeded from the database the first time it is needed."""
        t = self.trackers.get(run_id)
        if t is None:
            max_seq, missing = self.store.gaps(run_id)
            t = RunTracker.seeded(max_seq, missing)
            self.trackers[run_id] = t
        return t

    def datagram(self, data: bytes, recv_ns: int, src: str) -> Arrival | None:
        """Handle one datagram received at ``recv_ns`` (ns since the Unix epoch) from
        ``src``; returns how the packet arrived, or None when it was rejected."""
        try:
            pkt = decode(data)
        except WireError as exc:
            self.rejects[exc.reason] = self.rejects.get(exc.reason, 0) + 1
            self.last_reject = f"{src}: {exc}"
            self.store.add_reject(exc.reason, src)
            self.total.rejected += 1
            self.interval.rejected += 1
            return None
        t = self.tracker(pkt.run_id)
        lost_before = t.lost
        arrival = t.add(pkt.seq)
        self.store.add(pkt, recv_ns, src)
        dlost = t.lost - lost_before
        for c in (self.total, self.interval):
            c.received += 1
            c.lost += dlost
            if arrival is Arrival.DUPLICATE:
                c.duplicates += 1
            elif arrival is Arrival.REORDERED:
                c.reordered += 1
        return arrival

    def take_interval(self) -> Counts:
        """The interval's counts; starts a new interval."""
        c, self.interval = self.interval, Counts()
        return c

    def lost_total(self) -> int:
        """Sequence numbers currently missing over every run this session has seen."""
        return sum(t.lost for t in self.trackers.values())
