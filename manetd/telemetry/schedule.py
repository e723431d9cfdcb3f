"""Fixed-rate send deadlines (sans-IO): packet k is due at ``start + k * period``.

Deadlines come from the start time and the packet index, never from the previous
send, so a late wake-up never shifts later deadlines (no drift). A sender that falls
behind by more than ``max_lag_ns`` (the host was suspended, the process stopped)
re-anchors the schedule at the current time instead of bursting out every missed
packet; such re-anchorings are counted in :attr:`RateSchedule.resyncs`.
"""

from __future__ import annotations

from manetd.fixedrate import FixedRate


class RateSchedule:
    """Deadlines (ns, on a monotonic clock) for a rate of ``1e9 / period_ns`` Hz from
    ``start_ns`` (a :class:`manetd.fixedrate.FixedRate` in ns), re-anchored when more
    than ``max_lag_ns`` behind."""

    __slots__ = ("_rate", "max_lag_ns", "resyncs")

    def __init__(self, period_ns: int, start_ns: int, max_lag_ns: int = 1_000_000_000) -> None:
        if period_ns <= 0:
            raise ValueError(f"period_ns {period_ns} must be > 0")
        if max_lag_ns < period_ns:
            raise ValueError(f"max_lag_ns {max_lag_ns} must be >= period_ns {period_ns}")
        self._rate = FixedRate(period_ns, start_ns)
        self.max_lag_ns = max_lag_ns
        self.resyncs = 0
        """Times the schedule was re-anchored at the current time."""

    @property
    def period_ns(self) -> int:
        return self._rate.period

    @classmethod
    def for_rate(cls, rate_hz: float, start_ns: int, max_lag_s: float = 1.0) -> RateSchedule:
        """A schedule at ``rate_hz`` (Hz) from ``start_ns``; lag limit ``max_lag_s`` (s)."""
        if not rate_hz > 0:
            raise ValueError(f"rate {rate_hz} Hz must be > 0")
        period = round(1e9 / rate_hz)
        return cls(period_ns=period, start_ns=start_ns,
                   max_lag_ns=max(period, round(max_lag_s * 1e9)))

    def deadline_ns(self, index: int) -> int:
        """When packet ``index`` (0-based) is due (ns)."""
        return self._rate.deadline(index)

    def wait_ns(self, index: int, now_ns: int) -> int:
        """How long (ns) to wait before sending packet ``index`` at ``now_ns``; 0 = send now.

        Re-anchors the schedule when packet ``index`` is overdue by more than
        ``max_lag_ns``.
        """
        due = self.deadline_ns(index)
        if now_ns - due > self.max_lag_ns:
            self._rate.reanchor(now_ns, index)
            self.resyncs += 1
            return 0
        return max(0, due - now_ns)
