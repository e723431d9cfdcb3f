"""``Brain.step(now, inputs) -> outputs``: one node's mission decisions, sans-IO.

The daemon, the simulator and the testbed call :meth:`Brain.step` at the control
rate with the time (s, any monotonic clock), the pose, the routing view, the
messages received since the last call and the obstacles seen. It returns the point
velocity (m/s, world frame, saturated to ``v_max_mps``) and the messages to send.
No I/O, no clock, no randomness: the same inputs give the same outputs.

:class:`Brain` holds the state every behaviour shares (role, predecessor,
successor, target, the neighbour and link tables, path membership, the help
protocol), takes the inbox (:mod:`manetd.mission.inbox`), sends the beacon and
delegates the decisions by role (DESIGN.md "Roles", the finite state system):

- base: stationary, beacons only;
- agent: :mod:`manetd.mission.agent` (out along its waypoints and back, waiting for
  relays);
- robot: :mod:`manetd.mission.relay` (on the path, helper, lost predecessor, off the
  path).

Obstacle avoidance (laser obstacles) and collision avoidance (neighbours' beacon
positions) are always on top: :func:`manetd.control.avoidance.nsb_with_avoidance_stack`
with the laser obstacles (``wall_*`` settings) and the neighbours' positions as point
obstacles (``robot_*`` settings); a node that avoidance holds still steps aside
(:mod:`manetd.mission.stuck`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Literal, NamedTuple

from manetd.control.avoidance import AvoidanceParams, nsb_with_avoidance_stack
from manetd.control.tasks import Task
from manetd.control.unicycle import saturate
from manetd.fixedrate import FixedRate
from manetd.geometry import Obstacle, Pose
from manetd.mission.agent import AgentBehaviour, OutboundEnd
from manetd.mission.help import HelpRequester, HelpResponder
from manetd.mission.inbox import take_inbox
from manetd.mission.linkprior import LinkPrior, Segment
from manetd.mission.linkquality import NO_LINK_OBS, LinkObservation, LinkQualityTable
from manetd.mission.linkview import LinkView
from manetd.mission.messages import BEACON_SEQ_MODULUS, LQ_SCALE, Beacon, Message, NodeId
from manetd.mission.neighbours import NeighbourTable
from manetd.mission.params import BrainParams
from manetd.mission.path import PathMembership
from manetd.mission.relay import RelayBehaviour
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.mission.stuck import StuckWatch
from manetd.mission.waypoints import WaypointRoute

__all__ = ["Brain", "BrainInputs", "BrainOutputs", "NodeKind", "OutboundEnd", "Outgoing"]

NodeKind = Literal["base", "agent", "robot"]

_isfinite = math.isfinite
_new_tuple = tuple.__new__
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


_STOPPED_ROLES = (Role.AGENT_HALTED, Role.AGENT_WAITING)
"""Agent roles that stand still (no velocity, no avoidance), but for a waiting agent
backing off on a link measured below ``agent_backoff_lq``."""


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
        _check(node_id, kind, base_id, agent_id, params, waypoints)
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
        self.aware = params.link_awareness == "quality"
        """``link_awareness: quality``: links are judged by measured quality and the map."""
        self.prior = LinkPrior(walls if self.aware else (), params.prior_wall_loss_db,
                               params.prior_path_loss_exponent, params.relay_corner_offset_m,
                               params.relay_los_margin_m, params.relay_wall_clearance_m)
        """The known map's walls as a link prior (none with ``link_awareness: distance``)."""
        self.links = LinkQualityTable(node_id, params.beacon_period_s, params.lq_window,
                                      params.lq_min_beacons, params.max_known_nodes,
                                      params.lq_reports_per_beacon)
        """Link quality to each neighbour, both directions (``manetd.mission.linkquality``)."""
        self.dropped: dict[str, int] = {}
        """Messages or inputs rejected, by reason (counters)."""
        self.lv = LinkView(node_id, self.aware, self.prior, self.links, self.table,
                           params.max_known_nodes, self.drop)
        """Link lengths and measured qualities, and the tick's ``link_obs``."""
        self.path = PathMembership(node_id, agent_id, params.path_timeout_s, params.max_path_hops)
        self.requester = HelpRequester(node_id, params)
        self.responder = HelpResponder(node_id, agent_id, params)
        self.role = {"base": Role.BASE, "agent": Role.AGENT, "robot": Role.OFF_PATH}[kind]
        self.predecessor: NodeId | None = None
        self.successor: NodeId | None = None
        self.target: tuple[float, float] | None = None
        """Where the active behaviour wants to go (m), None if nowhere."""
        self.hop_base: NodeId | None = None
        """The tick's first hop towards the base (None: no route, or through this node)."""
        self.hop_agent: NodeId | None = None
        """The tick's first hop towards the agent."""
        self.first_node: NodeId | None = None
        """The path node next to the base, as its beacons say."""
        self.agent_cut_s = -math.inf
        """When (s) the agent last beaconed that its route to the base broke."""
        self.last_stack: Sequence[Task] = ()
        """The NSB task stack of the last tick, active avoidance tasks first (for plots
        and the benchmark)."""
        self.agent = AgentBehaviour(self, WaypointRoute(waypoints, params.waypoint_tolerance_m))
        self.relay = RelayBehaviour(self)
        self.stuck = StuckWatch(params)
        self._sent: dict[type, int] = {}
        self._beacon_rate = FixedRate(params.beacon_period_s, -math.inf)
        self._next_beacon_s = -math.inf
        self._beacon_seq = 0
        self._now_s = 0.0
        self._v = (0.0, 0.0)
        self._nominal_tasks = 0

    # ------------------------------------------------------------------ helpers

    def drop(self, reason: str) -> None:
        """Count one rejected message or input under ``reason``."""
        self.dropped[reason] = self.dropped.get(reason, 0) + 1

    def send(self, out: list[Outgoing], dest: NodeId | None, msg: Message) -> None:
        """Queue ``msg`` to ``dest`` (None: every one-hop neighbour) and count it."""
        out.append(_new_tuple(Outgoing, (dest, msg)))  # Outgoing(dest, msg), one frame less
        sent = self._sent
        cls = type(msg)
        sent[cls] = sent.get(cls, 0) + 1

    @property
    def sent(self) -> dict[str, int]:
        """Messages sent, by type name (counters)."""
        return {cls.__name__: n for cls, n in self._sent.items()}

    @property
    def link_obs(self) -> Mapping[NodeId, LinkObservation]:
        """The last tick's routing daemon and radio view of each neighbour's link."""
        return self.lv.link_obs

    @property
    def route(self) -> WaypointRoute:
        """The agent's waypoints and where it is along them."""
        return self.agent.route

    @property
    def outbound_end(self) -> OutboundEnd | None:
        """Why the agent's outbound leg ended (None while it is still going out)."""
        return self.agent.outbound_end

    @property
    def waits_timed_out(self) -> int:
        """Times the agent waited ``agent_wait_timeout_s`` for a relay in vain."""
        return self.agent.waits_timed_out

    @property
    def link_losses(self) -> int:
        """Times the agent lost its route to the base on its outbound leg."""
        return self.agent.link_losses

    @property
    def bypasses(self) -> int:
        """Times the node stepped aside after being held still by avoidance."""
        return self.stuck.bypasses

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
        self.hop_base = None if hop == me else hop  # a route through oneself is no route
        hop = routes.first_hop(self.agent_id) if self.kind != "agent" else None
        self.hop_agent = None if hop == me else hop

        obs = inputs.link_obs
        lv = self.lv
        if obs:
            lv.take_obs(obs)
        elif lv.link_obs:
            lv.link_obs = NO_LINK_OBS
        if inputs.inbox:
            take_inbox(self, inputs.inbox, now_s, px, py, out)

        tasks: list[Task] = []
        if not pose_ok:
            self.drop("bad_pose")
            self.target = None
            if self.kind == "robot" and not self.path.on_path(now_s) and self.role is Role.ON_PATH:
                self.role = Role.OFF_PATH  # without a usable pose: still; membership still ages
        elif self.kind == "base":
            self.target = None
        elif self.kind == "agent":
            self.agent.step(now_s, px, py, tasks, out, routes)
        else:
            self.relay.step(now_s, px, py, tasks, out)

        vx = vy = 0.0
        self.last_stack = tasks
        n_tasks = len(tasks)
        if pose_ok and self.kind != "base" and (self.role not in _STOPPED_ROLES or tasks):
            vx, vy, n_tasks = self._velocity(now_s, px, py, tasks, inputs.obstacles)
        self._v = (vx, vy)
        self._nominal_tasks = n_tasks
        on_path = self._on_path_flag()
        if pose_ok and now_s + _SLACK >= self._next_beacon_s:
            self._beacon(now_s, pose, vx, vy, on_path, out)
        # BrainOutputs(...) without the named tuple's Python-level __new__ frame
        return _new_tuple(BrainOutputs, (vx, vy, tuple(out), self.role, on_path, self.predecessor,
                                         self.successor, self.target, self.requester.requests_sent))

    def _velocity(self, now_s: float, px: float, py: float, tasks: list[Task],
                  obstacles: Sequence[Obstacle]) -> tuple[float, float, int]:
        """The point velocity (m/s) of ``tasks`` under avoidance, saturated, and the
        number of own tasks solved (a bypass replaces them, see :mod:`stuck`)."""
        stuck = self.stuck
        try:
            if now_s < stuck.bypass_until_s:  # stepping aside
                tasks = [stuck.bypass_task(px, py)]
            robots = self.table.fresh_positions(now_s)
            vx, vy, self.last_stack = nsb_with_avoidance_stack(
                px, py, tasks, obstacles, self._wall_avoid, robots, self._robot_avoid)
            vx, vy = saturate(vx, vy, self.params.v_max_mps)
            stuck.watch(now_s, px, py, vx, vy, len(tasks), len(self.last_stack), self.target,
                        obstacles, robots)
            if self.kind == "robot" and self.prior.walls and (vx or vy) and self.relay.leaves_sight(
                    px, py, vx, vy):
                vx = vy = 0.0
        except (ValueError, ArithmeticError):
            self.drop("control_error")
            vx = vy = 0.0
        return vx, vy, len(tasks)

    def _beacon(self, now_s: float, pose: Pose, vx: float, vy: float, on_path: bool,
                out: list[Outgoing]) -> None:
        """Send this tick's beacon (velocity (vx, vy), m/s) and set the next deadline."""
        self._next_beacon_s = self._beacon_rate.fired(now_s, _SLACK)
        lq_ids, lq_rx = self.links.estimates(now_s)
        route_q = 1.0 if self.kind == "base" else self.lv.route_quality(self.hop_base, now_s)
        self.send(out, None, Beacon(self.node_id, now_s, pose.x_m, pose.y_m, pose.theta_rad, vx, vy,
                                    self.role, on_path, self.predecessor, self.successor,
                                    self.hop_base, self.hop_agent, self._beacon_seq, lq_ids, lq_rx,
                                    round(route_q * LQ_SCALE)))
        self._beacon_seq = (self._beacon_seq + 1) % BEACON_SEQ_MODULUS

    def _on_path_flag(self) -> bool:
        if self.kind == "agent":
            return self.hop_base is not None
        if self.kind == "robot":
            return self.role in (Role.ON_PATH, Role.LOST_PREDECESSOR)
        return False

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
            "predecessor": self.predecessor,
            "successor": self.successor,
            "target": list(self.target) if self.target is not None else None,
            "velocity_mps": list(self._v),
            "hop_to_base": self.hop_base,
            "hop_to_agent": self.hop_agent,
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


def _check(node_id: NodeId, kind: str, base_id: NodeId, agent_id: NodeId, params: BrainParams,
           waypoints: Sequence[tuple[float, float]]) -> None:
    """Raise ValueError naming what is wrong with a Brain's arguments."""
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
