"""Rate-limited log lines: at most a few of a kind per window, the rest counted.

:class:`LogLimiter` writes ``NAME: text`` lines to a logger, each under a *kind*
(``role``, ``watchdog``, ...). At most :attr:`LogLimits.burst` lines of a kind go
out per :attr:`LogLimits.window_s`; the ones held back are counted, and once the
window has room again :meth:`LogLimiter.release` writes one line with the latest of
them and how many there were (at the highest level among them), so the log always
ends on what holds now. Something that repeats every tick costs a handful of lines
per window, not one per tick.

Sans clock: every time (s) is the caller's, passed in (a tick time, a monotonic
reading); the limiter is not thread-safe (one caller, or the caller's lock).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class LogLimits:
    """At most ``burst`` lines of one kind per ``window_s`` (s)."""

    burst: int = 5
    window_s: float = 10.0


@dataclass
class _Held:
    count: int = 0
    level: int = logging.INFO
    latest: str = ""


class LogLimiter:
    """Lines of ``name`` on ``log`` under ``limits`` (see the module docstring);
    ``noun`` is what a summary counts (``change``: "3 changes of role held back")."""

    def __init__(self, log: logging.Logger, name: str, limits: LogLimits = LogLimits(),
                 noun: str = "line") -> None:
        self.log = log
        self.name = name
        self.limits = limits
        self.noun = noun
        self.lines: dict[str, int] = {}
        """Lines written by kind (summaries included)."""
        self.held_back: dict[str, int] = {}
        """Lines not written on their own, by kind (counted in a summary)."""
        self._sent: dict[str, deque[float]] = {}
        self._held: dict[str, _Held] = {}

    def _room(self, now_s: float, kind: str) -> bool:
        sent = self._sent.setdefault(kind, deque())
        while sent and now_s - sent[0] >= self.limits.window_s:
            sent.popleft()
        return len(sent) < self.limits.burst

    def emit(self, now_s: float, kind: str, level: int, text: str) -> None:
        """Write ``text`` at ``level`` now (s), or hold it back when ``kind`` has had
        its lines of the window (or lines of it are held back already)."""
        held = self._held.setdefault(kind, _Held())
        if held.count == 0 and self._room(now_s, kind):
            self._write(now_s, kind, level, text)
            return
        held.count += 1
        held.level = max(held.level, level)
        held.latest = text
        self.held_back[kind] = self.held_back.get(kind, 0) + 1

    def release(self, now_s: float) -> None:
        """Summarise the lines held back of every kind whose window has room again."""
        for kind, held in self._held.items():
            if held.count and self._room(now_s, kind):
                many = self.noun if held.count == 1 else f"{self.noun}s"
                self._write(now_s, kind, held.level,
                            f"{held.latest} ({held.count} {many} of {kind} held back by the "
                            "rate limit, this the latest)")
                self._held[kind] = _Held()

    def _write(self, now_s: float, kind: str, level: int, text: str) -> None:
        self._sent.setdefault(kind, deque()).append(now_s)
        self.lines[kind] = self.lines.get(kind, 0) + 1
        self.log.log(level, "%s: %s", self.name, text)
