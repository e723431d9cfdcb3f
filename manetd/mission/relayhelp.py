"""An on-path relay's side of the help protocol: when to ask, for which link.

A relay asks for a helper (:class:`~manetd.mission.help.HelpRequester`) when its
successor's link is longer than ``help_fraction * r_max_m`` or measured weak, when
the agent lately said it was cut off or waits on this relay, or when its
predecessor's link is past the hold; then it moves the request on (the link's live
midpoint, the helper's state) until the link no longer needs help
(:func:`poll_help`, once a tick).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from manetd.mission.messages import NodeId
from manetd.mission.role import ASKABLE_ROLES, Role

if TYPE_CHECKING:
    from manetd.mission.brain import Brain, Outgoing

XY = tuple[float, float]


def poll_help(b: Brain, now_s: float, px: float, py: float, pp: XY | None, sp: XY | None,
              out: list[Outgoing], on_path: bool) -> None:
    """Run the requester side: start a request on a stretched link, assign, release.

    ``pp``/``sp``: predecessor's and successor's positions (m) while on the path. Off
    the path a running request goes on: a robot is off the path mostly because the
    agent is cut off, and then the helper is what will reconnect it.
    """
    p = b.params
    lv = b.lv
    me = (px, py)
    dp = lv.length(me, pp) if pp is not None else 0.0
    ds = lv.length(me, sp) if sp is not None else 0.0
    longest = max(dp, ds)
    limit = p.help_fraction * p.r_max_m
    # a link to the agent that broke lately (the agent said it was cut off) asks for
    # help at any length: walls, not distance, may be what breaks it; so does a
    # link measured weak
    qs = lv.quality(b.successor, now_s) if sp is not None else None
    qp = lv.quality(b.predecessor, now_s) if pp is not None else None
    # the predecessor's link asks only beyond the hold distance, which relays keep
    # (hold_task), or, once measured, only below the quality hold: a helper waiting
    # at a link that is still good would never be routed through, and it is then
    # not free for the agent's link, the one that grows
    pred_weak = dp > p.hold_fraction * p.r_max_m if qp is None else qp < p.lq_hold
    # an agent waiting on this node asks for its link, unless that link measures
    # good and the predecessor's weak: the agent then waits on the weak link up
    # its path (Beacon.route_lq), and a helper belongs there
    weak = ((b.successor == b.agent_id and sp is not None
             and now_s - b.agent_cut_s <= p.weak_link_memory_s)
            or (qs is not None and qs < p.lq_help)
            or (_agent_waits_on_me(b, now_s) and (qs is None or not pred_weak)))
    req = b.requester
    if on_path and req.state == "idle" and (ds > limit or weak or pred_weak):
        # the successor's link first: it is nearer the agent
        rank = len(b.path.last_hops)
        if ds > limit or weak:
            _ask(b, now_s, me, b.successor, sp, rank, out)
        else:
            _ask(b, now_s, me, b.predecessor, pp, rank + 1, out)
        return
    if req.state != "idle":
        _poll_request(b, now_s, me, on_path, longest, weak, out)


def _ask(b: Brain, now_s: float, me: XY, other: NodeId | None, op: XY | None, rank: int,
         out: list[Outgoing]) -> None:
    """Start a help request for the link from ``me`` to ``other`` at ``op`` (m),
    ``rank`` hops from the agent, to the fresh free or helping neighbours."""
    if other is None or op is None:
        return
    nid = b.node_id
    cands = [e.beacon.sender for e in b.table.fresh_entries(now_s)
             if e.beacon.role in ASKABLE_ROLES and e.beacon.sender not in
             (nid, b.base_id, b.agent_id)]
    mid = b.prior.relay_point(me, op)
    for dest, msg in b.requester.start(now_s, nid, other, mid, cands, rank):
        b.send(out, dest, msg)


def _poll_request(b: Brain, now_s: float, me: XY, on_path: bool, longest: float, weak: bool,
                  out: list[Outgoing]) -> None:
    """Move a running request on: the link's live midpoint, its helper's state, and
    whether the link (``longest``, m; ``weak``) still needs help."""
    p = b.params
    req = b.requester
    cur_mid: XY | None = None
    if req.link is not None:
        far = b.table.last_position(req.link[1])
        if far is not None:
            cur_mid = b.prior.relay_point(me, far)
            if not on_path:
                longest = b.lv.length(me, far)
        q = b.lv.quality(req.link[1], now_s)
        if q is not None and q < p.lq_release:
            weak = True  # not released before the link is measured good again
    helper_b = b.table.fresh(req.helper, now_s)
    helper_on_path = helper_b is not None and helper_b.on_path
    res = req.poll(now_s, cur_mid, None if helper_b is None else helper_b.role, helper_on_path,
                   weak or longest > p.help_release_fraction * p.r_max_m)
    if res is not None:
        b.send(out, res[0], res[1])


def _agent_waits_on_me(b: Brain, now_s: float) -> bool:
    """The agent is this node's successor and beacons that it waits: it judged
    their link stretched (a little farther on its way, through the map's walls),
    so the link asks for help whatever this end measures of it."""
    if not b.aware or b.successor != b.agent_id:
        return False
    c = b.table.fresh(b.agent_id, now_s)
    return c is not None and c.role is Role.AGENT_WAITING
