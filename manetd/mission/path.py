"""Path membership, as in the seed paper (sans-IO).

The agent emits a :class:`PathMsg` every ``path_period_s`` to its first hop towards
the base. A robot that receives one is on the path: its successor is the sender,
its predecessor its own first hop towards the base, and it forwards the message to
that first hop (new ``sender``, same ``origin``/``seq``, itself appended to
``hops``). Without path messages for ``timeout_s`` (s) it leaves the path.
"""

from __future__ import annotations

from manetd.mission.messages import NodeId, PathMsg


class PathMembership:
    """One robot's view of the agent->base path.

    Parameters
    ----------
    self_id, agent_id:
        This node and the only accepted ``origin`` of path messages.
    timeout_s:
        Membership lapses this long (s) after the last accepted path message.
    max_hops:
        Path messages with this many hops or more are dropped.
    """

    __slots__ = ("agent_id", "last_hops", "last_rx_s", "last_seq", "max_hops", "self_id",
                 "successor", "timeout_s")

    def __init__(self, self_id: NodeId, agent_id: NodeId, timeout_s: float, max_hops: int) -> None:
        self.self_id = self_id
        self.agent_id = agent_id
        self.timeout_s = timeout_s
        self.max_hops = max_hops
        self.successor: NodeId | None = None
        self.last_rx_s: float | None = None
        self.last_seq: int | None = None
        self.last_hops: tuple[NodeId, ...] = ()

    def on_path(self, now_s: float) -> bool:
        """True while the last accepted path message is younger than the timeout."""
        return self.last_rx_s is not None and now_s - self.last_rx_s <= self.timeout_s

    def receive(self, msg: PathMsg, now_s: float) -> str | None:
        """Accept ``msg`` received at ``now_s`` (s); return None if accepted, else the
        reason it was dropped (a counter name)."""
        me = self.self_id
        if msg.origin != self.agent_id:
            return "path_bad_origin"
        if msg.sender == me or me in msg.hops:
            return "path_loop"
        if len(msg.hops) >= self.max_hops:
            return "path_too_long"
        if (self.last_seq is not None and msg.seq <= self.last_seq
                and self.on_path(now_s)):
            return "path_duplicate"
        self.successor = msg.sender
        self.last_rx_s = now_s
        self.last_seq = msg.seq
        self.last_hops = msg.hops
        return None

    def forwarded(self, msg: PathMsg) -> PathMsg:
        """The copy of accepted ``msg`` this node sends on towards the base."""
        # positional: a keyword call costs more, and this runs on every tick on the path
        return PathMsg(self.self_id, msg.origin, msg.seq, msg.time_s, (*msg.hops, self.self_id))

    def leave(self) -> None:
        """Forget the path (membership lapsed)."""
        self.successor = None
        self.last_rx_s = None
        self.last_hops = ()
