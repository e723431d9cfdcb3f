"""The Brain's receive path: every message a tick hears, checked, then handled.

Beacons (the bulk: a node in a packed team hears dozens a tick) take the one beacon
receive path of :func:`take_inbox`; path messages are forwarded towards the base
(:func:`on_path_msg`); help messages go to the help protocol
(:mod:`manetd.mission.help`). A message that is malformed, non-finite, out of range
or not for this node is dropped and counted in ``Brain.dropped``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from manetd.mission.messages import (
    Beacon,
    HelpAssign,
    HelpOffer,
    HelpRelease,
    HelpRequest,
    Message,
    NodeId,
    PathMsg,
    beacon_problem,
)
from manetd.mission.role import CUT_ROLES, Role

if TYPE_CHECKING:
    from manetd.mission.brain import Brain, Outgoing

_isfinite = math.isfinite
_refs = sys.getrefcount
_HANDLED = (Beacon, PathMsg, HelpRequest, HelpOffer, HelpAssign, HelpRelease)
_NOT_BEACONS = (PathMsg, HelpRequest, HelpOffer, HelpAssign, HelpRelease)
"""The messages :func:`receive` handles (beacons take the receive path of
:func:`take_inbox`)."""
_FLOAT_FIELDS: dict[type, tuple[str, ...]] = {
    cls: tuple(f.name for f in dataclasses.fields(cls) if f.type in ("float", float)) for cls in _HANDLED
}
"""Float fields of each message type (checked for finiteness on receipt)."""


_checked: dict[int, Beacon] = {}
"""Beacons of this tick that passed the checks of :func:`take_inbox` that do not
depend on the receiver (finite figures, :func:`beacon_problem`), by ``id``. Where one
process runs many Brains (the simulator hands every receiver of a broadcast the same
object) the first receiver checks a beacon for all: a frozen, slotted ``Beacon`` cannot
change once checked, and the entry keeps the object alive, so its ``id`` stays its own.
A daemon's one Brain gets a new object per beacon, held by nothing else: it neither
looks up nor keeps it (:data:`_OWN_REFS`)."""
_checked_at = [math.nan]
"""The tick (``now_s``, s) :data:`_checked` holds: a new tick starts it afresh."""
_OWN_REFS = 3
"""References to a beacon in the receive loop when no one else holds it (the inbox, the
loop, the count's own argument): a beacon held more widely (the simulator's other
receivers' inboxes) is looked up in and kept in :data:`_checked`; one that is not (a
daemon's, decoded for it alone) skips both, which would only cost it time."""


def _beacon_fault(b: Beacon, me: NodeId, limit_m: float) -> str:
    """Why the beacon receive path drops ``b`` (a drop counter's name)."""
    try:
        if b.sender == me:
            return "own_message"
        if not _finite_message(b, limit_m):
            return "non_finite"
        return "bad_link_report" if beacon_problem(b) is not None else "malformed"
    except (AttributeError, TypeError, ValueError, ArithmeticError):
        return "malformed"


def _finite_message(msg: Message, limit_m: float) -> bool:
    """True if every float field of ``msg`` is finite and positions are within
    ``limit_m`` (m) of the origin."""
    if isinstance(msg, Beacon):
        return (_isfinite(msg.time_s) and _isfinite(msg.heading_rad) and _isfinite(msg.vx_mps)
                and _isfinite(msg.vy_mps) and abs(msg.x_m) <= limit_m and abs(msg.y_m) <= limit_m)
    if isinstance(msg, PathMsg):
        return _isfinite(msg.time_s)
    cls = next(c for c in _HANDLED if isinstance(msg, c))  # a subclass is checked as its base
    for name in _FLOAT_FIELDS[cls]:
        v = getattr(msg, name)
        if not _isfinite(v) or (name in ("x_m", "y_m") and abs(v) > limit_m):
            return False
    return True


def take_inbox(brain: Brain, inbox: Sequence[Message], now_s: float, px: float, py: float,
               out: list[Outgoing]) -> None:
    """Handle the tick's messages in arrival order. Beacons take this one receive
    path: each is checked (another sender's, finite, within ``max_coordinate_m``,
    :func:`beacon_problem` None; else dropped and counted), then remembered: the
    table, the path node next to the base (``Brain.first_node``), when the agent last
    said it was cut off (``Brain.agent_cut_s``: its link is then weak whatever its
    length), and the link counters, in one call after the inbox (no message handler
    reads them)."""
    me = brain.node_id
    lim = brain.params.max_coordinate_m
    base_id = brain.base_id
    agent_id = brain.agent_id
    table = brain.table
    known = table.entries.get
    good: list[Beacon] = []
    checked = _checked
    if _checked_at[0] != now_s:
        checked.clear()
        _checked_at[0] = now_s
    seen = checked.get
    for msg in inbox:
        if type(msg) is not Beacon and not isinstance(msg, Beacon):
            if type(msg) is PathMsg and msg.sender != me and _isfinite(msg.time_s):
                on_path_msg(brain, msg, now_s, out)
            else:
                receive(brain, msg, now_s, px, py, out)
            continue
        try:  # one isfinite for four fields: NaN and inf survive the sum
            sender = msg.sender
            x = msg.x_m
            y = msg.y_m
            ok = sender != me and -lim <= x <= lim and -lim <= y <= lim
            if ok and (_refs(msg) <= _OWN_REFS or seen(id(msg)) is not msg):
                ok = (_isfinite(msg.time_s + msg.heading_rad + msg.vx_mps + msg.vy_mps)
                      and beacon_problem(msg) is None)
                if ok and _refs(msg) > _OWN_REFS and type(msg) is Beacon:  # a subclass may compute
                    checked[id(msg)] = msg
        except (AttributeError, TypeError, ValueError, ArithmeticError):
            ok = False
        if not ok:
            brain.drop(_beacon_fault(msg, me, lim))
            continue
        good.append(msg)
        e = known(sender)
        if e is not None:  # a known node's entry in place (a new one: the table adds it)
            e.beacon = msg
            e.rx_s = now_s
            e.xy = (x, y)
        else:
            table.add(msg, now_s)
        if msg.on_path and msg.predecessor == base_id and sender != base_id:
            brain.first_node = sender
        elif sender == brain.first_node:
            brain.first_node = None
        if sender == agent_id and msg.role in CUT_ROLES:
            brain.agent_cut_s = now_s
    if good:
        brain.links.on_beacons(good, now_s)


def receive(brain: Brain, msg: Message, now_s: float, px: float, py: float, out: list[Outgoing]) -> None:
    """Handle one message other than a beacon (the node at (px, py), m)."""
    try:
        if not isinstance(msg, _NOT_BEACONS):
            brain.drop("unknown_message")
            return
        if msg.sender == brain.node_id:
            brain.drop("own_message")
            return
        if not _finite_message(msg, brain.params.max_coordinate_m):
            brain.drop("non_finite")
            return
        if isinstance(msg, PathMsg):
            on_path_msg(brain, msg, now_s, out)
        elif brain.kind != "robot":
            brain.drop("help_not_a_robot")
        else:
            _on_help(brain, msg, now_s, px, py, out)
    except (AttributeError, TypeError, ValueError, ArithmeticError):
        brain.drop("malformed")


def _on_help(brain: Brain, msg: HelpRequest | HelpOffer | HelpAssign | HelpRelease, now_s: float,
             px: float, py: float, out: list[Outgoing]) -> None:
    """A help message at a robot: to its responder or its requester side."""
    if isinstance(msg, HelpRequest):
        offer = None
        if not brain.path.on_path(now_s):
            offer = brain.responder.on_request(msg, now_s, (px, py), free=brain.role is Role.OFF_PATH)
        if offer is None:
            brain.drop("help_request_declined")
        else:
            brain.send(out, msg.sender, offer)
    elif isinstance(msg, HelpOffer):
        _count(brain, brain.requester.on_offer(msg))
    elif isinstance(msg, HelpAssign):
        reason, notice = brain.responder.on_assign(
            msg, now_s, free=brain.role is Role.OFF_PATH and not brain.path.on_path(now_s),
            requester_xy=brain.table.last_position(msg.sender))
        _count(brain, reason)
        if notice is not None:
            brain.send(out, notice[0], notice[1])
    elif msg.helper == brain.node_id:
        _count(brain, brain.responder.on_release(msg))
    else:
        _count(brain, brain.requester.on_helper_release(msg, now_s))


def _count(brain: Brain, reason: str | None) -> None:
    if reason is not None:
        brain.drop(reason)


def on_path_msg(brain: Brain, msg: PathMsg, now_s: float, out: list[Outgoing]) -> None:
    """A path message: remembered (path membership), then forwarded to the first hop
    towards the base unless this node is the base (or the agent: dropped)."""
    if brain.kind == "agent":
        brain.drop("path_at_agent")
        return
    reason = brain.path.receive(msg, now_s)
    if reason is not None:
        brain.drop(reason)
        return
    if brain.kind == "base":
        return  # the path ends here
    hop = brain.hop_base
    if hop is None:
        brain.drop("path_no_route")
    elif hop == msg.sender or hop in msg.hops:
        brain.drop("path_route_loop")
    else:
        brain.send(out, hop, brain.path.forwarded(msg))
