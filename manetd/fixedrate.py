"""Fixed-rate deadlines, sans-IO: the one schedule every periodic loop keeps.

Deadline ``k`` of a :class:`FixedRate` is ``origin + k * period`` (counted from the
index the schedule was last anchored at), never the previous wake-up plus a period,
so a late wake-up never shifts the later deadlines (no drift). The time unit is the
caller's: seconds as floats, or nanoseconds as ints (exact). What a loop does when it
falls behind is its own policy, each one method here:

- :meth:`FixedRate.skip_late`: jump to the latest deadline already past, keep the
  origin, count what was skipped (the daemon's control tick,
  :class:`manetd.daemon.ticker.Ticker`);
- :meth:`FixedRate.reanchor`: move the schedule to start again at a given time (the
  telemetry sender when it is far behind, :class:`manetd.telemetry.schedule.RateSchedule`);
- :meth:`FixedRate.fired`: after the event ran, the next deadline, or one period
  from now when that one is past or too far (the Brain's beacons and path messages:
  a node that was not stepped for a while does not send a burst);
- no policy, :meth:`FixedRate.next_after` alone: every deadline is kept, however late
  (the test peers' beacons, ``manetd drive``'s samples).

Nothing here reads a clock: every time is passed in.
"""

from __future__ import annotations

from typing import Generic, TypeVar

T = TypeVar("T", int, float)


class FixedRate(Generic[T]):
    """Deadlines every ``period`` from ``origin`` (the deadline of index 0), in the
    caller's time unit. ``period`` > 0. An ``origin`` of ``-inf`` (floats) makes
    every deadline due at once until the schedule is anchored (:meth:`fired` does
    that at the first event)."""

    __slots__ = ("_base", "index", "origin", "period")

    def __init__(self, period: T, origin: T) -> None:
        if not period > 0:
            raise ValueError(f"period {period!r} must be > 0")
        self.period: T = period
        self.origin: T = origin
        """The deadline of the index the schedule was anchored at (:meth:`reanchor`)."""
        self.index = 0
        """The index of the next deadline (the loop advances it)."""
        self._base = 0

    def deadline(self, index: int | None = None) -> T:
        """When deadline ``index`` (default: the next, :attr:`index`) is due."""
        k = self.index if index is None else index
        return self.origin + (k - self._base) * self.period

    def next_after(self) -> T:
        """The deadline after the next: it becomes the next."""
        self.index += 1
        return self.deadline()

    def skip_late(self, now: T) -> int:
        """Skip the deadlines after the next one that ``now`` has passed too: the next
        becomes the latest deadline not after ``now``; the origin stays (no drift).
        Returns how many were skipped (0 when ``now`` is before the one after next)."""
        late = now - self.deadline()
        if late <= 0:
            return 0
        skipped = int(late // self.period)
        self.index += skipped
        return skipped

    def reanchor(self, origin: T, index: int | None = None) -> None:
        """Deadline ``index`` (default: the next) is due at ``origin`` and becomes the
        next; the later ones follow from it (the missed ones are dropped, not burst)."""
        if index is not None:
            self.index = index
        self.origin = origin
        self._base = self.index

    def fired(self, now: T, slack: T) -> T:
        """The next deadline's event ran at ``now``: the following deadline of the
        schedule if it is after ``now`` (by more than ``-slack``, against float drift)
        and at most a period away, else the schedule moves to one period after
        ``now`` (a loop that fell a period behind, or whose clock went back). Returns
        the new next deadline."""
        self.index = k = self.index + 1
        period = self.period
        d = self.origin + (k - self._base) * period  # deadline(), inline: the Brain's tick
        if d + slack > now and d - now <= period:
            return d
        self.origin = d = now + period  # reanchor(), inline
        self._base = k
        return d
