"""The simulation loop: world, sensors, radio, routing, traffic and one Brain per node.

A thin loop; every tick of ``tick_s`` (s):

1. the radio model gives the delivery matrix from the true positions;
2. the routing model advances (hellos, TCs, expiries, tables);
3. the agent's telemetry packets due are forwarded hop by hop;
4. every node's :class:`~manetd.mission.brain.Brain` steps with its pose, its own
   routing view, the messages delivered to it, (robots and agent) the obstacles
   from its last laser scan through :func:`manetd.hw.obstacles.scan_to_obstacles`
   (all scans of the tick at once by :func:`~manetd.hw.obstacles.scans_to_obstacles`),
   the sector behind the laser filled from its recent scans by
   :class:`~manetd.hw.obstacle_memory.ObstacleMemory` (the same as compiled loops:
   :mod:`manetd.sim.obstacles`), and the routing model's link
   figures (``link_obs``: LQ, NLQ, ETX of its link entries with the ``etx`` metric,
   read every ``LINK_POLL_S`` as the daemon polls olsrd's jsoninfo; none with
   ``hop_count``), exactly as the daemon feeds it; its outbox goes on the air;
5. the point velocity passes the daemon's guard
   (:func:`manetd.control.guard.guard_velocity`: zero if not finite; a node whose
   latest scan is older than the scenario's ``control.laser_stale_s`` is blind, gets
   no obstacles and stops or creeps as ``control.blind`` says), becomes wheel speeds
   through :func:`manetd.control.unicycle.point_velocity_to_wheels` (as on a robot)
   and the world moves; nodes that are not mobile ignore the command.

Before t = 0 the routing model runs alone for ``warmup_s`` (daemons already up).

Faults (the scenario's ``faults:``, :mod:`manetd.sim.faults`) act at the start of a
tick: a killed node's Brain is not stepped (it neither sends nor hears; its wheels stop
``STOP_AFTER_KILL_S`` after its last command) and a new one takes over after
``restart_after_s``; a restarted routing daemon empties its table
(:meth:`~manetd.sim.routing.LinkStateRouting.restart`); mesh loss scales every
link's delivery ratio.

The pose a node's Brain gets (and maps its scan with) is the scenario's
``odometry.pose_source``: the true pose, dead reckoning or the line-feature EKF
(:class:`~manetd.sim.pose_sources.PoseSources`; the EKF's error figures are
``metrics.json`` key ``localization``). The run is built by :mod:`manetd.sim.build`
(random streams, radio, Brains) and measured by :mod:`manetd.sim.run_metrics`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from manetd.control.guard import guard_velocity, laser_state
from manetd.control.unicycle import point_velocity_to_wheels
from manetd.geometry import Obstacle, Pose
from manetd.mission.contract import BrainInputs, Decider
from manetd.mission.linkquality import NO_LINK_OBS, LinkObservation
from manetd.mission.messages import NodeId
from manetd.net.linkviews import olsr_observation
from manetd.sim.babel_routing import routing_model
from manetd.sim.build import (
    LASER_STREAM,
    RADIO_STREAM,
    ControllerFactory,
    brain_factory,
    make_radio,
    seed_streams,
)
from manetd.sim.collector import few_collections
from manetd.sim.faults import Fault, FaultSchedule, Wait, fault_target
from manetd.sim.laser import LaserModel
from manetd.sim.obstacles import sim_obstacle_memory
from manetd.sim.pose_sources import PoseSources
from manetd.sim.radio import links
from manetd.sim.run_metrics import Accumulators, run_metrics
from manetd.sim.scenario import LoadedScenario
from manetd.sim.trace import Trace
from manetd.sim.traffic import MessageBus, Telemetry
from manetd.sim.world import World

_new_tuple = tuple.__new__

STAGES = ("radio", "routing", "traffic", "laser", "obstacles", "brain", "metrics", "physics",
          "localization")
"""Stages of a tick timed in :attr:`Simulation.stage_s`: radio matrix, routing model,
telemetry and message delivery (``traffic``), ray casting (``laser``),
``scan_to_obstacles`` (``obstacles``), ``Brain.step`` (``brain``), metrics and trace,
physics, EKF prediction and update with the error figures (``localization``)."""


STOP_AFTER_KILL_S = 0.5
"""A killed daemon's wheels stop this long (s) after its last command: manetd's own
motor watchdog dies with it, the service's ``ExecStopPost`` stop command (systemd runs
it however the process ended) puts zero speed on the wire."""
LINK_POLL_S = 1.0
"""The routing model's link figures reach the Brains this often (s), as the daemon's
``LinkReader`` polls olsrd's jsoninfo."""


class Simulation:
    """One mission run of a loaded scenario; deterministic for a seed.

    Parameters
    ----------
    loaded:
        The validated scenario.
    seed:
        Overrides the scenario's seed.
    controller_factory:
        Builds each node's decision core (a :class:`~manetd.mission.contract.Decider`);
        default :class:`~manetd.mission.brain.Brain`.
    """

    def __init__(self, loaded: LoadedScenario, seed: int | None = None,
                 controller_factory: ControllerFactory | None = None) -> None:
        scn = loaded.scenario
        self.loaded = loaded
        self.scenario = scn
        self.seed = scn.seed if seed is None else seed
        rngs = seed_streams(self.seed)
        self.ids = scn.node_ids
        self.base_i = 0
        self.agent_i = len(self.ids) - 1
        self.kinds = ("base", *("robot" for _ in scn.robots), "agent")
        poses = scn.start_poses()
        mobile = scn.mobile_ids
        walls = loaded.world_map.walls
        laser = LaserModel(noise_m=scn.laser.noise_m, rng=rngs[LASER_STREAM])
        self.world = World(walls, poses, mobile, scn.body, laser)
        self.radio = make_radio(scn.radio, walls, rngs[RADIO_STREAM])
        self.min_quality = scn.radio.min_quality
        self.routing = routing_model(self.ids, scn.routing, rngs[1], start_s=-scn.warmup_s, radio=scn.radio)
        self.bus = MessageBus(self.ids, rngs[0], scn.radio.min_quality, scn.radio.mac_retries)
        self.telemetry = Telemetry(self.agent_i, self.base_i, scn.traffic.telemetry_rate_hz, rngs[2],
                                   scn.radio.min_quality, scn.radio.mac_retries,
                                   scn.traffic.hop_limit)
        self._factory = controller_factory if controller_factory is not None else brain_factory(walls)
        self.controllers = [self._new_controller(i) for i in range(len(self.ids))]
        self.faults = FaultSchedule(scn.faults)
        self.faults_done: list[dict[str, Any]] = []
        """Every fault applied: time (s), action, node, whether it was on the path."""
        self._dead_until = [-math.inf for _ in self.ids]
        """Mission time (s) at which a killed node's daemon starts again."""
        self._last_command_s = [0.0 for _ in self.ids]
        self._mesh_keep = 1.0
        """Fraction of frames the mesh delivers on top of the radio (``mesh_loss``)."""
        self.mobile_idx = [self.world.index[m] for m in mobile]
        self._mobile: list[bool] = self.world.mobile.tolist()
        self._sensing = [k != "base" for k in self.kinds]
        self._scanners = [i for i in range(len(self.ids)) if self._sensing[i] and self._mobile[i]]
        """The nodes whose laser the Brain reads (mobile, not the base)."""
        self.pose_sources = PoseSources(loaded, self.seed, self.world, self._scanners, rngs[4])
        self.odometry = self.pose_sources.odometry
        self.localizers = self.pose_sources.localizers
        self._init_sensing()
        self.trace = Trace(self.ids, self.kinds)
        self._next_trace_s = 0.0
        self.acc = Accumulators()
        self.roles: list[int] = [0 for _ in self.ids]
        self.on_path: list[bool] = [False for _ in self.ids]
        self.now_s = 0.0
        self.tick = 0
        self.wall_time_s = 0.0
        self._warm = False
        self.stage_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        """Wall time (s) spent in each stage of :meth:`step` so far."""

    def _init_sensing(self) -> None:
        """What each node senses: its laser's schedule, the obstacles of its latest
        scan, the memory of its recent scans, its routing model's link figures."""
        scn = self.scenario
        self._obstacles: list[Sequence[Obstacle]] = [() for _ in self.ids]
        self._link_obs: list[Mapping[NodeId, LinkObservation]] = [NO_LINK_OBS for _ in self.ids]
        self._next_link_poll_s = -math.inf
        self._obstacle_range_m = scn.laser.obstacle_range_m
        # what each robot's recent scans saw, for its laser's blind sector (as the daemon)
        self._memory = sim_obstacle_memory(len(self.ids), self._obstacle_range_m)
        # Without the EKF the only reader of a scan is scan_to_obstacles, which drops
        # returns past the obstacle range: cast only as far (plus 10 noise std, so a
        # return that noise brings inside the range is still cast). The EKF reads it all.
        self._cast_reach_m = (None if self.localizers
                              else self._obstacle_range_m + 10.0 * scn.laser.noise_m + 1e-3)
        self._next_scan = [0.0 for _ in self.ids]
        self._scan_s: list[float | None] = [None for _ in self.ids]
        """When each node's latest scan was taken (s; None: none yet)."""
        self.scans = 0
        """Laser scans cast so far."""

    # ------------------------------------------------------------------------------
    def warm_up(self, progress: Callable[[float, float], None] | None = None) -> None:
        """Run the routing model alone from ``-warmup_s`` to 0 (daemons already up);
        ``progress(now_s, duration_s)`` (``now_s`` < 0) is called every tick."""
        if self._warm:
            return
        self._warm = True
        dt = self.scenario.tick_s
        k = math.ceil(self.scenario.warmup_s / dt)
        for j in range(k, 0, -1):
            if progress is not None:
                progress(-j * dt, self.scenario.duration_s)
            q = self.radio.quality(self.world.xy)
            self.routing.step(-j * dt, q)

    def step(self) -> None:
        """Advance one tick. Wall time per stage accumulates in :attr:`stage_s`."""
        clock = time.perf_counter
        st = self.stage_s
        t0 = clock()
        dt = self.scenario.tick_s
        now = self.tick * dt
        self.now_s = now
        if self.faults.pending or self.faults_done:
            self._apply_faults(now)
        q = self.radio.quality(self.world.xy)
        if self._mesh_keep < 1.0:
            q = q * self._mesh_keep
        t1 = clock()
        self.routing.step(now, q)
        t2 = clock()
        self.telemetry.step(now, self.routing, q)
        self.bus.begin_tick(q)
        t3 = clock()
        st["radio"] += t1 - t0
        st["routing"] += t2 - t1
        st["traffic"] += t3 - t2
        poses = self._sense(now)
        self._poll_links(now)
        self._step_nodes(now, poses)
        t4 = clock()
        self.bus.deliver()
        self._measure(now, q)
        t5 = clock()
        self.world.step(dt)
        self.pose_sources.moved(self.mobile_idx, dt)
        t_loc = clock()
        self.pose_sources.track(self.tick, dt)
        self.tick += 1
        t6 = clock()
        st["metrics"] += t5 - t4
        st["physics"] += t_loc - t5
        st["localization"] += t6 - t_loc

    def _sense(self, now: float) -> list[Pose]:
        """The laser scans due at ``now`` (s): cast, taken by the EKF, mapped to
        obstacles; returns the pose every node believes it has after the EKF took them."""
        clock = time.perf_counter
        st = self.stage_s
        world = self.world
        due = [i for i in self._scanners if now + 1e-9 >= self._next_scan[i]]
        if due:
            ta = clock()
            scans = world.scan_indices(due, self._cast_reach_m)
            st["laser"] += clock() - ta
            self.scans += len(due)
            if self.localizers:
                ta = clock()
                self.pose_sources.take_scans(due, scans, world.laser.angles_rad)
                st["localization"] += clock() - ta
        poses = self.pose_sources.poses()  # after the EKF took the scans: what each node believes
        if due:
            ta = clock()
            # each robot maps its scan with its own pose estimate, its blind sector
            # filled from its recent scans, as the daemon does (all scans in one pass)
            found = self._memory.obstacles(due, scans, world.laser.angles_rad,
                                           [poses[i] for i in due], now)
            laser_period = self.scenario.laser.period_s
            for k, i in enumerate(due):
                self._next_scan[i] = now + laser_period
                self._scan_s[i] = now
                self._obstacles[i] = found[k]
            st["obstacles"] += clock() - ta
        return poses

    def _poll_links(self, now: float) -> None:
        """Every node's link figures from the routing model, every :data:`LINK_POLL_S`."""
        if now + 1e-9 >= self._next_link_poll_s:
            self._next_link_poll_s = now + LINK_POLL_S
            routes = self.routing
            self._link_obs = [{n: olsr_observation(*f) for n, f in routes.link_quality(nid).items()}
                              or NO_LINK_OBS for nid in self.ids]

    def _step_nodes(self, now: float, poses: Sequence[Pose]) -> None:
        """Step every live node's Brain at ``now`` (s) with what it believes and
        hears; its outbox goes on the air, its guarded velocity to its wheels."""
        clock = time.perf_counter
        st = self.stage_s
        world = self.world
        drive = self.scenario.body.drive
        routes = self.routing
        bus = self.bus
        guard = self.scenario.control
        sensing = self._sensing
        for i, ctl in enumerate(self.controllers):
            nid = self.ids[i]
            pose = poses[i]
            if now < self._dead_until[i]:  # killed: no Brain, no messages
                bus.take(i)
                if self._mobile[i] and now - self._last_command_s[i] >= STOP_AFTER_KILL_S - 1e-9:
                    world.set_wheels(nid, 0.0, 0.0)
                continue
            # as the daemon: a blind node gets no obstacles and does not drive blind
            sees = not sensing[i] or laser_state(now, self._scan_s[i], guard.laser_stale_s) == "fresh"
            ta = clock()
            obstacles = self._obstacles[i] if sees else ()  # BrainInputs(...) below without its __new__
            out = ctl.step(now, _new_tuple(BrainInputs, (pose, routes.route_view(nid), bus.take(i), obstacles,
                                                         self._link_obs[i])))
            tb = clock()
            st["brain"] += tb - ta
            bus.send(i, out.outbox)
            self.roles[i] = int(out.role)
            self.on_path[i] = out.on_path
            self.acc.help_requests[nid] = out.help_requests_sent
            if self._mobile[i]:
                vx, vy, _, _ = guard_velocity(out.vx_mps, out.vy_mps, sees, guard)
                left, right = point_velocity_to_wheels(vx, vy, pose.theta_rad, drive)
                world.set_wheels(nid, left, right)
                self._last_command_s[i] = now
            st["traffic"] += clock() - tb

    def _new_controller(self, i: int) -> Decider:
        """A fresh decision core for node ``i`` (at the start, and when its daemon
        restarts after ``kill_manetd``: nothing of the old one survives)."""
        scn = self.scenario
        kind = self.kinds[i]
        # the Brain itself comes back by the same waypoints: give it the way out only
        return self._factory(self.ids[i], kind, scn.base.id, scn.agent.id, self.loaded.brain_params,
                             scn.agent.waypoints if kind == "agent" else ())

    def _apply_faults(self, now: float) -> None:
        """Start the faults due at ``now`` (s) and restart the daemons whose time came."""
        for i, until in enumerate(self._dead_until):
            if until <= now and until > -math.inf:
                self._dead_until[i] = -math.inf
                self.controllers[i] = self._new_controller(i)
                self._memory.forget(i)
        robots = [r.id for r in self.scenario.robots]

        def on_path_robot() -> str | None:
            return next((r for r in robots if self.on_path[self.world.index[r]]), None)

        def agent_hop() -> str | None:
            h = self.routing.first_hop_index(self.agent_i, self.base_i)
            return self.ids[h] if h >= 0 else None

        def target(f: Fault) -> str | Wait | None:
            return fault_target(f, now, robots, on_path_robot, agent_hop)

        for f, node in self.faults.due(now, target):
            rec: dict[str, Any] = {"at_s": round(now, 3), "action": f.action, "node": node}
            if node is not None:
                i = self.world.index[node]
                rec["node_on_path"] = self.on_path[i]
            if f.action == "kill_manetd":
                assert node is not None
                self._dead_until[self.world.index[node]] = now + max(f.restart_after_s, 1e-9)
                self.on_path[self.world.index[node]] = False
            elif f.action == "restart_routing":
                assert node is not None
                self.routing.restart(node, now)
            elif f.action == "mesh_loss":
                self._mesh_keep = 1.0 - f.loss
                rec["loss"] = f.loss
            else:
                self._mesh_keep = 1.0
            self.faults_done.append(rec)

    def _measure(self, now: float, q: np.ndarray[Any, np.dtype[np.float64]]) -> None:
        acc = self.acc
        w = self.world
        d = w.distance(self.ids[self.agent_i], self.ids[self.base_i])
        acc.agent_distance_m.append(d)
        gaps = w.clearances().tolist()  # a few nodes: Python's min beats a numpy gather and reduce
        gap = min([gaps[i] for i in self.mobile_idx]) if self.mobile_idx else None
        acc.add(d, self.bus.connected(self.agent_i, self.base_i),
                bool(self.routing.next_hop[self.agent_i, self.base_i] >= 0), gap)
        if now + 1e-9 >= self._next_trace_s:
            self._next_trace_s = now + self.scenario.trace_period_s
            rt = self.routing
            self.trace.record(now, w.state, self.roles, self.on_path, links(q, self.min_quality),
                              rt.next_hop[:, self.base_i], rt.next_hop[:, self.agent_i],
                              rt.hops[:, self.base_i])

    def run(self, progress: Callable[[float, float], None] | None = None) -> dict[str, Any]:
        """Run to the scenario's duration; ``progress(now_s, duration_s)`` is called
        every tick, warm-up included (``now_s`` < 0; the callee throttles). Returns
        :meth:`metrics`."""
        t0 = time.perf_counter()
        self.warm_up(progress)
        scn = self.scenario
        n = round(scn.duration_s / scn.tick_s)
        with few_collections():
            while self.tick < n:
                self.step()
                if progress is not None:
                    progress(self.tick * scn.tick_s, scn.duration_s)
        self.wall_time_s = time.perf_counter() - t0
        return self.metrics()

    def metrics(self) -> dict[str, Any]:
        """The ``metrics.json`` contract (see README "Scenario files";
        :func:`~manetd.sim.run_metrics.run_metrics`)."""
        return run_metrics(self)

