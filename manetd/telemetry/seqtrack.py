"""Live per-run sequence tracking (sans-IO): new, late (reordered) or duplicate, in
bounded memory and constant time per packet.

Definitions, shared with the report (:mod:`manetd.telemetry.analysis`), for one run
and packets taken in arrival order:

- *new*: the first copy of a sequence number above every one seen before;
- *reordered* (late): the first copy of a sequence number below one seen before;
- *duplicate*: any further copy of a sequence number already seen;
- *lost*: a sequence number below the highest seen that never arrived
  (a late arrival takes it out of the lost set again).

The tracker remembers which of the last :data:`WINDOW` sequence numbers below the
highest arrived (one byte each, a ring): a packet is O(1) whatever the gaps, and a
run costs :data:`WINDOW` bytes however it behaves. A sequence number further behind
is final: a copy of it is refused (:data:`TOO_LATE`, not stored), so the report,
which counts what was stored, agrees; so is one sent more than :data:`LATE_S` before
the newest (the sender's own clock: a recording of a packet the logger never got,
replayed later, is not a late arrival). A sequence number further ahead than the
sender can have counted since the last new one (:data:`MAX_JUMP` plus
:data:`MAX_RATE_HZ` per second of the logger's clock) is refused too
(:data:`SEQ_JUMP`): no single datagram makes a run lose 2^62 packets.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Final

WINDOW: Final = 16384
"""Sequence numbers behind the highest that may still arrive late (16 s at 1000 Hz)."""
LATE_S: Final = 1.0
"""A packet sent this long (s, sender clock) before the newest is not taken as late."""
MAX_JUMP: Final = 1024
MAX_RATE_HZ: Final = 1000.0
"""The sender's top rate (``manetd.telemetry.sender.MAX_RATE_HZ``)."""
TOO_LATE: Final = "too_late"
SEQ_JUMP: Final = "seq_jump"

_ZEROS = memoryview(bytes(WINDOW))
_ONES = memoryview(b"\x01" * WINDOW)


class Arrival(enum.Enum):
    NEW = "new"
    REORDERED = "reordered"
    DUPLICATE = "duplicate"


@dataclass(slots=True)
class RunTracker:
    """Sequence state of one run. ``max_seq`` is -1 before the first packet.

    Counters: ``rows`` (packets taken), ``received`` (distinct sequence numbers),
    ``duplicates``, ``reordered``; :attr:`lost` is the size of the missing set.
    ``last_s`` is when (logger clock, s) the last new sequence number was taken,
    ``newest_send_ns`` the latest send time (sender clock, ns) taken.
    """

    max_seq: int = -1
    rows: int = 0
    received: int = 0
    duplicates: int = 0
    reordered: int = 0
    last_s: float = -math.inf
    newest_send_ns: int = -(2**63)
    _ring: bytearray = field(default_factory=lambda: bytearray(WINDOW), repr=False)
    """``_ring[s % WINDOW]``: 1 when ``s`` (within the window below ``max_seq``) arrived."""
    _lost: int = field(default=0, repr=False)

    @classmethod
    def seeded(cls, max_seq: int, received: int, missing: Iterable[tuple[int, int]],
               newest_send_ns: int = -(2**63)) -> RunTracker:
        """A tracker that has seen ``received`` distinct sequence numbers up to ``max_seq``,
        missing the half-open ``missing`` intervals (sorted, disjoint) of the window below
        it (older ones count as lost, final), the newest sent at ``newest_send_ns``, e.g.
        from the database after a restart. Counters other than :attr:`lost` start at 0;
        the first packet is not bounded in its jump (how long the logger was down is
        not known)."""
        if not 0 <= received <= max_seq + 1:
            raise ValueError(f"{received} sequence numbers received, highest {max_seq}")
        t = cls(max_seq=max_seq, newest_send_ns=newest_send_ns)
        t._lost = max_seq + 1 - received
        if max_seq >= 0:
            t._fill(max(0, max_seq - WINDOW + 1), max_seq + 1, 1)
        last = -1
        for lo, hi in missing:
            if not (last <= lo < hi <= max_seq):
                raise ValueError(f"missing interval [{lo}, {hi}) not sorted, disjoint, below {max_seq}")
            last = hi
            t._fill(max(lo, max_seq - WINDOW + 1), hi, 0)
        return t

    @property
    def lost(self) -> int:
        return self._lost

    def missing(self) -> list[tuple[int, int]]:
        """The missing sequence numbers within the window, as sorted half-open intervals."""
        out: list[tuple[int, int]] = []
        start = None
        for s in range(max(0, self.max_seq - WINDOW + 1), self.max_seq + 1):
            if not self._ring[s % WINDOW]:
                start = s if start is None else start
            elif start is not None:
                out.append((start, s))
                start = None
        if start is not None:
            out.append((start, self.max_seq + 1))
        return out

    def refusal(self, seq: int, now_s: float, send_ns: int = 0) -> str | None:
        """Why ``seq`` (>= 0) sent at ``send_ns`` (sender clock, ns) and arriving at
        ``now_s`` (logger clock, s) is not taken (:data:`TOO_LATE`, :data:`SEQ_JUMP`), or
        None. Changes nothing."""
        top = self.max_seq
        if seq > top:
            if top >= 0 and seq - top > MAX_JUMP + MAX_RATE_HZ * max(0.0, now_s - self.last_s):
                return SEQ_JUMP
            return None
        if seq <= top - WINDOW or send_ns < self.newest_send_ns - LATE_S * 1e9:
            return TOO_LATE
        return None

    def add(self, seq: int, now_s: float = 0.0, send_ns: int = 0) -> Arrival:
        """Account one arriving packet with sequence number ``seq`` sent at ``send_ns``,
        which :meth:`refusal` passed."""
        self.rows += 1
        self.newest_send_ns = max(self.newest_send_ns, send_ns)
        top = self.max_seq
        if seq > top:
            self._fill(top + 1, seq, 0)
            self._ring[seq % WINDOW] = 1
            self._lost += seq - top - 1
            self.max_seq = seq
            self.last_s = max(self.last_s, now_s)
            self.received += 1
            return Arrival.NEW
        i = seq % WINDOW
        if self._ring[i]:
            self.duplicates += 1
            return Arrival.DUPLICATE
        self._ring[i] = 1
        self._lost -= 1
        self.received += 1
        self.reordered += 1
        return Arrival.REORDERED

    def _fill(self, lo: int, hi: int, value: int) -> None:
        """Mark ``[lo, hi)`` (the last :data:`WINDOW` of it) with ``value`` (0 or 1)."""
        lo = max(lo, hi - WINDOW)
        if lo >= hi:
            return
        a, b = lo % WINDOW, (hi - 1) % WINDOW + 1
        src = _ONES if value else _ZEROS
        if a < b:
            self._ring[a:b] = src[:b - a]
        else:
            self._ring[a:] = src[:WINDOW - a]
            self._ring[:b] = src[:b]
