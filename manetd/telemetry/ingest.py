"""What the logger does with one datagram, apart from the socket (no I/O of its own).

:class:`Ingest` verifies and decodes (:class:`~manetd.telemetry.wire.TelemetryCodec`),
rejects bad datagrams by reason (counted, never stored as telemetry), classifies good
ones per run (:class:`~manetd.telemetry.seqtrack.RunTracker`) and buffers them in the
:class:`~manetd.telemetry.store.PacketStore`. A run first seen since this logger
started is seeded from the rows already committed, so a restarted logger classifies
late and duplicate packets as before and counts the packets it missed while down as
lost.

Bounds: a tracker is :data:`~manetd.telemetry.seqtrack.WINDOW` bytes, and at most
``max_runs`` are kept; a new run takes the place of the one silent longest, if that
one was silent for ``idle_s`` or more (its rows are committed by then; it is seeded
again should it come back), else the new run's datagram is refused
(:data:`TOO_MANY_RUNS`). Only a holder of the telemetry key can start a run at all.

A stored packet's hop count comes from the TTL it arrived with
(:func:`manetd.telemetry.hops.hop_count`); one that cannot be a hop count is counted
(:attr:`Ingest.hops_refused`, and as :data:`HOPS_REFUSED` in the database's
``rejects``), named in :attr:`Ingest.last_hops_refusal`, and the packet is stored
without one: its sequence number, times and pose count as any other's.
"""

from __future__ import annotations

from dataclasses import dataclass

from manetd.telemetry.hops import TtlError, hop_count
from manetd.telemetry.seqtrack import SEQ_JUMP, TOO_LATE, WINDOW, Arrival, RunTracker
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import REASONS, TelemetryCodec, WireError

TOO_MANY_RUNS = "too_many_runs"
REJECT_REASONS = (*REASONS, TOO_LATE, SEQ_JUMP, TOO_MANY_RUNS)
"""Every reason a datagram is rejected for (``rejects``)."""
HOPS_REFUSED = "hops_refused"
"""The database's ``rejects`` key of stored packets whose TTL gave no hop count."""
MAX_RUNS = 64
IDLE_S = 10.0


@dataclass(slots=True)
class Counts:
    """Counters over an interval or a whole session."""

    received: int = 0
    lost: int = 0  # newly missing sequence numbers (net of late arrivals)
    duplicates: int = 0
    reordered: int = 0
    rejected: int = 0


class Ingest:
    """Datagram handling for one logger session; ``store`` buffers the rows, ``codec``
    verifies them (the telemetry key)."""

    def __init__(self, store: PacketStore, codec: TelemetryCodec, *, max_runs: int = MAX_RUNS,
                 idle_s: float = IDLE_S) -> None:
        self.store = store
        self.codec = codec
        self.max_runs = max_runs
        self.idle_s = idle_s
        self.trackers: dict[int, RunTracker] = {}
        self._seen_s: dict[int, float] = {}
        self.total = Counts()
        self.interval = Counts()
        self.rejects: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        self.last_reject = ""
        self.evicted = 0
        self.hops_refused = 0
        self.last_hops_refusal = ""

    def tracker(self, run_id: int, now_s: float) -> RunTracker | None:
        """The run's tracker, seeded from the database the first time it is needed; None
        when ``max_runs`` runs are tracked and none was silent for ``idle_s``."""
        t = self.trackers.get(run_id)
        if t is None:
            if len(self.trackers) >= self.max_runs:
                oldest = min(self._seen_s, key=self._seen_s.__getitem__)
                if now_s - self._seen_s[oldest] < self.idle_s:
                    return None
                del self.trackers[oldest], self._seen_s[oldest]
                self.evicted += 1
            t = RunTracker.seeded(*self.store.gaps(run_id, WINDOW))
            self.trackers[run_id] = t
        self._seen_s[run_id] = now_s
        return t

    def _reject(self, reason: str, src: str, detail: str) -> None:
        self.rejects[reason] = self.rejects.get(reason, 0) + 1
        self.last_reject = f"{src}: {reason}: {detail}"
        self.store.add_reject(reason, src)
        self.total.rejected += 1
        self.interval.rejected += 1

    def hops(self, ttl: int | None, src: str) -> int | None:
        """The hop count of a packet that arrived with IP TTL ``ttl`` (None: unknown);
        None, counted and named, when the TTL cannot give one."""
        if ttl is None:
            return None
        try:
            return hop_count(ttl)
        except TtlError as exc:
            self.hops_refused += 1
            self.last_hops_refusal = f"{src}: {exc}; packet kept without a hop count"
            self.store.add_reject(HOPS_REFUSED, src)
            return None

    def datagram(self, data: bytes, recv_ns: int, src: str, now_s: float,
                 ttl: int | None = None) -> Arrival | None:
        """Handle one datagram received at ``recv_ns`` (ns since the Unix epoch) from
        ``src`` with IP TTL ``ttl`` (None: not known), ``now_s`` being the logger's
        monotonic clock (s); returns how the packet arrived, or None when it was
        rejected."""
        try:
            pkt = self.codec.decode(data)
        except WireError as exc:
            self._reject(exc.reason, src, exc.detail)
            return None
        t = self.tracker(pkt.run_id, now_s)
        if t is None:
            self._reject(TOO_MANY_RUNS, src,
                         f"{len(self.trackers)} runs active in the last {self.idle_s:g} s")
            return None
        refusal = t.refusal(pkt.seq, now_s, pkt.send_time_ns)
        if refusal is not None:
            self._reject(refusal, src, f"run {pkt.run_id:016x} seq {pkt.seq} (highest {t.max_seq})")
            return None
        lost_before = t.lost
        arrival = t.add(pkt.seq, now_s, pkt.send_time_ns)
        self.store.add(pkt, recv_ns, src, self.hops(ttl, src))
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
        """Sequence numbers currently missing over every run tracked now."""
        return sum(t.lost for t in self.trackers.values())
