"""The help protocol (sans-IO): one off-path robot comes to a stretched link's midpoint.

Requester (an on-path robot whose link ``a-b`` to its predecessor or successor is
longer than ``help_fraction * r_max_m``):

1. sends a :class:`HelpRequest` to each off-path one-hop neighbour (free ones, and
   helpers, which may switch to a link nearer the agent, see below);
2. collects :class:`HelpOffer` answers for ``help_offer_window_s``;
3. sends exactly one :class:`HelpAssign` to the closest offerer (ties by name), or,
   with no offer, tries again after ``help_retry_s``;
4. sends :class:`HelpRelease` once the helper is on the path, the link is shorter
   than ``help_release_fraction * r_max_m``, or after ``help_timeout_s``; leaving the
   path does not end it (an agent cut off from the chain is when help matters most).
5. forgets the assignment without a word when the helper says it ended it (a
   :class:`HelpRelease` from the helper), or when the helper still beacons as a free
   off-path robot ``help_confirm_s`` after the assign (the assign was lost).

Responder (an off-path robot): offers to one request at a time; accepts an assign only
for a request it offered to; then helps until released, until it is on the path itself,
or until ``help_timeout_s`` passes, and then tells the requester (:class:`HelpRelease`
with itself as sender and helper). A helper still answers requests for a link nearer
the agent than its own (``HelpRequest.links_to_agent``; the link to the agent first),
and on such an assign leaves its first requester, telling it. Help thus flows towards
the agent: the chain lags the agent, so the link to it is the one that breaks first,
and with hop-count routing a relay joins the path only when the link it stands in
breaks. A requester asks for its successor's link before its predecessor's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from manetd.mission.messages import HelpAssign, HelpOffer, HelpRelease, HelpRequest, NodeId
from manetd.mission.params import BrainParams
from manetd.mission.role import Role


class HelpRequester:
    """The requester side of one node. Times in s (receiver's clock), positions in m."""

    def __init__(self, self_id: NodeId, params: BrainParams) -> None:
        self.self_id = self_id
        self.params = params
        self.state: str = "idle"
        """``idle``, ``collecting`` or ``assigned``."""
        self.request_id = 0
        self.requests_sent = 0
        self.link: tuple[NodeId, NodeId] | None = None
        self.asked: frozenset[NodeId] = frozenset()
        self.offers: dict[NodeId, float] = {}
        self.helper: NodeId | None = None
        self.since_s = 0.0
        self.next_request_s = -math.inf
        self.unconfirmed = 0
        """Assignments dropped because the helper never took them up."""

    def on_offer(self, msg: HelpOffer) -> str | None:
        """Record an offer; return None if accepted, else a drop reason."""
        if msg.requester != self.self_id:
            return "help_offer_not_for_us"
        if self.state != "collecting" or msg.request_id != self.request_id:
            return "help_offer_stale"
        if msg.sender not in self.asked:
            return "help_offer_unasked"
        if not (math.isfinite(msg.distance_m) and msg.distance_m >= 0.0):
            return "help_offer_bad_distance"
        self.offers[msg.sender] = msg.distance_m
        return None

    def on_helper_release(self, msg: HelpRelease, now_s: float) -> str | None:
        """The helper ended the assignment; return None if it was ours, else a drop reason."""
        if (self.state != "assigned" or msg.sender != self.helper or msg.helper != self.helper
                or msg.request_id != self.request_id):
            return "help_release_unknown"
        self._idle(now_s)
        return None

    def start(self, now_s: float, a: NodeId, b: NodeId, midpoint: tuple[float, float],
              candidates: Sequence[NodeId], links_to_agent: int = 0) -> list[tuple[NodeId, HelpRequest]]:
        """Ask ``candidates`` (off-path neighbours) to help link ``a-b``, the
        ``links_to_agent``-th from the agent (0: unknown); returns the requests to send,
        by destination. Does nothing while paused or busy."""
        if self.state != "idle" or now_s < self.next_request_s:
            return []
        if not candidates:
            self.next_request_s = now_s + self.params.help_retry_s
            return []
        self.request_id += 1
        self.requests_sent += 1
        self.state = "collecting"
        self.link = (a, b)
        self.asked = frozenset(candidates)
        self.offers = {}
        self.since_s = now_s
        req = HelpRequest(sender=self.self_id, request_id=self.request_id, a=a, b=b,
                          x_m=midpoint[0], y_m=midpoint[1], time_s=now_s, links_to_agent=links_to_agent)
        return [(c, req) for c in sorted(candidates)]

    def poll(self, now_s: float, midpoint: tuple[float, float] | None, helper_role: Role | None,
             helper_on_path: bool, still_stretched: bool) -> tuple[NodeId, HelpAssign | HelpRelease] | None:
        """Advance in time; return the one message to send now, with its destination.

        ``midpoint`` is the current midpoint of the stretched link (m), None if unknown;
        ``helper_role``/``helper_on_path`` what the assigned helper's fresh beacon says
        (None: not heard); ``still_stretched`` whether a link is above the release
        threshold.
        """
        p = self.params
        if self.state == "collecting":
            if now_s - self.since_s < p.help_offer_window_s:
                return None
            if not self.offers or self.link is None or midpoint is None:
                self._idle(now_s)
                return None
            helper = min(self.offers, key=lambda n: (self.offers[n], n))
            self.state = "assigned"
            self.helper = helper
            self.since_s = now_s
            a, b = self.link
            return helper, HelpAssign(sender=self.self_id, request_id=self.request_id, helper=helper,
                                      a=a, b=b, x_m=midpoint[0], y_m=midpoint[1])
        if self.state == "assigned" and self.helper is not None and (
                helper_on_path or not still_stretched
                or now_s - self.since_s > p.help_timeout_s):
            helper = self.helper
            self._idle(now_s)
            return helper, HelpRelease(sender=self.self_id, request_id=self.request_id, helper=helper)
        if (self.state == "assigned" and helper_role is Role.OFF_PATH
                and now_s - self.since_s > p.help_confirm_s):
            self.unconfirmed += 1
            self._idle(now_s)  # the assign never took (lost, or it went elsewhere)
        return None

    def cancel(self, now_s: float) -> tuple[NodeId, HelpRelease] | None:
        """Drop a running request (this node became a helper itself); the release to
        send to an assigned helper, if any."""
        helper = self.helper if self.state == "assigned" else None
        self._idle(now_s)
        if helper is None:
            return None
        return helper, HelpRelease(sender=self.self_id, request_id=self.request_id, helper=helper)

    def _idle(self, now_s: float) -> None:
        self.state = "idle"
        self.helper = None
        self.link = None
        self.asked = frozenset()
        self.offers = {}
        self.next_request_s = now_s + self.params.help_retry_s

    def snapshot(self) -> dict[str, object]:
        return {"state": self.state, "request_id": self.request_id, "helper": self.helper,
                "link": list(self.link) if self.link else None, "offers": dict(self.offers),
                "requests_sent": self.requests_sent, "unconfirmed": self.unconfirmed}


def _rank(links_to_agent: int, a: NodeId, b: NodeId, agent_id: NodeId) -> int:
    """Urgency of a link: its place counted from the agent (1 = the link to the agent);
    unknown (0) counts as least urgent."""
    if agent_id in (a, b):
        return 1
    return links_to_agent if links_to_agent > 0 else 1 << 30


class HelpResponder:
    """The helper side of one node. Times in s, positions in m. ``agent_id`` names the
    agent (a link that reaches it is the most urgent, see the module docstring)."""

    def __init__(self, self_id: NodeId, agent_id: NodeId, params: BrainParams) -> None:
        self.self_id = self_id
        self.agent_id = agent_id
        self.params = params
        self.offered_to: tuple[NodeId, int] | None = None
        self.offered_rank = 0
        self.offered_s = -math.inf
        self.assignment: HelpAssign | None = None
        self.far_end: tuple[float, float] | None = None
        """Where the assigned link's far end ``b`` (m) was last seen, by this node or, at
        the assign, by the requester (see :meth:`on_assign`)."""
        self.assigned_rank = 0
        self.assigned_s = 0.0
        self.ended: tuple[NodeId, int] | None = None
        """(requester, request_id) of the assignment that ended here last."""

    @property
    def helping(self) -> bool:
        return self.assignment is not None

    def on_request(self, msg: HelpRequest, now_s: float, own_xy: tuple[float, float],
                   free: bool) -> HelpOffer | None:
        """An offer to send back to ``msg.sender``, or None (busy, or not off-path).

        ``free``: an off-path robot not helping anyone. A helper offers only for a link
        nearer the agent than its own.
        """
        if msg.sender == self.self_id or not (math.isfinite(msg.x_m) and math.isfinite(msg.y_m)):
            return None
        rank = _rank(msg.links_to_agent, msg.a, msg.b, self.agent_id)
        cur = self.assignment
        if cur is not None:
            if rank >= self.assigned_rank or msg.sender == cur.sender:
                return None
        elif not free:
            return None
        pending = (self.offered_to is not None and self.offered_to[0] != msg.sender
                   and now_s - self.offered_s <= 2.0 * self.params.help_offer_window_s)
        if pending and rank >= self.offered_rank:
            return None  # one pending offer at a time (a more urgent one may replace it)
        self.offered_to = (msg.sender, msg.request_id)
        self.offered_rank = rank
        self.offered_s = now_s
        return HelpOffer(sender=self.self_id, requester=msg.sender, request_id=msg.request_id,
                         distance_m=math.hypot(msg.x_m - own_xy[0], msg.y_m - own_xy[1]))

    def on_assign(self, msg: HelpAssign, now_s: float, free: bool,
                  requester_xy: tuple[float, float] | None = None,
                  ) -> tuple[str | None, tuple[NodeId, HelpRelease] | None]:
        """Take the assignment. ``requester_xy``: where this node last heard the requester
        (m); the far end is then estimated as the midpoint's mirror image of it.
        Returns (None if taken else a drop reason, the notice to send to a requester
        left for this one, if any)."""
        if msg.helper != self.self_id:
            return "help_assign_not_for_us", None
        if self.offered_to != (msg.sender, msg.request_id):
            return "help_assign_unoffered", None
        if not (math.isfinite(msg.x_m) and math.isfinite(msg.y_m)):
            return "help_assign_bad_point", None
        cur = self.assignment
        notice = None
        if cur is not None:
            if self.offered_rank >= self.assigned_rank:
                return "help_assign_busy", None
            notice = (cur.sender, HelpRelease(sender=self.self_id, request_id=cur.request_id,
                                              helper=self.self_id))
            self.ended = (cur.sender, cur.request_id)
        elif not free:
            return "help_assign_busy", None
        self.assignment = msg
        self.far_end = (None if requester_xy is None
                        else (2.0 * msg.x_m - requester_xy[0], 2.0 * msg.y_m - requester_xy[1]))
        self.assigned_rank = self.offered_rank
        self.assigned_s = now_s
        self.offered_to = None
        return None, notice

    def on_release(self, msg: HelpRelease) -> str | None:
        """End the assignment it names; return None if it did, else a drop reason."""
        a = self.assignment
        if msg.helper == self.self_id and self.ended == (msg.sender, msg.request_id):
            self.ended = None
            return None  # it ended here already (timeout, on the path, or left)
        if a is None or msg.helper != self.self_id or msg.sender != a.sender \
                or msg.request_id != a.request_id:
            return "help_release_unknown"
        self.assignment = None
        return None

    def expire(self, now_s: float, on_path: bool) -> tuple[NodeId, HelpRelease] | None:
        """End the assignment on timeout or once this node is on the path itself; return
        the notice for the requester, if it ended."""
        a = self.assignment
        if a is not None and (on_path or now_s - self.assigned_s > self.params.help_timeout_s):
            self.ended = (a.sender, a.request_id)
            self.assignment = None
            return a.sender, HelpRelease(sender=self.self_id, request_id=a.request_id, helper=self.self_id)
        return None

    def snapshot(self) -> dict[str, object]:
        a = self.assignment
        return {"helping": None if a is None else {
            "requester": a.sender, "request_id": a.request_id, "a": a.a, "b": a.b,
            "x_m": a.x_m, "y_m": a.y_m}}
