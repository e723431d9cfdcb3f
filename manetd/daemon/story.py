"""What a running daemon tells its log: the mission's events, once per change, rate-limited.

:class:`Story` is fed, once per control tick, what the daemon already holds: the
Brain's outputs (role, path membership, predecessor and successor, the messages it
sends), the routing view, the laser's state and whether the wheels answer. It
compares them with the previous tick and logs each change at INFO (a part that stops
working at WARNING):

=============  ==============================================================
kind           logged when
=============  ==============================================================
``role``       the role changes (``role off_path -> on_path``)
``path``       it joins or leaves the agent's path, or its predecessor or
               successor changes while on it
``neighbours`` the routing table's one-hop neighbours change (``+r2 -r3``)
``routes``     the first hop towards the base or the agent changes, or the
               route goes or comes back
``help``       it asks for help (a new request), assigns a helper or ends help
``laser``      the laser's scans come in, go stale or stop
``drive``      the wheels answer, or stop answering
=============  ==============================================================

Rate limit (:class:`manetd.loglimit.LogLimiter`, the one of every rate-limited log
line): at most :attr:`~manetd.loglimit.LogLimits.burst` lines (5) of a kind per
:attr:`~manetd.loglimit.LogLimits.window_s` (10 s); the changes held back are counted, and once the
window allows again one line says how many there were and the latest (so the log
always ends on the state that holds). A role flapping every tick costs a handful
of lines per window, not one per tick.

Sans clock: every time (s) is the daemon's tick time, passed in; the Brain itself
logs nothing.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from manetd.loglimit import LogLimiter, LogLimits
from manetd.mission.messages import HelpAssign, HelpRelease, HelpRequest, NodeId
from manetd.mission.routeview import RouteView

KINDS = ("role", "path", "neighbours", "routes", "help", "laser", "drive")


@dataclass
class _Seen:
    """What the previous tick showed."""

    role: str | None = None
    on_path: bool = False
    pred: NodeId | None = None
    succ: NodeId | None = None
    neighbours: frozenset[NodeId] = frozenset()
    hops: dict[NodeId, NodeId | None] = field(default_factory=dict)
    laser: str | None = None
    drive: bool | None = None
    requests: set[tuple[NodeId, int]] = field(default_factory=set)


class Story:
    """Logs the changes of one node's state (see the module docstring)."""

    def __init__(self, node: NodeId, base: NodeId, agent: NodeId, logger: logging.Logger,
                 limits: LogLimits | None = None) -> None:
        self.node = node
        self.base = base
        self.agent = agent
        self.limiter = LogLimiter(logger, node, limits or LogLimits(), noun="change")
        self.limiter.lines.update(dict.fromkeys(KINDS, 0))
        self.limiter.held_back.update(dict.fromkeys(KINDS, 0))
        self.lines = self.limiter.lines
        """Lines logged by kind (summaries included)."""
        self.held_back = self.limiter.held_back
        """Changes not logged on their own line, by kind (counted in a summary)."""
        self._seen = _Seen()
        self._first = True

    # -- one tick ---------------------------------------------------------------------

    def observe(self, now_s: float, out: Any, routes: RouteView, laser: str | None = None,
                drive: bool | None = None) -> None:
        """The tick at ``now_s`` (s): ``out`` the Brain's outputs (``role``, ``on_path``,
        ``predecessor``, ``successor``, ``outbox``; None before the first step),
        ``routes`` the routing view, ``laser`` the laser's state (``fresh``, ``stale``,
        ``missing``; None without a laser), ``drive`` whether the wheels answer (None
        without wheels)."""
        s = self._seen
        if out is not None:
            self._role(now_s, getattr(out.role, "name", str(out.role)).lower())
            self._path(now_s, bool(out.on_path), out.predecessor, out.successor)
            self._help(now_s, (item.msg for item in out.outbox))
        self._neighbours(now_s, routes.neighbours)
        for dest in (self.base, self.agent):
            if dest != self.node:
                self._route(now_s, dest, routes.first_hop(dest))
        if laser is not None and laser != s.laser:
            if laser == "fresh":
                self.limiter.emit(now_s, "laser", logging.INFO, "laser: scans coming in")
            elif s.laser is not None or not self._first:
                self.limiter.emit(now_s, "laser", logging.WARNING, f"laser {laser}: no fresh scan")
            s.laser = laser
        if drive is not None and drive != s.drive:
            if drive:
                self.limiter.emit(now_s, "drive", logging.INFO,
                           "drive: wheels answering" + (" again" if s.drive is False else ""))
            else:
                self.limiter.emit(now_s, "drive", logging.WARNING, "drive: wheels not answering")
            s.drive = drive
        self._first = False
        self.limiter.release(now_s)

    def _role(self, now_s: float, role: str) -> None:
        s = self._seen
        if role != s.role:
            self.limiter.emit(now_s, "role", logging.INFO,
                       f"role {role}" if s.role is None else f"role {s.role} -> {role}")
            s.role = role

    def _path(self, now_s: float, on: bool, pred: NodeId | None, succ: NodeId | None) -> None:
        s = self._seen
        chain = f"{pred or '-'} < {self.node} < {succ or '-'}"
        if on and not s.on_path:
            self.limiter.emit(now_s, "path", logging.INFO, f"joined the path: {chain}")
        elif not on and s.on_path:
            self.limiter.emit(now_s, "path", logging.INFO, "left the path")
        elif on and (pred, succ) != (s.pred, s.succ):
            self.limiter.emit(now_s, "path", logging.INFO, f"path now {chain}")
        s.on_path, s.pred, s.succ = on, (pred if on else None), (succ if on else None)

    def _help(self, now_s: float, msgs: Iterable[Any]) -> None:
        s = self._seen
        for m in msgs:
            if isinstance(m, HelpRequest) and m.sender == self.node:
                key = (m.sender, m.request_id)
                if key not in s.requests:
                    s.requests = {key}  # one request is open at a time
                    self.limiter.emit(now_s, "help", logging.INFO,
                               f"asking for help with the link {m.a}-{m.b} (request {m.request_id})")
            elif isinstance(m, HelpAssign):
                self.limiter.emit(now_s, "help", logging.INFO,
                           f"assigned {m.helper} to the link {m.a}-{m.b} (request {m.request_id})")
            elif isinstance(m, HelpRelease):
                what = "stopped helping" if m.helper == self.node else f"released helper {m.helper}"
                self.limiter.emit(now_s, "help", logging.INFO, f"{what} (request {m.request_id})")

    def _neighbours(self, now_s: float, now: frozenset[NodeId]) -> None:
        s = self._seen
        if now != s.neighbours:
            gained = " ".join(f"+{n}" for n in sorted(now - s.neighbours))
            lost = " ".join(f"-{n}" for n in sorted(s.neighbours - now))
            listed = " ".join(sorted(now)) or "none"
            self.limiter.emit(now_s, "neighbours", logging.INFO,
                       f"neighbours {' '.join(x for x in (gained, lost) if x)} (now {listed})")
            s.neighbours = now

    def _route(self, now_s: float, dest: NodeId, hop: NodeId | None) -> None:
        s = self._seen
        if dest in s.hops and s.hops[dest] == hop:
            return
        if dest not in s.hops and hop is None:
            s.hops[dest] = None  # no route at the start: nothing changed yet
            return
        if hop is None:
            text = f"route to {dest} lost"
        else:
            text = f"route to {dest}: {'direct' if hop == dest else f'via {hop}'}"
            if s.hops.get(dest) is not None:
                was = s.hops[dest]
                text += f" (was {'direct' if was == dest else f'via {was}'})"
        self.limiter.emit(now_s, "routes", logging.INFO, text)
        s.hops[dest] = hop
