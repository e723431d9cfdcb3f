"""The help protocol (sans-IO): one off-path robot comes to a stretched link's midpoint.

Requester (an on-path robot whose link ``a-b`` to its predecessor or successor is
longer than ``help_fraction * r_max_m``):

1. sends a :class:`HelpRequest` to each free off-path one-hop neighbour;
2. collects :class:`HelpOffer` answers for ``help_offer_window_s``;
3. sends exactly one :class:`HelpAssign` to the closest offerer (ties by name), or,
   with no offer, tries again after ``help_retry_s``;
4. sends :class:`HelpRelease` once the helper is on the path, both links are shorter
   than ``help_release_fraction * r_max_m``, it left the path while the agent is still
   reachable (the path moved elsewhere), or after ``help_timeout_s``. An agent cut off
   from the chain keeps the help going: the helper is what will reconnect it.

Responder (an off-path robot): offers to one request at a time; accepts an assign
only for a request it offered to; then helps until released, until it is on the path
itself, or until ``help_timeout_s`` passes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from manetd.mission.messages import HelpAssign, HelpOffer, HelpRelease, HelpRequest, NodeId
from manetd.mission.params import BrainParams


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

    def start(self, now_s: float, a: NodeId, b: NodeId, midpoint: tuple[float, float],
              candidates: Sequence[NodeId]) -> list[tuple[NodeId, HelpRequest]]:
        """Ask ``candidates`` (free off-path neighbours) to help link ``a-b``; returns
        the requests to send, by destination. Does nothing while paused or busy."""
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
                          x_m=midpoint[0], y_m=midpoint[1], time_s=now_s)
        return [(c, req) for c in sorted(candidates)]

    def poll(self, now_s: float, midpoint: tuple[float, float] | None, helper_on_path: bool,
             still_stretched: bool, wanted: bool) -> tuple[NodeId, HelpAssign | HelpRelease] | None:
        """Advance in time; return the one message to send now, with its destination.

        ``midpoint`` is the current midpoint of the stretched link (m), None if unknown;
        ``helper_on_path`` whether the assigned helper's beacon says it is on the path;
        ``still_stretched`` whether a link is above the release threshold;
        ``wanted`` False once the requester has no more use for help (left the path).
        """
        p = self.params
        if self.state == "collecting":
            if not wanted:
                self._idle(now_s)
                return None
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
                helper_on_path or not still_stretched or not wanted
                or now_s - self.since_s > p.help_timeout_s):
            helper = self.helper
            self._idle(now_s)
            return helper, HelpRelease(sender=self.self_id, request_id=self.request_id, helper=helper)
        return None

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
                "requests_sent": self.requests_sent}


class HelpResponder:
    """The helper side of one node. Times in s, positions in m."""

    def __init__(self, self_id: NodeId, params: BrainParams) -> None:
        self.self_id = self_id
        self.params = params
        self.offered_to: tuple[NodeId, int] | None = None
        self.offered_s = 0.0
        self.assignment: HelpAssign | None = None
        self.assigned_s = 0.0
        self.ended: tuple[NodeId, int] | None = None
        """(requester, request_id) of the assignment that ended by itself last."""

    @property
    def helping(self) -> bool:
        return self.assignment is not None

    def on_request(self, msg: HelpRequest, now_s: float, own_xy: tuple[float, float],
                   free: bool) -> HelpOffer | None:
        """An offer to send back to ``msg.sender``, or None (busy, or not off-path)."""
        if not free or self.assignment is not None or msg.sender == self.self_id:
            return None
        if (self.offered_to is not None and self.offered_to[0] != msg.sender
                and now_s - self.offered_s <= 2.0 * self.params.help_offer_window_s):
            return None  # one pending offer at a time
        if not (math.isfinite(msg.x_m) and math.isfinite(msg.y_m)):
            return None
        self.offered_to = (msg.sender, msg.request_id)
        self.offered_s = now_s
        return HelpOffer(sender=self.self_id, requester=msg.sender, request_id=msg.request_id,
                         distance_m=math.hypot(msg.x_m - own_xy[0], msg.y_m - own_xy[1]))

    def on_assign(self, msg: HelpAssign, now_s: float, free: bool) -> str | None:
        """Take the assignment; return None if taken, else a drop reason."""
        if msg.helper != self.self_id:
            return "help_assign_not_for_us"
        if self.offered_to != (msg.sender, msg.request_id):
            return "help_assign_unoffered"
        if not free or self.assignment is not None:
            return "help_assign_busy"
        if not (math.isfinite(msg.x_m) and math.isfinite(msg.y_m)):
            return "help_assign_bad_point"
        self.assignment = msg
        self.assigned_s = now_s
        self.offered_to = None
        return None

    def on_release(self, msg: HelpRelease) -> str | None:
        """End the assignment it names; return None if it did, else a drop reason."""
        a = self.assignment
        if msg.helper == self.self_id and self.ended == (msg.sender, msg.request_id):
            self.ended = None
            return None  # it ended here already (timeout, or on the path)
        if a is None or msg.helper != self.self_id or msg.sender != a.sender \
                or msg.request_id != a.request_id:
            return "help_release_unknown"
        self.assignment = None
        return None

    def expire(self, now_s: float, on_path: bool) -> None:
        """End the assignment on timeout or once this node is on the path itself."""
        a = self.assignment
        if a is not None and (on_path or now_s - self.assigned_s > self.params.help_timeout_s):
            self.ended = (a.sender, a.request_id)
            self.assignment = None

    def snapshot(self) -> dict[str, object]:
        a = self.assignment
        return {"helping": None if a is None else {
            "requester": a.sender, "request_id": a.request_id, "a": a.a, "b": a.b,
            "x_m": a.x_m, "y_m": a.y_m}}
