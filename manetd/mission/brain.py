"""``Brain.step(now, inputs) -> outputs``: one node's mission decisions, sans-IO.

The daemon, the simulator and the testbed call :meth:`Brain.step` at the control
rate with the time (s, any monotonic clock), the pose, the routing view, the
messages received since the last call and the obstacles seen. It returns the point
velocity (m/s, world frame, saturated to ``v_max_mps``) and the messages to send.
No I/O, no clock, no randomness: the same inputs give the same outputs.

Roles (DESIGN.md "Roles", the finite state system):

- base: stationary, beacons only;
- agent: follows its waypoints out and back, sending a :class:`PathMsg` every
  ``path_period_s`` to its first hop towards the base; without a route to the base
  it halts (beacons go on), and after ``agent_reconnect_timeout_s`` it goes back to
  its predecessor's last known position;
- robot: on the path (it forwards path messages): equal distance from predecessor
  and successor (priority 1) and on the line between them (priority 2), asking for
  help when a link is stretched; lost predecessor: to its last known position;
  helper: to the stretched link's midpoint; off the path: one of the two policies of
  :data:`manetd.mission.params.OffPathPolicy`.

Obstacle avoidance (laser obstacles) and collision avoidance (neighbours' beacon
positions) are always on top: :func:`manetd.control.nsb.nsb_with_avoidance_stack`
with the laser obstacles (``wall_*`` settings) and the neighbours' positions as point
obstacles (``robot_*`` settings).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Literal, NamedTuple

from manetd.control.nsb import AvoidanceParams, nsb_with_avoidance_stack
from manetd.control.tasks import Task, distance_task, equal_distance_task, goal_task, line_task
from manetd.control.unicycle import saturate
from manetd.geometry import Obstacle, Pose
from manetd.mission.help import HelpRequester, HelpResponder
from manetd.mission.linkprior import LinkPrior, Segment, share_point
from manetd.mission.linkquality import NO_LINK_OBS, LinkObservation, LinkQualityTable
from manetd.mission.messages import (
    BEACON_SEQ_MODULUS,
    LQ_SCALE,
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
from manetd.mission.neighbours import NeighbourTable
from manetd.mission.params import BrainParams
from manetd.mission.path import PathMembership
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.mission.waypoints import WaypointRoute

NodeKind = Literal["base", "agent", "robot"]
OutboundEnd = Literal["goal_reached", "no_relay", "link_lost", "time_limit"]
"""Why the agent turned back: it reached its last waypoint; it waited
``agent_wait_timeout_s`` at the hold and no relay came; it lost its route to the
base on the way out and no chain could bring it back (alone, or
``agent_max_link_losses`` times); or its outbound leg had lasted
``agent_outbound_limit_s``."""

_isfinite = math.isfinite
_new_tuple = tuple.__new__
_hypot = math.hypot
_MIN_SEPARATION_M = 0.05
"""Two reference points closer than this (m) define no bisector."""
_WAIT_HYSTERESIS = 0.01
"""A waiting agent goes on once its link is this fraction of r_max below the hold."""
_SLACK = 1e-9
"""Tolerance (s) on periodic deadlines, against float drift of the caller's clock."""


class BrainInputs(NamedTuple):
    """What one tick knows: pose (m, rad), routing view, messages received since the
    last tick, obstacles (world frame, m) from the laser, and what the routing daemon
    and the radio say of each neighbour's link (``link_obs``, empty where a driver has
    no such source). Immutable (a named tuple: built every tick, at a fraction of a
    frozen dataclass's cost)."""

    pose: Pose
    routes: RouteView
    inbox: Sequence[Message] = ()
    obstacles: Sequence[Obstacle] = ()
    link_obs: Mapping[NodeId, LinkObservation] = NO_LINK_OBS


class Outgoing(NamedTuple):
    """A message to send: to ``dest``, or to every one-hop neighbour when None."""

    dest: NodeId | None
    msg: Message


class BrainOutputs(NamedTuple):
    """What one tick decided (immutable, a named tuple like :class:`BrainInputs`).

    ``vx_mps``, ``vy_mps``: point velocity (m/s, world frame, saturated);
    ``target``: where the active behaviour wants to go (m), None if nowhere;
    ``help_requests_sent``: cumulative count of help requests this node made.
    """

    vx_mps: float
    vy_mps: float
    outbox: tuple[Outgoing, ...]
    role: Role
    on_path: bool
    predecessor: NodeId | None
    successor: NodeId | None
    target: tuple[float, float] | None
    help_requests_sent: int


_CUT_ROLES = (Role.AGENT_HALTED, Role.AGENT_RETURNING)
"""Agent roles that say its route to the base broke."""
_STOPPED_ROLES = (Role.AGENT_HALTED, Role.AGENT_WAITING)
"""Agent roles that stand still (no velocity, no avoidance), but for a waiting agent
backing off on a link measured below ``agent_backoff_lq``."""
_ASKABLE = (Role.OFF_PATH, Role.HELPER)
"""Roles a help request goes to (a helper may switch to a link that reaches the agent)."""
_OBS_TYPE = {LinkObservation}
_STR_TYPE = {str}
_HANDLED = (Beacon, PathMsg, HelpRequest, HelpOffer, HelpAssign, HelpRelease)
_NOT_BEACONS = (PathMsg, HelpRequest, HelpOffer, HelpAssign, HelpRelease)
"""The messages :meth:`Brain._receive` handles (beacons take the receive path of
:meth:`Brain._take_inbox`)."""
_FLOAT_FIELDS: dict[type, tuple[str, ...]] = {
    cls: tuple(f.name for f in dataclasses.fields(cls) if f.type in ("float", float)) for cls in _HANDLED
}
"""Float fields of each message type (checked for finiteness on receipt)."""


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


class Brain:
    """One node's decisions. See the module docstring for the behaviour.

    Parameters
    ----------
    node_id, kind:
        This node's name and what it is.
    base_id, agent_id:
        Names of the base station and of the agent.
    params:
        Gains, thresholds, timeouts and rates.
    waypoints:
        The agent's waypoints (m), visited in order then back; ignored otherwise.
    walls:
        The known map's walls ``(x1, y1, x2, y2)`` (m), for the link prior and relay
        placement (:mod:`manetd.mission.linkprior`); none: links judged in free space.
    """

    def __init__(
        self, node_id: NodeId, kind: Literal["base", "agent", "robot"], base_id: NodeId, agent_id: NodeId,
        params: BrainParams, waypoints: Sequence[tuple[float, float]] = (),
        walls: Sequence[Segment] = (),
    ) -> None:
        if kind not in ("base", "agent", "robot"):
            raise ValueError(f"Brain: kind must be 'base', 'agent' or 'robot', got {kind!r}")
        if base_id == agent_id:
            raise ValueError(f"Brain: base_id and agent_id must differ, both are {base_id!r}")
        own = {"base": base_id, "agent": agent_id}.get(kind)
        if own is not None and node_id != own:
            raise ValueError(f"Brain: the {kind}'s node_id must be {own!r}, got {node_id!r}")
        if kind == "robot" and node_id in (base_id, agent_id):
            raise ValueError(f"Brain: a robot cannot be named {node_id!r}, that is the base or the agent")
        params.validate()
        for i, (wx, wy) in enumerate(waypoints):
            if not (_isfinite(wx) and _isfinite(wy)
                    and abs(wx) <= params.max_coordinate_m and abs(wy) <= params.max_coordinate_m):
                raise ValueError(f"Brain: waypoint {i} is not a usable position: ({wx!r}, {wy!r}) m")
        self.node_id = node_id
        self.kind: NodeKind = kind
        self.base_id = base_id
        self.agent_id = agent_id
        self.params = params
        self._wall_avoid = AvoidanceParams(params.wall_threshold_m, params.wall_d_safe_m,
                                           params.avoid_gain_per_s)
        self._robot_avoid = AvoidanceParams(params.robot_threshold_m, params.robot_d_safe_m,
                                            params.avoid_gain_per_s)
        self.table = NeighbourTable(params.neighbour_timeout_s, params.max_known_nodes)
        self._aware = params.link_awareness == "quality"
        self.prior = LinkPrior(walls if self._aware else (), params.prior_wall_loss_db,
                               params.prior_path_loss_exponent, params.relay_corner_offset_m,
                               params.relay_los_margin_m, params.relay_wall_clearance_m)
        """The known map's walls as a link prior (none with ``link_awareness: distance``)."""
        self.links = LinkQualityTable(node_id, params.beacon_period_s, params.lq_window,
                                      params.lq_min_beacons, params.max_known_nodes,
                                      params.lq_reports_per_beacon)
        """Link quality to each neighbour, both directions (``manetd.mission.linkquality``)."""
        self.link_obs: Mapping[NodeId, LinkObservation] = NO_LINK_OBS
        """The last tick's routing daemon and radio view of each neighbour's link."""
        self._beacon_seq = 0
        self.path = PathMembership(node_id, agent_id, params.path_timeout_s, params.max_path_hops)
        self.requester = HelpRequester(node_id, params)
        self.responder = HelpResponder(node_id, agent_id, params)
        self.route = WaypointRoute(waypoints, params.waypoint_tolerance_m)
        self.role = {"base": Role.BASE, "agent": Role.AGENT, "robot": Role.OFF_PATH}[kind]
        self.dropped: dict[str, int] = {}
        """Messages or inputs rejected, by reason (counters)."""
        self._sent: dict[type, int] = {}
        self._next_beacon_s = -math.inf
        self._next_path_s = -math.inf
        self._path_seq = 0
        self._now_s = 0.0
        self._last_pred: NodeId | None = None
        self._lost_target: tuple[float, float] | None = None
        self._lost = False
        self._lost_since_s = 0.0
        self._halt_since_s: float | None = None
        self._ready_since_s: float | None = None
        self._going_on: NodeId | None = None
        """The predecessor whose stretched link the agent lets break (a relay is ready)."""
        self._handover_since_s: float | None = None
        """Since when (s) the agent, going on, has paused on a link measured weak."""
        self._team = False
        self._wait_since_s: float | None = None
        self.waits_timed_out = 0
        """Times the agent waited ``agent_wait_timeout_s`` for a relay in vain."""
        self.outbound_end: OutboundEnd | None = None
        self._first_step_s: float | None = None  # the agent's first step (s): its outbound time limit
        """Why the agent's outbound leg ended (None while it is still going out)."""
        self.link_losses = 0
        """Times the agent lost its route to the base for ``agent_reconnect_timeout_s``
        on its outbound leg."""
        self._first_node: NodeId | None = None
        self._predecessor: NodeId | None = None
        self._successor: NodeId | None = None
        self._target: tuple[float, float] | None = None
        self._v = (0.0, 0.0)
        self._hop_base: NodeId | None = None
        self._hop_agent: NodeId | None = None
        self.last_stack: Sequence[Task] = ()
        self._nominal_tasks = 0
        self._agent_cut_s = -math.inf
        self._stuck_since_s: float | None = None
        self._bypass_until_s = -math.inf
        self._bypass_dir = (0.0, 0.0)
        self.bypasses = 0
        """Times the node stepped aside after being held still by avoidance."""
        """The NSB task stack of the last tick, active avoidance tasks first (for plots
        and the benchmark)."""

    # ------------------------------------------------------------------ helpers

    def _drop(self, reason: str) -> None:
        self.dropped[reason] = self.dropped.get(reason, 0) + 1

    def _send(self, out: list[Outgoing], dest: NodeId | None, msg: Message) -> None:
        out.append(_new_tuple(Outgoing, (dest, msg)))  # Outgoing(dest, msg), one frame less
        sent = self._sent
        cls = type(msg)
        sent[cls] = sent.get(cls, 0) + 1

    @property
    def sent(self) -> dict[str, int]:
        """Messages sent, by type name (counters)."""
        return {cls.__name__: n for cls, n in self._sent.items()}

    # --------------------------------------------------------------------- step

    def step(self, now_s: float, inputs: BrainInputs) -> BrainOutputs:
        """Decide one tick at time ``now_s`` (s). Never raises on bad input: it is
        dropped and counted in :attr:`dropped`."""
        self._now_s = now_s
        out: list[Outgoing] = []
        pose = inputs.pose
        px, py = pose.x_m, pose.y_m
        lim = self.params.max_coordinate_m
        pose_ok = (_isfinite(px) and _isfinite(py) and _isfinite(pose.theta_rad)
                   and abs(px) <= lim and abs(py) <= lim)
        routes = inputs.routes
        me = self.node_id
        hop = routes.first_hop(self.base_id) if self.kind != "base" else None
        self._hop_base = None if hop == me else hop  # a route through oneself is no route
        hop = routes.first_hop(self.agent_id) if self.kind != "agent" else None
        self._hop_agent = None if hop == me else hop

        obs = inputs.link_obs
        if obs:
            self._take_link_obs(obs)
        elif self.link_obs:
            self.link_obs = NO_LINK_OBS
        if inputs.inbox:
            self._take_inbox(inputs.inbox, now_s, px, py, out)

        tasks: list[Task] = []
        if not pose_ok:
            self._drop("bad_pose")
            self._target = None
            self._decide_without_pose(now_s)
        elif self.kind == "base":
            self._target = None
        elif self.kind == "agent":
            self._agent(now_s, px, py, tasks, out, routes)
        else:
            self._robot(now_s, px, py, tasks, out)

        vx = vy = 0.0
        self.last_stack = tasks
        if pose_ok and self.kind != "base" and (self.role not in _STOPPED_ROLES or tasks):
            try:
                if now_s < self._bypass_until_s:  # stepping aside, see _watch_stuck
                    bx, by = self._bypass_dir
                    tasks = [goal_task(px, py, px + bx, py + by, self.params.goal_gain_per_s, "bypass")]
                robots = self.table.fresh_positions(now_s)
                vx, vy, self.last_stack = nsb_with_avoidance_stack(
                    px, py, tasks, inputs.obstacles, self._wall_avoid, robots, self._robot_avoid)
                vx, vy = saturate(vx, vy, self.params.v_max_mps)
                self._watch_stuck(now_s, px, py, vx, vy, len(tasks), inputs.obstacles, robots)
                if self.kind == "robot" and self.prior.walls and (vx or vy) and self._leaves_sight(
                        px, py, vx, vy):
                    vx = vy = 0.0
            except (ValueError, ArithmeticError):
                self._drop("control_error")
                vx = vy = 0.0
        self._v = (vx, vy)
        self._nominal_tasks = len(tasks)
        on_path = self._on_path_flag()

        if pose_ok and now_s + _SLACK >= self._next_beacon_s:
            self._next_beacon_s = self._next_deadline(self._next_beacon_s, now_s,
                                                      self.params.beacon_period_s)
            lq_ids, lq_rx = self.links.estimates(now_s)
            self._send(out, None, Beacon(me, now_s, px, py, pose.theta_rad, vx, vy, self.role, on_path,
                                         self._predecessor, self._successor,
                                         self._hop_base, self._hop_agent, self._beacon_seq, lq_ids, lq_rx,
                                         round(self._route_quality(now_s) * LQ_SCALE)))
            self._beacon_seq = (self._beacon_seq + 1) % BEACON_SEQ_MODULUS

        # BrainOutputs(...) without the named tuple's Python-level __new__ frame
        return _new_tuple(BrainOutputs, (vx, vy, tuple(out), self.role, on_path, self._predecessor,
                                         self._successor, self._target, self.requester.requests_sent))

    def _take_link_obs(self, obs: Mapping[NodeId, LinkObservation]) -> None:
        """Keep the entries of ``obs`` that are a :class:`LinkObservation` of another
        node (each is checked on construction); drop and count the rest. A mapping
        that is all good is kept as it is (checked again every tick, not copied: the
        simulator hands the same one to every tick between two polls)."""
        try:
            if (len(obs) <= self.params.max_known_nodes and self.node_id not in obs
                    and {*map(type, obs.values())} == _OBS_TYPE and {*map(type, obs)} == _STR_TYPE):
                self.link_obs = obs
                return
            good = {n: o for n, o in obs.items() if type(o) is LinkObservation and type(n) is str}
            if len(good) > self.params.max_known_nodes:
                good = dict(sorted(good.items())[:self.params.max_known_nodes])
        except (AttributeError, TypeError, ValueError):
            good = {}
            self._drop("bad_link_obs")
        else:
            if len(good) != len(obs):
                self._drop("bad_link_obs")
        good.pop(self.node_id, None)
        self.link_obs = good

    def _watch_stuck(self, now_s: float, px: float, py: float, vx: float, vy: float, n_tasks: int,
                     walls: Sequence[Obstacle], robots: Sequence[tuple[float, float]]) -> None:
        """Step aside when avoidance has held the node still, far from its target, for
        ``stuck_time_s``: for ``bypass_time_s`` it moves away from the closest obstacle
        (a robot pinned between a wall and another robot, which the purely local NSB
        stack cannot resolve), then resumes its behaviour."""
        p = self.params
        tgt = self._target
        blocked = (len(self.last_stack) > n_tasks and now_s >= self._bypass_until_s and tgt is not None
                   and _hypot(vx, vy) < p.stuck_speed_fraction * p.v_max_mps
                   and _hypot(tgt[0] - px, tgt[1] - py) > 3.0 * p.waypoint_tolerance_m)
        if not blocked:
            self._stuck_since_s = None
            return
        if self._stuck_since_s is None:
            self._stuck_since_s = now_s
            return
        if now_s - self._stuck_since_s < p.stuck_time_s:
            return
        best = math.inf
        away = (0.0, 0.0)
        # the closest obstacle, wall or robot: a robot pinned by another robot in the
        # middle of a corridor steps away from that robot, not from a far wall
        points = [ob.closest_point(px, py) for ob in walls]
        points.extend(robots)
        for qx, qy in points:
            d = _hypot(px - qx, py - qy)
            if 0.0 < d < best:
                best, away = d, ((px - qx) / d, (py - qy) / d)
        self._stuck_since_s = None
        if best < math.inf:
            self.bypasses += 1
            self._bypass_dir = away
            self._bypass_until_s = now_s + p.bypass_time_s

    def _leaves_sight(self, px: float, py: float, vx: float, vy: float) -> bool:
        """True if moving at (vx, vy) (m/s) for ``sight_guard_lookahead_s`` would take
        this relay's line of sight to its predecessor or successor (last known
        positions) closer than ``relay_sight_guard_m`` to a corner than it is now
        (:meth:`LinkPrior.sight_margin`). Two relays each placing themselves against
        the other's position can together step out of each other's sight round a
        corner; the relay holds still instead, and the link does not break."""
        p = self.params
        t = p.sight_guard_lookahead_s
        nxt = (px + vx * t, py + vy * t)
        here = (px, py)
        guard = p.relay_sight_guard_m
        margin = self.prior.sight_margin
        for nid in (self._predecessor, self._successor):
            q = self.table.last_position(nid)
            if q is None:
                continue
            m = margin(nxt, q)
            if m < guard and m < margin(here, q):
                return True
        return False

    @staticmethod
    def _next_deadline(prev_s: float, now_s: float, period_s: float) -> float:
        nxt = prev_s + period_s
        return nxt if nxt + _SLACK > now_s and nxt - now_s <= period_s else now_s + period_s

    def _on_path_flag(self) -> bool:
        if self.kind == "agent":
            return self._hop_base is not None
        if self.kind == "robot":
            return self.role in (Role.ON_PATH, Role.LOST_PREDECESSOR)
        return False

    # ------------------------------------------------------------------ inbox

    def _receive(self, msg: Message, now_s: float, px: float, py: float, out: list[Outgoing]) -> None:
        try:
            if not isinstance(msg, _NOT_BEACONS):
                self._drop("unknown_message")
                return
            if msg.sender == self.node_id:
                self._drop("own_message")
                return
            if not _finite_message(msg, self.params.max_coordinate_m):
                self._drop("non_finite")
                return
            if isinstance(msg, PathMsg):
                self._on_path_msg(msg, now_s, out)
            elif self.kind != "robot":
                self._drop("help_not_a_robot")
            elif isinstance(msg, HelpRequest):
                offer = None
                if not self.path.on_path(now_s):
                    offer = self.responder.on_request(msg, now_s, (px, py), free=self.role is Role.OFF_PATH)
                if offer is None:
                    self._drop("help_request_declined")
                else:
                    self._send(out, msg.sender, offer)
            elif isinstance(msg, HelpOffer):
                self._count(self.requester.on_offer(msg))
            elif isinstance(msg, HelpAssign):
                reason, notice = self.responder.on_assign(
                    msg, now_s, free=self.role is Role.OFF_PATH and not self.path.on_path(now_s),
                    requester_xy=self.table.last_position(msg.sender))
                self._count(reason)
                if notice is not None:
                    self._send(out, notice[0], notice[1])
            elif msg.helper == self.node_id:
                self._count(self.responder.on_release(msg))
            else:
                self._count(self.requester.on_helper_release(msg, now_s))
        except (AttributeError, TypeError, ValueError, ArithmeticError):
            self._drop("malformed")

    def _count(self, reason: str | None) -> None:
        if reason is not None:
            self._drop(reason)

    def _take_inbox(self, inbox: Sequence[Message], now_s: float, px: float, py: float,
                    out: list[Outgoing]) -> None:
        """Handle the tick's messages in arrival order. Beacons (the bulk: a node in a
        packed team hears dozens a tick) take this one receive path: each is checked
        (another sender's, finite, within ``max_coordinate_m``, :func:`beacon_problem`
        None; else dropped and counted), then remembered: the table, the path node next
        to the base, whether the agent says it was cut off (its link is then weak
        whatever its length), and the link counters, in one call after the inbox (no
        message handler reads them)."""
        me = self.node_id
        lim = self.params.max_coordinate_m
        base_id = self.base_id
        agent_id = self.agent_id
        known = self.table.entries.get
        good: list[Beacon] = []
        for msg in inbox:
            if type(msg) is not Beacon and not isinstance(msg, Beacon):
                if type(msg) is PathMsg and msg.sender != me and _isfinite(msg.time_s):
                    self._on_path_msg(msg, now_s, out)
                else:
                    self._receive(msg, now_s, px, py, out)
                continue
            try:  # one isfinite for four fields: NaN and inf survive the sum
                sender = msg.sender
                x = msg.x_m
                y = msg.y_m
                ok = (sender != me and -lim <= x <= lim and -lim <= y <= lim
                      and _isfinite(msg.time_s + msg.heading_rad + msg.vx_mps + msg.vy_mps)
                      and beacon_problem(msg) is None)
            except (AttributeError, TypeError, ValueError, ArithmeticError):
                ok = False
            if not ok:
                self._drop(_beacon_fault(msg, me, lim))
                continue
            good.append(msg)
            e = known(sender)
            if e is not None:  # a known node's entry in place (a new one: the table adds it)
                e.beacon = msg
                e.rx_s = now_s
                e.xy = (x, y)
            else:
                self.table.add(msg, now_s)
            if msg.on_path and msg.predecessor == base_id and sender != base_id:
                self._first_node = sender
            elif sender == self._first_node:
                self._first_node = None
            if sender == agent_id and msg.role in _CUT_ROLES:
                self._agent_cut_s = now_s
        if good:
            self.links.on_beacons(good, now_s)

    def _on_path_msg(self, msg: PathMsg, now_s: float, out: list[Outgoing]) -> None:
        if self.kind == "agent":
            self._drop("path_at_agent")
            return
        reason = self.path.receive(msg, now_s)
        if reason is not None:
            self._drop(reason)
            return
        if self.kind == "base":
            return  # the path ends here
        hop = self._hop_base
        if hop is None:
            self._drop("path_no_route")
        elif hop == msg.sender or hop in msg.hops:
            self._drop("path_route_loop")
        else:
            self._send(out, hop, self.path.forwarded(msg))

    # ------------------------------------------------------------------ roles

    def _decide_without_pose(self, now_s: float) -> None:
        """Without a usable pose the node stands still; membership still ages."""
        if self.kind == "robot" and not self.path.on_path(now_s) and self.role is Role.ON_PATH:
            self.role = Role.OFF_PATH

    def _must_wait(self, now_s: float, px: float, py: float, pred: NodeId, goal: tuple[float, float],
                   routes: RouteView, was_waiting: bool) -> bool:
        """True if the agent must stand still rather than stretch its link to ``pred``.

        The link is stretched when ``pred`` (fresh beacon) is farther than
        ``hold_fraction * r_max_m`` (less ``_WAIT_HYSTERESIS * r_max_m`` when
        ``was_waiting``) and the next waypoint ``goal`` (m) is farther still. The agent
        then waits for the chain to close up, unless a relay is ready: a free or
        helping robot, a routing neighbour of the agent with a route to the base of its
        own, within ``help_release_fraction * r_max_m`` of both ends. Once one has been
        ready for ``relay_ready_s`` the agent goes on (and keeps going while one is
        ready) so the link breaks with the 2-hop route through the relay already in
        every table: the routing daemon hands over instead of losing the agent (a link
        that breaks is the only way a hop-count route grows). The wait starting at the
        hold matters: the predecessor has closed up by then, so once the agent goes on
        the link grows steadily and breaks once, rather than flapping around r_max
        with the predecessor following. The agent has its own mission: after
        ``agent_wait_timeout_s`` of waiting it goes on regardless; and an agent that
        never heard a support robot has no chain to wait for.
        """
        p = self.params
        b = self.table.fresh(pred, now_s)
        if b is None:
            self._ready_since_s = None
            self._wait_since_s = None
            return False
        bx, by = b.x_m, b.y_m
        here, there = (px, py), (bx, by)
        d = self._length(here, there)
        gd = _hypot(goal[0] - px, goal[1] - py)
        if self.prior.walls and gd > 0.0:  # the link a little farther on: before a corner
            k = min(p.wait_lookahead_m, gd) / gd
            d = max(d, self._length((px + k * (goal[0] - px), py + k * (goal[1] - py)), there))
        hold = p.hold_fraction * p.r_max_m
        if was_waiting:
            hold -= _WAIT_HYSTERESIS * p.r_max_m
        q = self._quality(pred, now_s)
        weak_at = p.lq_hold + (_WAIT_HYSTERESIS if was_waiting else 0.0)
        weak = q is not None and q < weak_at
        # a link measured weak farther up the path: a relay for this link mends nothing
        up_weak = self._upstream_quality(pred, now_s) < p.lq_path_hold + weak_at - p.lq_hold
        if ((d <= hold and not weak and not up_weak)
                or _hypot(bx - goal[0], by - goal[1]) <= _hypot(bx - px, by - py)
                or not self._team_heard()):
            self._ready_since_s = None
            self._going_on = None
            self._wait_since_s = None
            return False
        # a relay is ready within reach of both ends to let the agent go on, and stays
        # ready within the hold distance (measured link quality): the agent then goes
        # on until the routing daemon hands its traffic over, which under ETX and a good
        # radio is well past the reach
        reach = p.help_release_fraction * p.r_max_m
        if self._aware and self._going_on == pred:
            reach = p.hold_fraction * p.r_max_m
        ready = False
        for e in self.table.fresh_entries(now_s):
            c = e.beacon
            if (c.on_path or c.role not in _ASKABLE or c.sender in (pred, self.base_id)
                    or c.hop_to_base is None or c.hop_to_base == self.node_id
                    or routes.first_hop(c.sender) != c.sender):
                continue
            if self._relay_ready(e.xy, c, here, there, pred, reach, now_s):
                ready = True
                break
        if ready:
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
            self._going_on = None
        if self._wait_since_s is None:
            self._wait_since_s = now_s
        if now_s - self._wait_since_s >= p.agent_wait_timeout_s:
            # no relay came: the chain cannot reach farther, the outbound leg ends here
            self.waits_timed_out += 1
            self._wait_since_s = None
            self._end_outbound("no_relay")
            return False
        return True

    def _relay_ready(self, xy: tuple[float, float], c: Beacon, here: tuple[float, float],
                     there: tuple[float, float], pred: NodeId, reach: float, now_s: float) -> bool:
        """Whether the robot of beacon ``c`` at ``xy`` can relay between the agent at
        ``here`` and its predecessor ``pred`` at ``there`` (m): both links within
        ``reach`` (effective distance) and, where measured, of quality ``lq_ready`` or
        better: the agent's own measure of its link to the robot, and the robot's
        report of the predecessor's beacons (one direction, squared)."""
        if self._length(here, xy) > reach or self._length(xy, there) > reach:
            return False
        lq = self.params.lq_ready
        q = self._quality(c.sender, now_s)
        if q is not None and q < lq:
            return False
        if self._aware and pred in c.lq_ids:
            rx = c.lq_rx[c.lq_ids.index(pred)] / LQ_SCALE
            if rx * rx < lq:
                return False
        return True

    def _team_heard(self) -> bool:
        """True once a support robot was heard: without a team there is no chain to
        wait for, and the agent alone walks on until it loses the base."""
        if not self._team:
            skip = (self.base_id, self.agent_id)
            self._team = any(n not in skip for n in self.table.entries)
        return self._team

    def _agent(self, now_s: float, px: float, py: float, tasks: list[Task], out: list[Outgoing],
               routes: RouteView) -> None:
        p = self.params
        if self._first_step_s is None:
            self._first_step_s = now_s
        if p.agent_outbound_limit_s > 0.0 and now_s - self._first_step_s >= p.agent_outbound_limit_s:
            self._end_outbound("time_limit")
        hop = self._hop_base
        self._successor = None
        if hop is not None:
            was_waiting = self.role is Role.AGENT_WAITING
            self._last_pred = hop
            self._predecessor = hop
            self._halt_since_s = None
            self.role = Role.AGENT
            if now_s + _SLACK >= self._next_path_s:
                self._next_path_s = self._next_deadline(self._next_path_s, now_s, p.path_period_s)
                self._path_seq += 1
                me = self.node_id
                self._send(out, hop, PathMsg(me, me, self._path_seq, now_s, (me,)))
            goal = self._route_target(px, py)
            if goal is not None and self._must_wait(now_s, px, py, hop, goal, routes, was_waiting):
                self.role = Role.AGENT_WAITING
                self._target = None
                q = self._quality(hop, now_s)
                q = min(1.0 if q is None else q, self._upstream_quality(hop, now_s))
                pp = self.table.last_position(hop)
                if q < p.agent_backoff_lq and pp is not None and self._going_on is None:
                    # waiting does not mend a link that measures this weak: back off
                    # towards the predecessor before the routing daemon drops it (but
                    # not in a handover pause: a relay is ready, the route moves to it)
                    self._target = pp
                    d = _hypot(px - pp[0], py - pp[1])
                    tasks.append(distance_task(px, py, pp[0], pp[1], max(d - 1.0, 0.0),
                                               p.goal_gain_per_s, name="backoff"))
                return
            if self.outbound_end is not None:  # a wait that timed out turned it back
                goal = self._route_target(px, py)
            self._target = goal
            if goal is not None:
                tasks.append(goal_task(px, py, goal[0], goal[1], p.goal_gain_per_s))
            return
        self._predecessor = self._last_pred
        if self._halt_since_s is None:
            self._halt_since_s = now_s
        if now_s - self._halt_since_s < p.agent_reconnect_timeout_s:
            self.role = Role.AGENT_HALTED
            self._target = None
            return
        if self.role is not Role.AGENT_RETURNING and self.outbound_end is None:
            self.link_losses += 1  # once per loss
            if not self._team_heard() or self.link_losses >= p.agent_max_link_losses:
                self._end_outbound("link_lost")  # no chain can bring it back: home
        self.role = Role.AGENT_RETURNING
        # back to where its predecessor was last heard, where the chain is; once there
        # (or once the outbound leg ended) by its own waypoints towards its start
        goal = None if self.outbound_end is not None else self.table.last_position(self._last_pred)
        if goal is not None and _hypot(goal[0] - px, goal[1] - py) <= p.waypoint_tolerance_m:
            self._end_outbound("link_lost")
            goal = None
        if goal is None:
            goal = self._route_target(px, py)
        self._target = goal
        if goal is not None:
            tasks.append(goal_task(px, py, goal[0], goal[1], p.goal_gain_per_s))

    def _route_target(self, px: float, py: float) -> tuple[float, float] | None:
        """The agent's next waypoint (m); notes ``goal_reached`` when the outbound leg
        is done."""
        goal = self.route.target(px, py)
        if self.outbound_end is None and not self.route.outbound and self.route.started:
            self.outbound_end = "goal_reached"
        return goal

    def _end_outbound(self, why: OutboundEnd) -> None:
        """End the outbound leg here (:meth:`WaypointRoute.turn_back`) for ``why``."""
        if self.outbound_end is None and self.route.turn_back():
            self.outbound_end = why

    def _robot(self, now_s: float, px: float, py: float, tasks: list[Task], out: list[Outgoing]) -> None:
        p = self.params
        path = self.path
        rx = path.last_rx_s
        on_path = rx is not None and now_s - rx <= p.path_timeout_s
        if not on_path and path.successor is not None:
            path.leave()
        if self.responder.assignment is not None:
            notice = self.responder.expire(now_s, on_path)
            if notice is not None:
                self._send(out, notice[0], notice[1])
        hop = self._hop_base
        table = self.table

        if on_path or self._lost:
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
            if self._lost:
                goal = self._lost_target
                arrived = goal is None or _hypot(goal[0] - px, goal[1] - py) <= p.waypoint_tolerance_m
                gave_up = now_s - self._lost_since_s > p.lost_timeout_s
                if (arrived or gave_up) and not on_path:
                    self._lost = False
                    self._lost_target = None
                else:
                    self.role = Role.LOST_PREDECESSOR
                    self._predecessor = self._last_pred
                    self._successor = self.path.successor
                    self._target = goal
                    if goal is not None:
                        way = self.prior.via((px, py), goal)
                        tasks.append(goal_task(px, py, way[0], way[1], p.goal_gain_per_s))
                    self._poll_help(now_s, px, py, None, None, out, on_path=False)
                    return

        if on_path:
            self.role = Role.ON_PATH
            pred = hop
            succ = self.path.successor
            self._predecessor = pred
            self._successor = succ
            pp = table.last_position(pred)
            sp = table.last_position(succ)
            if pp is not None and sp is not None:
                self._hold_task(px, py, pp, tasks, pred, now_s, self._quality(succ, now_s))
                self._bisector_tasks(px, py, pp, sp, tasks, self._balance(pred, succ, now_s))
            else:
                self._target = None
            self._poll_help(now_s, px, py, pp, sp, out, on_path=True)
            return

        self._predecessor = None
        self._successor = None
        self._poll_help(now_s, px, py, None, None, out, on_path=False)
        a = self.responder.assignment
        if a is not None:
            self.role = Role.HELPER
            if self.requester.state != "idle":  # a helper is not a relay: its own request ends
                notice = self.requester.cancel(now_s)
                if notice is not None:
                    self._send(out, notice[0], notice[1])
            # the live midpoint of the link; an end out of earshot (often a cut-off
            # agent) is taken where it was last seen, here or by the requester
            ap = table.last_position(a.a)
            bp = self.responder.far_end
            age = table.age_s(a.b, now_s)
            if bp is None or (age is not None and age < now_s - self.responder.assigned_s):
                bp = table.last_position(a.b)  # heard here since the assign: newer
            cur = self._agent_link(now_s) if self.agent_id in (a.a, a.b) else None
            if cur is not None:
                # the agent's link as it is now: since the request a relay may have
                # joined it, and a helper left at the old midpoint would offer the
                # routing daemon a route as short as the new one but at its range limit
                ap, bp = cur
            # the midpoint, or a corner that sees both ends
            goal = self.prior.relay_point(ap, bp) if ap is not None and bp is not None else (a.x_m, a.y_m)
            self._target = goal
            way = self.prior.via((px, py), goal)
            tasks.append(goal_task(px, py, way[0], way[1], p.goal_gain_per_s))
            return
        self.role = Role.OFF_PATH
        self._off_path(now_s, px, py, tasks)

    def _agent_cut_off(self, now_s: float) -> bool:
        """True if the agent beacons (fresh) that it lost its route to the base. With
        ``link_awareness: quality`` an off-path robot then stops placing itself on the
        agent's link (which names a predecessor the agent no longer reaches, so the
        robots would crowd round the agent in the corridor it must come back by) and
        closes up on the chain towards the base instead."""
        if not self._aware:
            return False
        b = self.table.fresh(self.agent_id, now_s)
        return b is not None and b.role in _CUT_ROLES

    def _agent_waits_on_me(self, now_s: float) -> bool:
        """The agent is this node's successor and beacons that it waits: it judged
        their link stretched (a little farther on its way, through the map's walls),
        so the link asks for help whatever this end measures of it."""
        if not self._aware or self._successor != self.agent_id:
            return False
        b = self.table.fresh(self.agent_id, now_s)
        return b is not None and b.role is Role.AGENT_WAITING

    def _length(self, a: tuple[float, float], b: tuple[float, float]) -> float:
        """A link's length (m) for the distance rules: the effective distance through
        the known map's walls (plain distance without a map or with
        ``link_awareness: distance``)."""
        return self.prior.effective_distance(a, b)

    def _quality(self, node: NodeId | None, now_s: float) -> float | None:
        """The measured quality of the link to ``node``: d_f * d_r of beacons, else
        olsrd's LQ * NLQ from ``link_obs``; None while neither has measured it (or with
        ``link_awareness: distance``)."""
        if not self._aware or node is None:
            return None
        q = self.links.quality(node, now_s)
        if q is None:  # not measured from beacons yet: the routing daemon's figure, if any
            o = self.link_obs.get(node)
            if o is not None and o.lq is not None and o.nlq is not None:
                q = o.lq * o.nlq
        return q

    def _upstream_quality(self, hop: NodeId | None, now_s: float) -> float:
        """The weakest measured link quality on ``hop``'s route to the base, as ``hop``
        beacons it (``Beacon.route_lq``): 1 where nothing is known (not heard, no
        quality awareness, or its route runs back through this node)."""
        b = self.table.fresh(hop, now_s) if self._aware else None
        if b is None or b.hop_to_base == self.node_id:
            return 1.0
        return b.route_lq / LQ_SCALE

    def _route_quality(self, now_s: float) -> float:
        """The weakest measured link quality on this node's route to the base: its own
        link to its first hop (1 until measured) and that hop's upstream figure; 1 at
        the base, 0 without a route."""
        if self.kind == "base":
            return 1.0
        hop = self._hop_base
        if hop is None:
            return 0.0
        q = self._quality(hop, now_s)
        up = self._upstream_quality(hop, now_s)
        return up if q is None else min(q, up)

    def _agent_link(self, now_s: float) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """Positions (m) of the agent's predecessor and of the agent, from the agent's
        fresh beacon (its predecessor field), or None if the agent is not heard, has no
        predecessor, names this node, or its predecessor was never heard here."""
        ab = self.table.fresh(self.agent_id, now_s)
        if ab is None or ab.predecessor is None or ab.predecessor == self.node_id:
            return None
        pp = self.table.last_position(ab.predecessor)
        return None if pp is None else (pp, (ab.x_m, ab.y_m))

    def _hold_task(self, px: float, py: float, pred: tuple[float, float], tasks: list[Task],
                   pred_id: NodeId | None = None, now_s: float = 0.0,
                   succ_q: float | None = None) -> None:
        """Farther than ``hold_fraction * r_max_m`` from the predecessor at ``pred`` (m)
        (effective distance: through the map's walls), or on a link to it
        (``pred_id``) measured below ``lq_hold``: back towards it, above everything
        else but avoidance. A relay that follows the agent would otherwise stretch its
        own link to the predecessor, and the chain would break where no helper waits.

        The task is the distance task ``sigma = |p - p_pred|``, ``J = r_hat^T``, with the
        desired distance the Euclidean length whose effective distance is the hold
        (``hold * d / d_eff``), or, on a weak measured link, 1 m closer than now
        (``quality hold``: it pulls the relay in until the link is measured good). Not
        when the successor's link (``succ_q``) measures no better: closing up would
        weaken the weaker link, and :meth:`_balance` places the relay between them."""
        p = self.params
        hold = p.hold_fraction * p.r_max_m
        d = _hypot(px - pred[0], py - pred[1])
        de = self._length((px, py), pred)
        at_hold = hold * d / max(de, 1e-9)  # the Euclidean length whose d_eff is the hold
        want, name = (at_hold, "hold") if de > hold else (math.inf, "")
        q = self._quality(pred_id, now_s)
        if q is not None and q < p.lq_hold and (succ_q is None or succ_q > q):
            closer = max(d - 1.0, 0.5 * at_hold)
            if closer < want:
                want, name = closer, "quality_hold"
        if want < d:
            tasks.append(distance_task(px, py, pred[0], pred[1], want, p.goal_gain_per_s, name=name))

    def _balance(self, pred: NodeId | None, succ: NodeId | None, now_s: float) -> float:
        """Where between its predecessor (0) and successor (1) an on-path relay stands:
        1/2, or, with both links measured, off the middle towards the weaker link's end
        by ``relay_balance_gain`` per unit of quality difference (at most
        ``relay_balance_max``). Shadowing makes two links of the same length measure
        differently; the shorter one gets the better of the two."""
        p = self.params
        qp = self._quality(pred, now_s)
        qs = self._quality(succ, now_s)
        if qp is None or qs is None or p.relay_balance_gain == 0.0:
            return 0.5
        shift = max(-p.relay_balance_max, min(p.relay_balance_max, p.relay_balance_gain * (qp - qs)))
        return 0.5 + round(shift * 20.0) / 20.0  # in steps of 0.05: noise does not make it wander

    def _bisector_tasks(self, px: float, py: float, p1: tuple[float, float], p2: tuple[float, float],
                        tasks: list[Task], share: float = 0.5) -> None:
        """Equal distance from ``p1`` and ``p2`` (priority 1), on their line (priority 2);
        when the known map makes the midpoint a poor relay (a wall between it and an
        end, or a line of sight grazing a corner), to the point of their bisector or the
        corner point :meth:`LinkPrior.relay_point` gives instead (the ``los_point`` goal
        task, ``J = I``). With ``share`` other than 1/2 (:meth:`_balance`), the line
        perpendicular to p1-p2 at that share of the way from ``p1`` replaces the
        bisector, in both cases."""
        p = self.params
        if _hypot(p1[0] - p2[0], p1[1] - p2[1]) < _MIN_SEPARATION_M:
            share = 0.5
        mid = share_point(p1, p2, share)
        spot = self.prior.relay_point(p1, p2, share)
        self._target = spot
        if spot != mid:
            way = self.prior.via((px, py), spot)
            tasks.append(goal_task(px, py, way[0], way[1], p.goal_gain_per_s, "los_point"))
            return
        if _hypot(p1[0] - p2[0], p1[1] - p2[1]) < _MIN_SEPARATION_M:
            tasks.append(goal_task(px, py, mid[0], mid[1], p.goal_gain_per_s))
            return
        tasks.append(equal_distance_task(px, py, p1[0], p1[1], p2[0], p2[1], p.equal_distance_gain_per_s,
                                         share=share))
        tasks.append(line_task(px, py, p1[0], p1[1], p2[0], p2[1], p.line_gain_per_s))

    def _off_path(self, now_s: float, px: float, py: float, tasks: list[Task]) -> None:
        """Stay connected and ready.

        With a route to the agent: equal distance from the policy's two references
        (``agent_link``: the agent and its predecessor while the agent is heard).
        Without one (the agent is cut off), or with the references unknown or the same
        node: hold position while there is a route to the base; without that either,
        back within ``help_fraction * r_max_m`` of the last first hop towards the base.
        The chain thus stays where the agent left it, which is where a cut-off agent
        comes back to.
        """
        p = self.params
        table = self.table
        me = self.node_id
        hop_base = self._hop_base
        if hop_base is not None:
            self._last_pred = hop_base
        if self._hop_agent is not None and not self._agent_cut_off(now_s):
            ra: NodeId | None = hop_base
            rb: NodeId | None = self._hop_agent
            if p.off_path_policy == "agent_link":
                link = self._agent_link(now_s)
                if link is not None:
                    self._bisector_tasks(px, py, link[0], link[1], tasks)
                    return
            elif p.off_path_policy == "base_first_node":
                first = self._first_node
                if first is not None and first != me and table.last_position(self.base_id) is not None:
                    ra, rb = self.base_id, first
            pa = table.last_position(ra)
            pb = table.last_position(rb)
            if pa is not None and pb is not None and ra != rb:
                hb = table.last_position(hop_base)
                if hb is not None:
                    self._hold_task(px, py, hb, tasks, hop_base, now_s)
                self._bisector_tasks(px, py, pa, pb, tasks)
                return
        self._target = (px, py)
        if hop_base is None:  # cut off from the base too: back within reach of the last first hop
            anchor = table.last_position(self._last_pred)
            reach = p.help_fraction * p.r_max_m
            if self._aware:  # the lost link may lie in a shadow at any length: close up
                reach *= p.cut_off_reach_fraction
            if anchor is not None and self._length((px, py), anchor) > reach:
                # effective distance: within reach behind a wall is out of radio range
                self._target = anchor
                if self.prior.sees((px, py), anchor):
                    tasks.append(distance_task(px, py, anchor[0], anchor[1], reach, p.goal_gain_per_s))
                else:
                    way = self.prior.via((px, py), anchor)
                    tasks.append(goal_task(px, py, way[0], way[1], p.goal_gain_per_s))

    def _poll_help(self, now_s: float, px: float, py: float, pp: tuple[float, float] | None,
                   sp: tuple[float, float] | None, out: list[Outgoing], on_path: bool) -> None:
        """Run the requester side: start a request on a stretched link, assign, release.

        ``pp``/``sp``: predecessor's and successor's positions (m) while on the path. Off
        the path a running request goes on: a robot is off the path mostly because the
        agent is cut off, and then the helper is what will reconnect it.
        """
        p = self.params
        req = self.requester
        me = (px, py)
        dp = self._length(me, pp) if pp is not None else 0.0
        ds = self._length(me, sp) if sp is not None else 0.0
        longest = max(dp, ds)
        limit = p.help_fraction * p.r_max_m
        # a link to the agent that broke lately (the agent said it was cut off) asks for
        # help at any length: walls, not distance, may be what breaks it; so does a
        # link measured weak
        qs = self._quality(self._successor, now_s) if sp is not None else None
        qp = self._quality(self._predecessor, now_s) if pp is not None else None
        # the predecessor's link asks only beyond the hold distance, which relays keep
        # (_hold_task), or, once measured, only below the quality hold: a helper waiting
        # at a link that is still good would never be routed through, and it is then
        # not free for the agent's link, the one that grows
        pred_weak = dp > p.hold_fraction * p.r_max_m if qp is None else qp < p.lq_hold
        # an agent waiting on this node asks for its link, unless that link measures
        # good and the predecessor's weak: the agent then waits on the weak link up
        # its path (Beacon.route_lq), and a helper belongs there
        weak = ((self._successor == self.agent_id and sp is not None
                 and now_s - self._agent_cut_s <= p.weak_link_memory_s)
                or (qs is not None and qs < p.lq_help)
                or (self._agent_waits_on_me(now_s) and (qs is None or not pred_weak)))
        if on_path and req.state == "idle" and (ds > limit or weak or pred_weak):
            # the successor's link first: it is nearer the agent
            rank = len(self.path.last_hops)
            if ds > limit or weak:
                other, op = self._successor, sp
            else:
                other, op, rank = self._predecessor, pp, rank + 1
            if other is not None and op is not None:
                nid = self.node_id
                cands = [e.beacon.sender for e in self.table.fresh_entries(now_s)
                         if e.beacon.role in _ASKABLE and e.beacon.sender not in
                         (nid, self.base_id, self.agent_id)]
                mid = self.prior.relay_point(me, op)
                for dest, msg in req.start(now_s, nid, other, mid, cands, rank):
                    self._send(out, dest, msg)
            return
        if req.state == "idle":
            return
        cur_mid: tuple[float, float] | None = None
        if req.link is not None:
            far = self.table.last_position(req.link[1])
            if far is not None:
                cur_mid = self.prior.relay_point(me, far)
                if not on_path:
                    longest = self._length(me, far)
            q = self._quality(req.link[1], now_s)
            if q is not None and q < p.lq_release:
                weak = True  # not released before the link is measured good again
        helper_b = self.table.fresh(req.helper, now_s)
        helper_on_path = helper_b is not None and helper_b.on_path
        res = req.poll(now_s, cur_mid, None if helper_b is None else helper_b.role, helper_on_path,
                       weak or longest > p.help_release_fraction * p.r_max_m)
        if res is not None:
            self._send(out, res[0], res[1])

    # --------------------------------------------------------------- snapshot

    def snapshot(self) -> dict[str, object]:
        """JSON-able state for ``manetd status``: role, neighbours with ages (s), path,
        predecessor/successor, help state, counters."""
        now = self._now_s
        neighbours = []
        links = self.links.snapshot(now)
        for e in self.table.fresh_entries(now):
            b = e.beacon
            link = links.get(b.sender, {})
            neighbours.append({"id": b.sender, "age_s": now - e.rx_s, "x_m": b.x_m, "y_m": b.y_m,
                               "role": b.role.name.lower(), "on_path": b.on_path,
                               "rx": link.get("rx"), "tx": link.get("tx"), "quality": link.get("quality"),
                               "etx": link.get("etx")})
        neighbours.sort(key=lambda n: str(n["id"]))
        path = self.path
        return {
            "node": self.node_id,
            "kind": self.kind,
            "time_s": now,
            "role": self.role.name.lower(),
            "on_path": self._on_path_flag(),
            "predecessor": self._predecessor,
            "successor": self._successor,
            "target": list(self._target) if self._target is not None else None,
            "velocity_mps": list(self._v),
            "hop_to_base": self._hop_base,
            "hop_to_agent": self._hop_agent,
            "neighbours": neighbours,
            "known_nodes": self.table.nodes(),
            "links": {"restarts": self.links.restarts, "duplicates": self.links.duplicates,
                      "forgotten": self.links.forgotten},
            "link_obs": {n: o.as_dict() for n, o in sorted(self.link_obs.items())},
            "path": {"seq": path.last_seq, "hops": list(path.last_hops),
                     "age_s": None if path.last_rx_s is None else now - path.last_rx_s},
            "help": {"requester": self.requester.snapshot(), "responder": self.responder.snapshot()},
            "waypoint_index": self.route.index if self.kind == "agent" else None,
            "avoidance_active": len(self.last_stack) - self._nominal_tasks,
            "bypasses": self.bypasses,
            "waits_timed_out": self.waits_timed_out,
            "outbound_end": self.outbound_end if self.kind == "agent" else None,
            "link_losses": self.link_losses,
            "dropped": dict(self.dropped),
            "sent": dict(self.sent),
        }


