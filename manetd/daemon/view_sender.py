"""The daemon's part that sends the base its state for the live view.

Every ``view.period_s`` (s) after a control tick: pose, role, path, first hop
towards the base and the beacon-measured quality of each neighbour's link, as a
team-state datagram (:mod:`manetd.view.wire`) to the base's roster address at
``view.port``, from this node's roster address (the base checks the source). A
send the kernel refuses (no route yet) is counted, never waited for or raised.
"""

from __future__ import annotations

import logging
import math
import secrets
import socket
import time
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any

from manetd.daemon.config import DaemonConfig
from manetd.view.wire import MAX_NEIGHBOURS, TeamState, TeamStateCodec

log = logging.getLogger("manetd.view")


class TeamStateSender:
    """The ``view`` part of one daemon (see the module docstring)."""

    def __init__(self, cfg: DaemonConfig, team_key: bytes,
                 wall_ns: Callable[[], int] = time.time_ns) -> None:
        self.cfg = cfg
        self.codec = TeamStateCodec(team_key)
        self.session = secrets.randbits(63)
        self.seq = 0
        self._wall_ns = wall_ns
        self._sock: socket.socket | None = None
        self._dest = (cfg.team.roster[cfg.team.base], cfg.view.port)
        self._next_s = -math.inf
        self.sent = 0
        self.failed: Counter[str] = Counter()

    async def open(self) -> None:
        family = socket.AF_INET6 if ":" in self._dest[0] else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.bind((self.cfg.beacons.bind_address or self.cfg.own_address, 0))
        except OSError:
            sock.close()
            raise
        self._sock = sock

    async def run(self) -> None:
        return None

    async def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def snapshot(self) -> Mapping[str, Any]:
        return {"to": f"{self._dest[0]}:{self._dest[1]}", "sent": self.sent, "failed": dict(self.failed)}

    def sample(self, d: Any, now_s: float) -> None:
        """After a tick at loop time ``now_s`` (s): send when a period is due."""
        if self._sock is None or now_s < self._next_s:
            return
        self._next_s = now_s + self.cfg.view.period_s
        try:
            data = self.codec.encode(self._state(d))
        except Exception as exc:  # never stop the robot for its view
            self.failed[type(exc).__name__] += 1
            return
        try:
            self._sock.sendto(data, self._dest)
            self.sent += 1
            self.seq += 1
        except OSError as exc:
            self.failed[f"errno_{exc.errno}"] += 1

    def _state(self, d: Any) -> TeamState:
        out = d.last
        role = getattr(out.role, "name", None) if out is not None else None
        brain = d.parts.decider.snapshot()
        links = []
        for n in (brain.get("neighbours") or [])[:MAX_NEIGHBOURS]:
            q = n.get("quality")
            links.append((str(n.get("id")), float(q) if type(q) in (int, float) and math.isfinite(q)
                          else None))
        pose = d.pose
        return TeamState(
            node=self.cfg.node.id, kind=self.cfg.node.kind, session=self.session, seq=self.seq,
            send_ns=self._wall_ns(), x_m=pose.x_m, y_m=pose.y_m, theta_rad=pose.theta_rad,
            role=role.lower() if isinstance(role, str) else None,
            on_path=bool(out.on_path) if out is not None else False,
            predecessor=out.predecessor if out is not None else None,
            successor=out.successor if out is not None else None,
            hop_to_base=d.route_view.first_hop(self.cfg.team.base), links=tuple(links))
