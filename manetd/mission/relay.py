"""A support robot's behaviour: relay on the path, helper, or off the path.

- on the path (it forwards path messages): equal distance from predecessor and
  successor (priority 1, off the middle towards the weaker measured link:
  :meth:`RelayBehaviour.balance`) and on the line between them (priority 2), never
  farther than the hold from its predecessor (:meth:`RelayBehaviour.hold_task`),
  asking for help when a link is stretched (:mod:`manetd.mission.relayhelp`);
- lost predecessor: to its last known position;
- helper: to the stretched link's midpoint (or a corner that sees both ends);
- off the path: one of the two policies of :data:`manetd.mission.params.OffPathPolicy`.

With a known map a relay also holds still rather than step out of its neighbours'
sight round a corner (:meth:`RelayBehaviour.leaves_sight`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from manetd.control.tasks import Task, distance_task, equal_distance_task, goal_task, line_task
from manetd.mission.linkprior import share_point
from manetd.mission.messages import HelpAssign, NodeId
from manetd.mission.relayhelp import poll_help
from manetd.mission.role import CUT_ROLES, Role

if TYPE_CHECKING:
    from manetd.mission.brain import Brain, Outgoing

_hypot = math.hypot
_MIN_SEPARATION_M = 0.05
"""Two reference points closer than this (m) define no bisector."""

XY = tuple[float, float]


class RelayBehaviour:
    """A support robot's decisions and relay-only state; ``brain``: the shared state
    (role, predecessor, successor, target, tables, help protocol) it reads and sets."""

    def __init__(self, brain: Brain) -> None:
        self.brain = brain
        self._last_pred: NodeId | None = None
        self._lost_target: XY | None = None
        self._lost = False
        self._lost_since_s = 0.0

    def step(self, now_s: float, px: float, py: float, tasks: list[Task], out: list[Outgoing]) -> None:
        """Decide the robot's tick at (px, py) (m): role, predecessor, successor,
        target, tasks, help messages."""
        b = self.brain
        p = b.params
        path = b.path
        rx = path.last_rx_s
        on_path = rx is not None and now_s - rx <= p.path_timeout_s
        if not on_path and path.successor is not None:
            path.leave()
        if b.responder.assignment is not None:
            notice = b.responder.expire(now_s, on_path)
            if notice is not None:
                b.send(out, notice[0], notice[1])
        if (on_path or self._lost) and self._lost_step(now_s, px, py, on_path, tasks, out):
            return
        if on_path:
            self._on_path(now_s, px, py, tasks, out)
            return
        b.predecessor = None
        b.successor = None
        poll_help(b, now_s, px, py, None, None, out, on_path=False)
        a = b.responder.assignment
        if a is not None:
            self._help(now_s, px, py, a, tasks, out)
            return
        b.role = Role.OFF_PATH
        self.off_path(now_s, px, py, tasks)

    def _lost_step(self, now_s: float, px: float, py: float, on_path: bool, tasks: list[Task],
                   out: list[Outgoing]) -> bool:
        """Track the predecessor; True if it vanished and the robot goes to its last
        known position (role ``LOST_PREDECESSOR``, the tick decided)."""
        b = self.brain
        p = b.params
        table = b.table
        hop = b.hop_base
        pred_ok = hop is not None and table.fresh(hop, now_s) is not None
        if pred_ok:
            self._last_pred = hop
            self._lost = False
            self._lost_target = None
        elif not self._lost:
            self._lost = True
            self._lost_since_s = now_s
            vanished = hop if table.last_position(hop) is not None else self._last_pred
            self._last_pred = vanished
            self._lost_target = table.last_position(vanished)
        if not self._lost:
            return False
        goal = self._lost_target
        arrived = goal is None or _hypot(goal[0] - px, goal[1] - py) <= p.waypoint_tolerance_m
        gave_up = now_s - self._lost_since_s > p.lost_timeout_s
        if (arrived or gave_up) and not on_path:
            self._lost = False
            self._lost_target = None
            return False
        b.role = Role.LOST_PREDECESSOR
        b.predecessor = self._last_pred
        b.successor = b.path.successor
        b.target = goal
        if goal is not None:
            way = b.prior.via((px, py), goal)
            tasks.append(goal_task(px, py, way[0], way[1], p.goal_gain_per_s))
        poll_help(b, now_s, px, py, None, None, out, on_path=False)
        return True

    def _on_path(self, now_s: float, px: float, py: float, tasks: list[Task], out: list[Outgoing]) -> None:
        """On the path: between predecessor and successor, within the hold."""
        b = self.brain
        table = b.table
        b.role = Role.ON_PATH
        pred = b.hop_base
        succ = b.path.successor
        b.predecessor = pred
        b.successor = succ
        pp = table.last_position(pred)
        sp = table.last_position(succ)
        if pp is not None and sp is not None:
            self.hold_task(px, py, pp, tasks, pred, now_s, b.lv.quality(succ, now_s))
            self.bisector_tasks(px, py, pp, sp, tasks, self.balance(pred, succ, now_s))
        else:
            b.target = None
        poll_help(b, now_s, px, py, pp, sp, out, on_path=True)

    def _help(self, now_s: float, px: float, py: float, a: HelpAssign, tasks: list[Task],
              out: list[Outgoing]) -> None:
        """A helper of link ``a``: to its live midpoint (or a corner seeing both ends)."""
        b = self.brain
        table = b.table
        b.role = Role.HELPER
        if b.requester.state != "idle":  # a helper is not a relay: its own request ends
            notice = b.requester.cancel(now_s)
            if notice is not None:
                b.send(out, notice[0], notice[1])
        # the live midpoint of the link; an end out of earshot (often a cut-off
        # agent) is taken where it was last seen, here or by the requester
        ap = table.last_position(a.a)
        bp = b.responder.far_end
        age = table.age_s(a.b, now_s)
        if bp is None or (age is not None and age < now_s - b.responder.assigned_s):
            bp = table.last_position(a.b)  # heard here since the assign: newer
        cur = self.agent_link(now_s) if b.agent_id in (a.a, a.b) else None
        if cur is not None:
            # the agent's link as it is now: since the request a relay may have
            # joined it, and a helper left at the old midpoint would offer the
            # routing daemon a route as short as the new one but at its range limit
            ap, bp = cur
        # the midpoint, or a corner that sees both ends
        goal = b.prior.relay_point(ap, bp) if ap is not None and bp is not None else (a.x_m, a.y_m)
        b.target = goal
        way = b.prior.via((px, py), goal)
        tasks.append(goal_task(px, py, way[0], way[1], b.params.goal_gain_per_s))

    def hold_task(self, px: float, py: float, pred: XY, tasks: list[Task], pred_id: NodeId | None = None,
                  now_s: float = 0.0, succ_q: float | None = None) -> None:
        """Farther than the hold (:meth:`BrainParams.hold_m` of the link's measured
        quality) from the predecessor at ``pred`` (m)
        (effective distance: through the map's walls), or on a link to it
        (``pred_id``) measured below ``lq_hold``: back towards it, above everything
        else but avoidance. A relay that follows the agent would otherwise stretch its
        own link to the predecessor, and the chain would break where no helper waits.

        The task is the distance task ``sigma = |p - p_pred|``, ``J = r_hat^T``, with the
        desired distance the Euclidean length whose effective distance is the hold
        (``hold * d / d_eff``), or, on a weak measured link, 1 m closer than now
        (``quality hold``: it pulls the relay in until the link is measured good). Not
        when the successor's link (``succ_q``) measures no better: closing up would
        weaken the weaker link, and :meth:`balance` places the relay between them."""
        b = self.brain
        p = b.params
        q = b.lv.quality(pred_id, now_s)
        hold = p.hold_m(q)
        d = _hypot(px - pred[0], py - pred[1])
        de = b.lv.length((px, py), pred)
        at_hold = hold * d / max(de, 1e-9)  # the Euclidean length whose d_eff is the hold
        want, name = (at_hold, "hold") if de > hold else (math.inf, "")
        if q is not None and q < p.lq_hold and (succ_q is None or succ_q > q):
            closer = max(d - 1.0, 0.5 * at_hold)
            if closer < want:
                want, name = closer, "quality_hold"
        if want < d:
            tasks.append(distance_task(px, py, pred[0], pred[1], want, p.goal_gain_per_s, name=name))

    def balance(self, pred: NodeId | None, succ: NodeId | None, now_s: float) -> float:
        """Where between its predecessor (0) and successor (1) an on-path relay stands:
        1/2, or, with both links measured, off the middle towards the weaker link's end
        by ``relay_balance_gain`` per unit of quality difference (at most
        ``relay_balance_max``). Shadowing makes two links of the same length measure
        differently; the shorter one gets the better of the two."""
        b = self.brain
        p = b.params
        qp = b.lv.quality(pred, now_s)
        qs = b.lv.quality(succ, now_s)
        if qp is None or qs is None or p.relay_balance_gain == 0.0:
            return 0.5
        shift = max(-p.relay_balance_max, min(p.relay_balance_max, p.relay_balance_gain * (qp - qs)))
        return 0.5 + round(shift * 20.0) / 20.0  # in steps of 0.05: noise does not make it wander

    def bisector_tasks(self, px: float, py: float, p1: XY, p2: XY, tasks: list[Task],
                       share: float = 0.5) -> None:
        """Equal distance from ``p1`` and ``p2`` (priority 1), on their line (priority 2);
        when the known map makes the midpoint a poor relay (a wall between it and an
        end, or a line of sight grazing a corner), to the point of their bisector or the
        corner point :meth:`LinkPrior.relay_point` gives instead (the ``los_point`` goal
        task, ``J = I``). With ``share`` other than 1/2 (:meth:`balance`), the line
        perpendicular to p1-p2 at that share of the way from ``p1`` replaces the
        bisector, in both cases."""
        b = self.brain
        p = b.params
        if _hypot(p1[0] - p2[0], p1[1] - p2[1]) < _MIN_SEPARATION_M:
            share = 0.5
        mid = share_point(p1, p2, share)
        spot = b.prior.relay_point(p1, p2, share)
        b.target = spot
        if spot != mid:
            way = b.prior.via((px, py), spot)
            tasks.append(goal_task(px, py, way[0], way[1], p.goal_gain_per_s, "los_point"))
            return
        if _hypot(p1[0] - p2[0], p1[1] - p2[1]) < _MIN_SEPARATION_M:
            tasks.append(goal_task(px, py, mid[0], mid[1], p.goal_gain_per_s))
            return
        tasks.append(equal_distance_task(px, py, p1[0], p1[1], p2[0], p2[1], p.equal_distance_gain_per_s,
                                         share=share))
        tasks.append(line_task(px, py, p1[0], p1[1], p2[0], p2[1], p.line_gain_per_s))

    def off_path(self, now_s: float, px: float, py: float, tasks: list[Task]) -> None:
        """Stay connected and ready.

        With a route to the agent: equal distance from the policy's two references
        (``agent_link``: the agent and its predecessor while the agent is heard).
        Without one (the agent is cut off), or with the references unknown or the same
        node: hold position while there is a route to the base; without that either,
        back within ``help_fraction * r_max_m`` of the last first hop towards the base.
        The chain thus stays where the agent left it, which is where a cut-off agent
        comes back to.
        """
        b = self.brain
        p = b.params
        table = b.table
        hop_base = b.hop_base
        if hop_base is not None:
            self._last_pred = hop_base
        if b.hop_agent is not None and not self.agent_cut_off(now_s):
            ra: NodeId | None = hop_base
            rb: NodeId | None = b.hop_agent
            if p.off_path_policy == "agent_link":
                link = self.agent_link(now_s)
                if link is not None:
                    self.bisector_tasks(px, py, link[0], link[1], tasks)
                    return
            elif p.off_path_policy == "base_first_node":
                first = b.first_node
                if first is not None and first != b.node_id and table.last_position(b.base_id) is not None:
                    ra, rb = b.base_id, first
            pa = table.last_position(ra)
            pb = table.last_position(rb)
            if pa is not None and pb is not None and ra != rb:
                hb = table.last_position(hop_base)
                if hb is not None:
                    self.hold_task(px, py, hb, tasks, hop_base, now_s)
                self.bisector_tasks(px, py, pa, pb, tasks)
                return
        b.target = (px, py)
        if hop_base is None:  # cut off from the base too: back within reach of the last first hop
            self._close_up(px, py, tasks)

    def _close_up(self, px: float, py: float, tasks: list[Task]) -> None:
        """Cut off from the base and the agent: back within reach of the last first hop."""
        b = self.brain
        p = b.params
        anchor = b.table.last_position(self._last_pred)
        reach = p.help_fraction * p.r_max_m
        if b.aware:  # the lost link may lie in a shadow at any length: close up
            reach *= p.cut_off_reach_fraction
        if anchor is not None and b.lv.length((px, py), anchor) > reach:
            # effective distance: within reach behind a wall is out of radio range
            b.target = anchor
            if b.prior.sees((px, py), anchor):
                tasks.append(distance_task(px, py, anchor[0], anchor[1], reach, p.goal_gain_per_s))
            else:
                way = b.prior.via((px, py), anchor)
                tasks.append(goal_task(px, py, way[0], way[1], p.goal_gain_per_s))

    def leaves_sight(self, px: float, py: float, vx: float, vy: float) -> bool:
        """True if moving at (vx, vy) (m/s) for ``sight_guard_lookahead_s`` would take
        this relay's line of sight to its predecessor or successor (last known
        positions) closer than ``relay_sight_guard_m`` to a corner than it is now
        (:meth:`LinkPrior.sight_margin`). Two relays each placing themselves against
        the other's position can together step out of each other's sight round a
        corner; the relay holds still instead, and the link does not break."""
        b = self.brain
        p = b.params
        t = p.sight_guard_lookahead_s
        nxt = (px + vx * t, py + vy * t)
        here = (px, py)
        guard = p.relay_sight_guard_m
        margin = b.prior.sight_margin
        for nid in (b.predecessor, b.successor):
            q = b.table.last_position(nid)
            if q is None:
                continue
            m = margin(nxt, q)
            if m < guard and m < margin(here, q):
                return True
        return False

    def agent_cut_off(self, now_s: float) -> bool:
        """True if the agent beacons (fresh) that it lost its route to the base. With
        ``link_awareness: quality`` an off-path robot then stops placing itself on the
        agent's link (which names a predecessor the agent no longer reaches, so the
        robots would crowd round the agent in the corridor it must come back by) and
        closes up on the chain towards the base instead."""
        b = self.brain
        if not b.aware:
            return False
        c = b.table.fresh(b.agent_id, now_s)
        return c is not None and c.role in CUT_ROLES

    def agent_link(self, now_s: float) -> tuple[XY, XY] | None:
        """Positions (m) of the agent's predecessor and of the agent, from the agent's
        fresh beacon (its predecessor field), or None if the agent is not heard, has no
        predecessor, names this node, or its predecessor was never heard here."""
        b = self.brain
        ab = b.table.fresh(b.agent_id, now_s)
        if ab is None or ab.predecessor is None or ab.predecessor == b.node_id:
            return None
        pp = b.table.last_position(ab.predecessor)
        if pp is None:
            return None
        if _hypot(pp[0] - ab.x_m, pp[1] - ab.y_m) < b.params.off_path_short_link_m:
            # no relay is wanted on so short a link, and its middle is where the agent
            # is (in its way home): the next link up the chain, if its far end is known
            pb = b.table.fresh(ab.predecessor, now_s)
            if pb is not None and pb.hop_to_base != b.node_id:
                far = b.table.last_position(pb.hop_to_base)
                if far is not None:
                    return far, pp
        return pp, (ab.x_m, ab.y_m)
