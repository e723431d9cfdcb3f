"""Live per-run sequence tracking (sans-IO): new, late (reordered) or duplicate.

Definitions, shared with the report (:mod:`manetd.telemetry.analysis`), for one run
and packets taken in arrival order:

- *new*: the first copy of a sequence number above every one seen before;
- *reordered* (late): the first copy of a sequence number below one seen before;
- *duplicate*: any further copy of a sequence number already seen;
- *lost*: a sequence number below the highest seen that never arrived
  (a late arrival takes it out of the lost set again).

The tracker holds the highest sequence number and the missing ones as sorted
half-open intervals, so memory grows with the number of gaps, not of packets.
"""

from __future__ import annotations

import bisect
import enum
from collections.abc import Iterable
from dataclasses import dataclass, field


class Arrival(enum.Enum):
    NEW = "new"
    REORDERED = "reordered"
    DUPLICATE = "duplicate"


@dataclass(slots=True)
class RunTracker:
    """Sequence state of one run. ``max_seq`` is -1 before the first packet.

    Counters: ``rows`` (packets seen), ``received`` (distinct sequence numbers),
    ``duplicates``, ``reordered``; :attr:`lost` is the size of the missing set.
    """

    max_seq: int = -1
    rows: int = 0
    received: int = 0
    duplicates: int = 0
    reordered: int = 0
    _lo: list[int] = field(default_factory=list, repr=False)  # missing interval starts
    _hi: list[int] = field(default_factory=list, repr=False)  # ... and ends (exclusive)
    _lost: int = field(default=0, repr=False)

    @classmethod
    def seeded(cls, max_seq: int, missing: Iterable[tuple[int, int]]) -> RunTracker:
        """A tracker that has seen every sequence number up to ``max_seq`` except the
        half-open ``missing`` intervals (sorted, disjoint), e.g. from the database
        after a restart. Counters other than :attr:`lost` start at 0."""
        t = cls(max_seq=max_seq)
        for lo, hi in missing:
            if not (lo < hi <= max_seq and (not t._hi or lo > t._hi[-1])):
                raise ValueError(f"missing interval [{lo}, {hi}) not sorted, disjoint, below {max_seq}")
            t._lo.append(lo)
            t._hi.append(hi)
            t._lost += hi - lo
        return t

    @property
    def lost(self) -> int:
        return self._lost

    def missing(self) -> list[tuple[int, int]]:
        """The missing sequence numbers as sorted half-open intervals."""
        return list(zip(self._lo, self._hi, strict=True))

    def add(self, seq: int) -> Arrival:
        """Account one arriving packet with sequence number ``seq`` (>= 0)."""
        self.rows += 1
        if seq > self.max_seq:
            if seq > self.max_seq + 1:
                self._lo.append(self.max_seq + 1)
                self._hi.append(seq)
                self._lost += seq - self.max_seq - 1
            self.max_seq = seq
            self.received += 1
            return Arrival.NEW
        i = bisect.bisect_right(self._lo, seq) - 1
        if i < 0 or seq >= self._hi[i]:
            self.duplicates += 1
            return Arrival.DUPLICATE
        lo, hi = self._lo[i], self._hi[i]
        if lo == seq and hi == seq + 1:
            del self._lo[i], self._hi[i]
        elif lo == seq:
            self._lo[i] = seq + 1
        elif hi == seq + 1:
            self._hi[i] = seq
        else:
            self._hi[i] = seq
            self._lo.insert(i + 1, seq + 1)
            self._hi.insert(i + 1, hi)
        self._lost -= 1
        self.received += 1
        self.reordered += 1
        return Arrival.REORDERED
