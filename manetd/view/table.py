"""The base's table of the team: each node's latest accepted state (sans-IO).

A verified datagram (:mod:`manetd.view.wire`) is accepted when it comes from the
roster address of the node it names (``wrong_source`` otherwise; ``unknown_node``
for a name not in the roster) and is news: in the node's current session a higher
``seq``; a new session only with a later send time than the last accepted (a
daemon restart; a recorded datagram of an older session is ``replay``, as is a
copy or an older one of the current session). Every refusal is counted by reason.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from manetd.view.wire import TeamState


@dataclass(frozen=True)
class Entry:
    state: TeamState
    rx_s: float
    """Receiver's clock when accepted (s)."""


class TeamTable:
    """Latest state per node of ``roster`` (node -> canonical mesh address)."""

    def __init__(self, roster: Mapping[str, str]) -> None:
        self.roster = dict(roster)
        self.entries: dict[str, Entry] = {}
        self.refused: Counter[str] = Counter()
        self.accepted = 0

    def offer(self, s: TeamState, src_address: str, now_s: float) -> bool:
        """Take ``s`` received from ``src_address`` at ``now_s`` (s) if it is news."""
        addr = self.roster.get(s.node)
        if addr is None:
            self.refused["unknown_node"] += 1
            return False
        if addr != src_address:
            self.refused["wrong_source"] += 1
            return False
        old = self.entries.get(s.node)
        if old is not None:
            o = old.state
            news = s.seq > o.seq if s.session == o.session else s.send_ns > o.send_ns
            if not news:
                self.refused["replay"] += 1
                return False
        self.entries[s.node] = Entry(s, now_s)
        self.accepted += 1
        return True

    def view(self, now_s: float) -> dict[str, Any]:
        """JSON-ready: every node's latest state with its age (s)."""
        return {"nodes": {n: {**e.state.as_dict(), "age_s": round(now_s - e.rx_s, 3)}
                          for n, e in sorted(self.entries.items())},
                "accepted": self.accepted, "refused": dict(self.refused)}
