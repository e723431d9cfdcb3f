"""The agent's behaviour: out along its waypoints and back, waiting for relays.

It sends a :class:`~manetd.mission.messages.PathMsg` every ``path_period_s`` to its
first hop towards the base. On a stretched link (or one measured weak, here or up
its path) it waits for the chain to close up unless a relay is ready
(:meth:`AgentBehaviour.must_wait`), and backs off on a link measured below
``agent_backoff_lq``. Without a route to the base it halts (beacons go on), and after
``agent_reconnect_timeout_s`` it goes back to its predecessor's last known position.
Its outbound leg ends for one of :data:`OutboundEnd`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

from manetd.control.tasks import Task, distance_task, goal_task
from manetd.fixedrate import FixedRate
from manetd.mission.messages import LQ_SCALE, Beacon, NodeId, PathMsg
from manetd.mission.role import ASKABLE_ROLES, Role
from manetd.mission.routeview import RouteView
from manetd.mission.waypoints import WaypointRoute

if TYPE_CHECKING:
    from manetd.mission.brain import Brain, Outgoing

OutboundEnd = Literal["goal_reached", "no_relay", "link_lost", "time_limit"]
"""Why the agent turned back: it reached its last waypoint; it waited
``agent_wait_timeout_s`` at the hold and no relay came; it lost its route to the
base on the way out and no chain could bring it back (alone, or
``agent_max_link_losses`` times); or its outbound leg had lasted
``agent_outbound_limit_s``."""

_hypot = math.hypot
_WAIT_HYSTERESIS = 0.01
"""A waiting agent goes on once its link is this fraction of r_max below the hold."""
_SLACK = 1e-9
"""Tolerance (s) on periodic deadlines, against float drift of the caller's clock."""


def _ahead(px: float, py: float, goal: tuple[float, float],
           dist_m: float) -> tuple[float, float] | None:
    """The point ``dist_m`` (m) on from (px, py) towards ``goal`` (the goal itself when
    nearer); None when standing on the goal."""
    gd = _hypot(goal[0] - px, goal[1] - py)
    if gd <= 0.0:
        return None
    k = min(dist_m, gd) / gd
    return (px + k * (goal[0] - px), py + k * (goal[1] - py))


class AgentBehaviour:
    """The agent's decisions and agent-only state; ``brain``: the shared state
    (role, predecessor, target, tables) it reads and sets."""

    def __init__(self, brain: Brain, route: WaypointRoute) -> None:
        self.brain = brain
        self.route = route
        self.waits_timed_out = 0
        """Times the agent waited ``agent_wait_timeout_s`` for a relay in vain."""
        self.outbound_end: OutboundEnd | None = None
        """Why the agent's outbound leg ended (None while it is still going out)."""
        self.link_losses = 0
        """Times the agent lost its route to the base for ``agent_reconnect_timeout_s``
        on its outbound leg."""
        self._first_step_s: float | None = None  # the agent's first step (s): its outbound time limit
        self._path_rate = FixedRate(brain.params.path_period_s, -math.inf)
        self._next_path_s = -math.inf
        self._path_seq = 0
        self._last_pred: NodeId | None = None
        self._halt_since_s: float | None = None
        self._ready_since_s: float | None = None
        self._unready_since_s: float | None = None
        """Since when (s) no relay is ready after one was (``relay_ready_grace_s``)."""
        self._going_on: NodeId | None = None
        """The predecessor whose stretched link the agent lets break (a relay is ready)."""
        self._handover_since_s: float | None = None
        """Since when (s) the agent, going on, has paused on a link measured weak."""
        self._team = False
        self._wait_since_s: float | None = None

    def step(self, now_s: float, px: float, py: float, tasks: list[Task], out: list[Outgoing],
             routes: RouteView) -> None:
        """Decide the agent's tick at (px, py) (m): role, predecessor, target, tasks."""
        b = self.brain
        p = b.params
        if self._first_step_s is None:
            self._first_step_s = now_s
        if p.agent_outbound_limit_s > 0.0 and now_s - self._first_step_s >= p.agent_outbound_limit_s:
            self.end_outbound("time_limit")
        hop = b.hop_base
        b.successor = None
        if hop is not None:
            self._on_route(now_s, px, py, hop, tasks, out, routes)
            return
        b.predecessor = self._last_pred
        if self._halt_since_s is None:
            self._halt_since_s = now_s
        if now_s - self._halt_since_s < p.agent_reconnect_timeout_s:
            b.role = Role.AGENT_HALTED
            b.target = None
            return
        if b.role is not Role.AGENT_RETURNING and self.outbound_end is None:
            self.link_losses += 1  # once per loss
            if not self._team_heard() or self.link_losses >= p.agent_max_link_losses:
                self.end_outbound("link_lost")  # no chain can bring it back: home
        b.role = Role.AGENT_RETURNING
        # back to where its predecessor was last heard, where the chain is; once there
        # (or once the outbound leg ended) by its own waypoints towards its start
        goal = None if self.outbound_end is not None else b.table.last_position(self._last_pred)
        if goal is not None and _hypot(goal[0] - px, goal[1] - py) <= p.waypoint_tolerance_m:
            self.end_outbound("link_lost")
            goal = None
        if goal is None:
            goal = self.route_target(px, py)
        b.target = goal
        if goal is not None:
            tasks.append(goal_task(px, py, goal[0], goal[1], p.goal_gain_per_s))

    def _on_route(self, now_s: float, px: float, py: float, hop: NodeId, tasks: list[Task],
                  out: list[Outgoing], routes: RouteView) -> None:
        """With a route to the base through ``hop``: the path message, then on
        towards the next waypoint, or wait (and perhaps back off)."""
        b = self.brain
        p = b.params
        was_waiting = b.role is Role.AGENT_WAITING
        self._last_pred = hop
        b.predecessor = hop
        self._halt_since_s = None
        b.role = Role.AGENT
        if now_s + _SLACK >= self._next_path_s:
            self._next_path_s = self._path_rate.fired(now_s, _SLACK)
            self._path_seq += 1
            me = b.node_id
            b.send(out, hop, PathMsg(me, me, self._path_seq, now_s, (me,)))
        goal = self.route_target(px, py)
        if goal is not None:
            goal = self._keep_sight(now_s, px, py, hop, goal)
        if goal is not None and self.must_wait(now_s, px, py, hop, goal, routes, was_waiting):
            b.role = Role.AGENT_WAITING
            b.target = None
            self._back_off(now_s, px, py, hop, tasks)
            return
        if self.outbound_end is not None:  # a wait that timed out turned it back
            goal = self.route_target(px, py)
        b.target = goal
        if goal is not None:
            tasks.append(goal_task(px, py, goal[0], goal[1], p.goal_gain_per_s))

    def _keep_sight(self, now_s: float, px: float, py: float, hop: NodeId,
                    goal: tuple[float, float]) -> tuple[float, float]:
        """Where to head for ``goal`` (m) from (px, py): ``goal`` itself, unless
        ``wait_lookahead_m`` ahead a corner of the known map would hide the first hop
        ``hop`` (or leave the line of sight less than ``relay_sight_guard_m`` from it);
        then the nearest point that far ahead and at most ``agent_sight_offset_m`` aside
        that keeps the hop in sight (:meth:`LinkPrior.keep_sight`). Taking a turn's
        outer line, the link grows until the routing daemon's link-quality metric moves
        the route to a relay, where a wall would cut it at once and the daemon would
        hold the dead neighbour for its ``HelloValidityTime``."""
        b = self.brain
        p = b.params
        prior = b.prior
        if not prior.walls or not b.aware or p.agent_sight_offset_m <= 0.0:
            return goal
        c = b.table.fresh(hop, now_s)
        ahead = _ahead(px, py, goal, p.wait_lookahead_m)
        if c is None or ahead is None:
            return goal
        there = (c.x_m, c.y_m)
        guard = p.relay_sight_guard_m
        if prior.sight_margin(ahead, there) >= guard or not prior.sees((px, py), there):
            return goal
        aside = prior.keep_sight((px, py), ahead, there, guard, p.agent_sight_offset_m)
        return goal if aside is None else aside

    def _back_off(self, now_s: float, px: float, py: float, hop: NodeId, tasks: list[Task]) -> None:
        """Waiting does not mend a link that measures below ``agent_backoff_lq`` (to
        ``hop`` or up its path): back off towards the predecessor before the routing
        daemon drops it (but not in a handover pause: a relay is ready, the route
        moves to it)."""
        b = self.brain
        p = b.params
        lv = b.lv
        q = lv.quality(hop, now_s)
        q = min(1.0 if q is None else q, lv.upstream_quality(hop, now_s))
        pp = b.table.last_position(hop)
        if q < p.agent_backoff_lq and pp is not None and self._going_on is None:
            b.target = pp
            d = _hypot(px - pp[0], py - pp[1])
            tasks.append(distance_task(px, py, pp[0], pp[1], max(d - 1.0, 0.0),
                                       p.goal_gain_per_s, name="backoff"))

    def must_wait(self, now_s: float, px: float, py: float, pred: NodeId, goal: tuple[float, float],
                  routes: RouteView, was_waiting: bool) -> bool:
        """True if the agent must stand still rather than stretch its link to ``pred``.

        The link is stretched when ``pred`` (fresh beacon) is farther than its hold
        (:meth:`BrainParams.hold_m`: ``stretch_fraction * r_max_m`` on a link measured
        ``lq_stretch`` or better, else ``hold_fraction * r_max_m``; less
        ``_WAIT_HYSTERESIS * r_max_m`` when ``was_waiting``) and the next waypoint
        ``goal`` (m) is farther still; or when
        it, or a link up its path, measures weak. The agent then waits for the chain
        to close up, unless a relay is ready (:meth:`_wait_for_relay`). An agent that
        never heard a support robot has no chain to wait for.
        """
        b = self.brain
        p = b.params
        lv = b.lv
        c = b.table.fresh(pred, now_s)
        if c is None:
            self._ready_since_s = None
            self._wait_since_s = None
            return False
        bx, by = c.x_m, c.y_m
        here, there = (px, py), (bx, by)
        d = lv.length(here, there)
        ahead = _ahead(px, py, goal, p.wait_lookahead_m) if b.prior.walls else None
        if ahead is not None:  # the link a little farther on: before a corner
            d = max(d, lv.length(ahead, there))
        q = lv.quality(pred, now_s)
        hyst = _WAIT_HYSTERESIS if was_waiting else 0.0
        hold = p.hold_m(q, hyst)
        if was_waiting:
            hold -= _WAIT_HYSTERESIS * p.r_max_m
        weak = q is not None and q < p.lq_hold + hyst
        # a link measured weak farther up the path: a relay for this link mends nothing
        up_weak = lv.upstream_quality(pred, now_s) < p.lq_path_hold + hyst
        if ((d <= hold and not weak and not up_weak)
                or _hypot(bx - goal[0], by - goal[1]) <= _hypot(bx - px, by - py)
                or not self._team_heard()):
            self._ready_since_s = None
            self._going_on = None
            self._wait_since_s = None
            return False
        return self._wait_for_relay(now_s, here, there, pred, routes, weak)

    def _wait_for_relay(self, now_s: float, here: tuple[float, float], there: tuple[float, float],
                        pred: NodeId, routes: RouteView, weak: bool) -> bool:
        """On a stretched link from ``here`` to ``pred`` at ``there`` (m): True to wait.

        A relay is ready when a free or helping robot, a routing neighbour of the
        agent with a route to the base of its own, is within
        ``help_release_fraction * r_max_m`` of both ends. Once one has been ready for
        ``relay_ready_s`` the agent goes on (and keeps going while one is ready) so the
        link breaks with the 2-hop route through the relay already in every table: the
        routing daemon hands over instead of losing the agent (a link that breaks is
        the only way a hop-count route grows). The wait starting at the hold matters:
        the predecessor has closed up by then, so once the agent goes on the link grows
        steadily and breaks once, rather than flapping around r_max with the
        predecessor following. The agent has its own mission: after
        ``agent_wait_timeout_s`` of waiting it goes on regardless.
        """
        b = self.brain
        p = b.params
        near = self._relay_near(now_s, here, there, pred, routes)
        if near:
            self._unready_since_s = None
        elif self._ready_since_s is not None and b.aware:
            # a lapse shorter than the grace keeps the time: a measured link flickers
            if self._unready_since_s is None:
                self._unready_since_s = now_s
            near = now_s - self._unready_since_s < p.relay_ready_grace_s
        if near:
            if self._ready_since_s is None:
                self._ready_since_s = now_s
            if self._going_on == pred or now_s - self._ready_since_s >= p.relay_ready_s:
                self._going_on = pred
                self._wait_since_s = None
                if not weak:
                    self._handover_since_s = None
                    return False
                # the link to the predecessor is measured weak while a relay is ready: a
                # pause lets the routing daemon's link-quality metric (ETX) hand the
                # route over to the relay before the link breaks; a metric that waits
                # for the break (hop count) gets it after handover_pause_s
                if self._handover_since_s is None:
                    self._handover_since_s = now_s
                return now_s - self._handover_since_s < p.handover_pause_s
        else:
            self._ready_since_s = None
            self._unready_since_s = None
            self._going_on = None
        if self._wait_since_s is None:
            self._wait_since_s = now_s
        if now_s - self._wait_since_s >= p.agent_wait_timeout_s:
            # no relay came: the chain cannot reach farther, the outbound leg ends here
            self.waits_timed_out += 1
            self._wait_since_s = None
            self.end_outbound("no_relay")
            return False
        return True

    def _relay_near(self, now_s: float, here: tuple[float, float], there: tuple[float, float],
                    pred: NodeId, routes: RouteView) -> bool:
        """True if some fresh neighbour can relay between ``here`` and ``pred``."""
        b = self.brain
        p = b.params
        # a relay is ready within reach of both ends to let the agent go on, and stays
        # ready within the hold distance (measured link quality): the agent then goes
        # on until the routing daemon hands its traffic over, which under ETX and a good
        # radio is well past the reach
        reach = p.help_release_fraction * p.r_max_m
        if b.aware and self._going_on == pred:
            reach = p.hold_fraction * p.r_max_m
        for e in b.table.fresh_entries(now_s):
            c = e.beacon
            if (c.on_path or c.role not in ASKABLE_ROLES or c.sender in (pred, b.base_id)
                    or c.hop_to_base is None or c.hop_to_base == b.node_id
                    or routes.first_hop(c.sender) != c.sender):
                continue
            if self._relay_ready(e.xy, c, here, there, pred, reach, now_s):
                return True
        return False

    def _relay_ready(self, xy: tuple[float, float], c: Beacon, here: tuple[float, float],
                     there: tuple[float, float], pred: NodeId, reach: float, now_s: float) -> bool:
        """Whether the robot of beacon ``c`` at ``xy`` can relay between the agent at
        ``here`` and its predecessor ``pred`` at ``there`` (m): both links within
        ``reach`` (effective distance) and, where measured, of quality ``lq_ready`` or
        better: the agent's own measure of its link to the robot, and the robot's
        report of the predecessor's beacons (one direction, squared). A link longer
        than twice ``reach`` has no robot within reach of both ends: there, with both
        of its links measured, one within ``ready_midpoint_slack_m`` of half the
        link's length from each end (about its middle) is ready too."""
        b = self.brain
        p = b.params
        lv = b.lv
        lq = p.lq_ready
        q = lv.quality(c.sender, now_s)
        if q is not None and q < lq:
            return False
        measured = False
        if b.aware and pred in c.lq_ids:
            rx = c.lq_rx[c.lq_ids.index(pred)] / LQ_SCALE
            if rx * rx < lq:
                return False
            measured = q is not None
        if measured:
            reach = max(reach, 0.5 * lv.length(here, there) + p.ready_midpoint_slack_m)
        return lv.length(here, xy) <= reach and lv.length(xy, there) <= reach

    def _team_heard(self) -> bool:
        """True once a support robot was heard: without a team there is no chain to
        wait for, and the agent alone walks on until it loses the base."""
        if not self._team:
            b = self.brain
            skip = (b.base_id, b.agent_id)
            self._team = any(n not in skip for n in b.table.entries)
        return self._team

    def route_target(self, px: float, py: float) -> tuple[float, float] | None:
        """The agent's next waypoint (m); notes ``goal_reached`` when the outbound leg
        is done."""
        goal = self.route.target(px, py)
        if self.outbound_end is None and not self.route.outbound and self.route.started:
            self.outbound_end = "goal_reached"
        return goal

    def end_outbound(self, why: OutboundEnd) -> None:
        """End the outbound leg here (:meth:`WaypointRoute.turn_back`) for ``why``."""
        if self.outbound_end is None and self.route.turn_back():
            self.outbound_end = why
