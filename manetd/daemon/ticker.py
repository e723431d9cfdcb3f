"""Fixed-rate loop on deadlines from the event loop's clock: no drift, overruns counted.

A :class:`Ticker` wakes at ``t0 + k * period_s`` (``t0`` = the loop time at
:meth:`Ticker.start`; the schedule is :class:`manetd.fixedrate.FixedRate`), so a
late wake-up never shifts later deadlines. When a tick's work runs past the next
deadline, that is an overrun; deadlines it ran past beyond that are skipped (no
burst of catch-up ticks) and counted.

:class:`PeriodStats` keeps the lateness of the most recent wake-ups (the *period
error*: wake time minus deadline, s) in a fixed-size ring and reports p50/p99, the
measured rate and the overrun count. Time is always passed in: the statistics are
sans-IO; only :meth:`Ticker.wait` touches the loop.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from manetd.fixedrate import FixedRate
from manetd.geometry import FloatArray


@dataclass(frozen=True, slots=True)
class LoopStats:
    """A fixed-rate loop's statistics at one instant.

    ``rate_hz``: ticks per second over the window; ``period_error_p50_s`` /
    ``period_error_p99_s`` / ``period_error_max_s``: lateness of the wake-up after
    its deadline (s) over the last ``window`` ticks; ``overruns``: ticks whose
    deadline had passed before the previous tick's work ended; ``skipped``:
    deadlines dropped because a tick ran past more than one; ``ticks``: ticks run.
    """

    period_s: float
    ticks: int
    overruns: int
    skipped: int
    rate_hz: float
    period_error_p50_s: float
    period_error_p99_s: float
    period_error_max_s: float
    window: int

    def as_dict(self) -> dict[str, float | int]:
        """JSON-ready form (s, Hz)."""
        return {
            "period_s": self.period_s,
            "ticks": self.ticks,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "rate_hz": round(self.rate_hz, 3),
            "period_error_p50_s": self.period_error_p50_s,
            "period_error_p99_s": self.period_error_p99_s,
            "period_error_max_s": self.period_error_max_s,
            "window": self.window,
        }


def percentiles(values: FloatArray, qs: tuple[float, ...]) -> list[float]:
    """``np.percentile(values, qs)`` (its default, linear interpolation; the same
    figures) without it: its ``np.unique`` imports ``numpy.ma`` on the first call,
    1.1 MB of a daemon's memory when a status request first asks for the loop's
    statistics."""
    s = np.sort(values)
    out = []
    for q in qs:
        x = (len(s) - 1) * (q / 100.0)
        lo = int(x)
        hi = min(lo + 1, len(s) - 1)
        t, a, b = x - lo, float(s[lo]), float(s[hi])
        out.append(b - (b - a) * (1.0 - t) if t >= 0.5 else a + (b - a) * t)  # numpy's _lerp
    return out


class PeriodStats:
    """Ring of the last ``window`` wake-up latenesses (s) and tick times (s)."""

    __slots__ = ("_errors", "_n", "_times", "overruns", "period_s", "skipped", "ticks", "window")

    def __init__(self, period_s: float, window: int = 1024) -> None:
        if window < 2:
            raise ValueError("window must be >= 2")
        self.period_s = period_s
        self.window = window
        self._errors = np.zeros(window, dtype=np.float64)
        self._times = np.zeros(window, dtype=np.float64)
        self._n = 0
        self.ticks = 0
        self.overruns = 0
        self.skipped = 0

    def record(self, deadline_s: float, woke_s: float) -> None:
        """One tick: it was due at ``deadline_s`` and woke at ``woke_s`` (loop clock, s)."""
        i = self.ticks % self.window
        self._errors[i] = max(0.0, woke_s - deadline_s)
        self._times[i] = woke_s
        self.ticks += 1
        self._n = min(self._n + 1, self.window)

    def errors_s(self) -> FloatArray:
        """The latenesses (s) currently in the window, oldest first."""
        n = self._n
        if n < self.window:
            return self._errors[:n].copy()
        i = self.ticks % self.window
        return np.concatenate((self._errors[i:], self._errors[:i]))

    def snapshot(self) -> LoopStats:
        """Statistics over the window (zeros before the first tick)."""
        n = self._n
        if n == 0:
            return LoopStats(self.period_s, 0, self.overruns, self.skipped, 0.0, 0.0, 0.0, 0.0, self.window)
        errs = self._errors[:n]
        p50, p99 = percentiles(errs, (50.0, 99.0))
        times = self._times[:n]
        span = float(times.max() - times.min())
        rate = (n - 1) / span if n > 1 and span > 0.0 else 0.0
        return LoopStats(self.period_s, self.ticks, self.overruns, self.skipped, rate, p50, p99,
                         float(errs.max()), self.window)


class Ticker:
    """Deadline scheduler for one fixed-rate loop.

    Usage::

        ticker = Ticker(0.05, loop.time)
        ticker.start()
        while True:
            now = await ticker.wait()   # loop time (s) at wake-up
            ...work...

    ``clock`` is the loop's clock (``loop.time``); ``period_s`` the period (s).
    """

    __slots__ = ("_clock", "_rate", "finish_s", "period_s", "stats")

    def __init__(self, period_s: float, clock: Callable[[], float], window: int = 1024,
                 finish_s: float = 0.0) -> None:
        if not (period_s > 0.0 and math.isfinite(period_s)):
            raise ValueError(f"period_s must be a positive finite number, got {period_s!r}")
        if not 0.0 <= finish_s < period_s:
            raise ValueError(f"finish_s must be in [0, period_s), got {finish_s!r}")
        self.period_s = period_s
        self.finish_s = finish_s
        self._clock = clock
        self._rate = FixedRate(period_s, 0.0)
        self.stats = PeriodStats(period_s, window)

    def start(self, t0_s: float | None = None) -> None:
        """Set the schedule's origin (default: now); the first tick is due at ``t0_s``."""
        self._rate = FixedRate(self.period_s, self._clock() if t0_s is None else t0_s)

    @property
    def origin_s(self) -> float:
        """Loop time (s) of the schedule's first deadline."""
        return self._rate.origin

    def advance(self, now_s: float) -> tuple[float, int]:
        """Pick the deadline to wait for at ``now_s`` (s).

        Normally the next deadline. When the previous tick's work ran past it, that
        is an overrun; when it ran past later deadlines too, those are skipped (the
        tick runs at once, due at the latest deadline already past, and the schedule
        keeps its origin: no drift). Returns ``(deadline_s, skipped)``.
        """
        deadline = self._rate.deadline()
        skipped = 0
        if now_s > deadline and self.stats.ticks > 0:
            self.stats.overruns += 1
            skipped = self._rate.skip_late(now_s)
            if skipped:
                deadline = self._rate.deadline()
                self.stats.skipped += skipped
        return deadline, skipped

    def record(self, deadline_s: float, woke_s: float) -> None:
        """The tick due at ``deadline_s`` woke at ``woke_s`` (loop time, s): its
        lateness goes into :attr:`stats`, the next deadline is the one after."""
        self.stats.record(deadline_s, woke_s)
        self._rate.next_after()

    async def wait(self) -> float:
        """Sleep until the next deadline; record the lateness; return the loop time (s).

        With ``finish_s`` > 0 the loop sleeps until ``finish_s`` (s) before the
        deadline and the last stretch is a plain ``time.sleep`` (nanosleep, tens of
        microseconds late) instead of the selector's timeout, which is rounded up to
        whole milliseconds: a short, bounded block of the loop when it is due to run
        the tick anyway.
        """
        deadline, _ = self.advance(self._clock())
        delay = deadline - self._clock() - self.finish_s
        if delay > 0.0:
            await asyncio.sleep(delay)
        if self.finish_s > 0.0:
            rest = deadline - self._clock()
            if 0.0 < rest <= self.finish_s:
                time.sleep(rest)
        now = self._clock()
        self.record(deadline, now)
        return now
