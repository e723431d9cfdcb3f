"""One testbed run: namespaces, links, the routing daemon (olsrd or babeld), the
world, ``manetd`` per node, the agent's telemetry and the base's logger, in real time.

:class:`TestbedRun` is a context manager; :meth:`TestbedRun.start` brings the run
up in this order: the mesh (:class:`~manetd.testbed.netns.Mesh`, recorded before
each creation), the link emulator with the radio model's delivery ratios, the
routing daemon (:class:`~manetd.testbed.routingd.RoutingDaemons`: the scenario's
``routing.daemon`` unless :attr:`RunOptions.daemon` says otherwise) in every
namespace (until the agent and every robot have a route to the base, or
``warmup_timeout_s``), ``manet-lossd`` in the base's namespace, ``manetd run`` in
every node's namespace (base, robots, then the agent; until every status socket
answers) and ``manet-telemetry`` in the agent's. Mission time 0 is when the
telemetry starts.

:meth:`TestbedRun.run_until` is the real-time loop: physics at ``physics_hz``
(>= 20 Hz), link emulation at ``links_hz`` (>= 10 Hz; nft only when a quantised
loss changed), faults at their mission times, the trace every ``trace_period_s``,
process exits collected every 0.5 s. The daemons' status (role, path, first hops)
comes from a poller thread on their status sockets.

:meth:`TestbedRun.finish` stops telemetry, logger, daemons and routing daemons
(SIGTERM by pid), reads the logger's database, and returns the metrics (the simulator's keys,
see :data:`manetd.sim.report.METRIC_KEYS`, plus the testbed's own).
:meth:`TestbedRun.close` tears everything down; idempotent, also on failure.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from manetd.geometry import Pose, wrap_angle
from manetd.sim.faults import Fault, FaultSchedule, Wait, fault_target
from manetd.sim.scenario import LoadedScenario
from manetd.sim.trace import Trace
from manetd.sim.tracemetrics import status_row, trace_metrics
from manetd.telemetry.missionloss import MissionLoss, mission_loss
from manetd.testbed.babel import babeld_smoothing_s
from manetd.testbed.configgen import daemon_config, node_kind, write_config, write_team_key
from manetd.testbed.linkemu import LinkEmulator
from manetd.testbed.netns import Mesh, TestbedError
from manetd.testbed.procs import Exit, ManagedProcess
from manetd.testbed.routingd import DaemonName, RoutingDaemons
from manetd.testbed.run_options import RunOptions
from manetd.testbed.status_poller import StatusPoller, help_requests_made
from manetd.testbed.world import TestbedWorld

Pair = tuple[str, str]
TELEMETRY_PORT = 5005
RESTART_TRUTH_WINDOW_S = 0.2
"""How far back (s) a restarted daemon's first pose is compared with the truth: four
control ticks at 20 Hz (its pose is its last tick's, the answer a little later)."""


@dataclass
class Accum:
    """Running figures of the mission (true world, link graph, daemons' status)."""

    min_clearance_m: float = math.inf
    max_agent_distance_m: float = 0.0
    """The agent's farthest true distance from the base (m) over every physics step
    of the mission (the trace's 0.2 s samples miss the turn at its far end)."""
    physics_steps: int = 0
    link_checks: int = 0
    max_step_s: float = 0.0
    faults_done: list[dict[str, Any]] = field(default_factory=list)


class TestbedRun:
    """One run of ``loaded`` in namespaces; see the module docstring."""

    def __init__(self, loaded: LoadedScenario, seed: int | None = None,
                 options: RunOptions | None = None) -> None:
        self.loaded = loaded
        self.scn = loaded.scenario
        self.seed = self.scn.seed if seed is None else seed
        self.opt = options or RunOptions()
        self.ids = list(self.scn.node_ids)
        self.index = {n: i for i, n in enumerate(self.ids)}
        self.kinds = tuple(node_kind(loaded, n) for n in self.ids)
        self.base = self.scn.base.id
        self.agent = self.scn.agent.id
        self.work = Path(tempfile.mkdtemp(prefix="mtb-", dir="/tmp"))
        """Short path (Unix socket names): configs, logs, status sockets, ptys, database."""
        self.logs = self.work / "logs"
        self.logs.mkdir()
        self.db = self.work / "loss.sqlite"
        self.mesh: Mesh | None = None
        self.emu: LinkEmulator | None = None
        self.world: TestbedWorld | None = None
        self.poller: StatusPoller | None = None
        self.daemon: DaemonName = self.opt.daemon or self.scn.routing.daemon
        self.routingd: RoutingDaemons | None = None
        self.routing: dict[str, ManagedProcess] = {}
        """Each node's routing daemon process (``olsrd-NODE`` or ``babeld-NODE``)."""
        self.routing_binary = ""
        self.manetd: dict[str, ManagedProcess] = {}
        self.lossd: ManagedProcess | None = None
        self.telemetry: ManagedProcess | None = None
        self.view: ManagedProcess | None = None
        """``manetd view`` in the base's namespace (the live team view, on its loopback)."""
        self.blocked: set[frozenset[str]] = set()
        self.extra_loss = 0.0
        self.trace = Trace(tuple(self.ids), self.kinds)
        self.acc = Accum()
        self.t0: float | None = None
        self.wall_start = time.monotonic()
        self.unexpected_exits: list[tuple[str, Exit]] = []
        self._pending: list[tuple[float, Callable[[], None]]] = []
        self._restarted: dict[str, tuple[dict[str, Any], int | None]] = {}
        """Killed daemons whose successor's first status is awaited: (fault record, old pid)."""
        self._restart_truths: dict[str, list[tuple[float, Pose]]] = {}
        """Their robots' true poses (monotonic s, pose) over the last RESTART_TRUTH_WINDOW_S."""
        self.faults = FaultSchedule(self.opt.faults or self.scn.faults)
        """The run options' faults, else the scenario's (:mod:`manetd.sim.faults`)."""
        self._next_trace = 0.0
        self._last_step: float | None = None
        self._next_links = 0.0
        self._next_health = 0.0
        self._next_progress = 0.0
        self._finished_at: float | None = None
        self._route_index = 0
        self.delivery: dict[Pair, float] = {}
        self.summary: dict[str, Any] | None = None
        self.loss: MissionLoss | None = None
        self._closed = False

    # -- context manager ----------------------------------------------------------------
    def __enter__(self) -> TestbedRun:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- bring-up ---------------------------------------------------------------------
    @property
    def mission_s(self) -> float:
        """Mission time (s) since the telemetry started; negative before."""
        return -1.0 if self.t0 is None else time.monotonic() - self.t0

    @property
    def duration_s(self) -> float:
        return self.opt.duration_s if self.opt.duration_s is not None else self.scn.duration_s

    def _proc(self, name: str, ns_node: str | None, cmd: list[str]) -> ManagedProcess:
        assert self.mesh is not None
        p = ManagedProcess(name=name, cmd=cmd, log_path=self.logs / f"{name}.log",
                           record=self.mesh.record,
                           ns=self.mesh.ns(ns_node) if ns_node is not None else None)
        return p

    def _start(self, p: ManagedProcess) -> None:
        p.start()

    @property
    def all_pids(self) -> list[int]:
        """Every pid this run started (for the leftover check)."""
        return [pid for p in self._procs() for pid in p.started_pids]

    def start(self) -> None:
        """Bring the whole run up (see the module docstring); on failure the caller's
        :meth:`close` (or the context manager) tears down what exists."""
        scn = self.scn
        self.mesh = Mesh.create(self.ids, state_dir=self.opt.state_dir, prefix=self.opt.prefix)
        self.world = TestbedWorld(self.loaded, self.work / "dev", seed=self.seed)
        self.emu = LinkEmulator(self.mesh, mac_retries=scn.radio.mac_retries)
        self._apply_links()
        self.routingd = RoutingDaemons(self.daemon, self.mesh, self.work, self.logs, scn.routing,
                                       self.opt.hello_interval_s, self.opt.olsrd_conf,
                                       babeld_smoothing_s(scn.radio))
        self.routing_binary = self.routingd.binary  # missing: the error names it and how to build it
        for n in self.ids:
            self.routing[n] = self._proc(f"{self.daemon}-{n}", n, self.routingd.command(n))
            self._start(self.routing[n])
        self._wait_routes()
        telemetry_key = write_team_key(self.work / "telemetry.key")  # the agent's and the base's
        self.lossd = self._proc("lossd", self.base, [
            sys.executable, "-m", "manetd.telemetry.lossd", "--db", str(self.db),
            "--listen", self.mesh.address(self.base), "--port", str(TELEMETRY_PORT),
            "--quiet", "--clock-synced", "yes", "--key-file", str(telemetry_key)])
        self._start(self.lossd)
        self._key = write_team_key(self.work / "team.key")
        sockets = {n: self.work / "status" / f"{n}.sock" for n in self.ids}
        self._sockets = sockets
        (self.work / "status").mkdir()
        poses = self.loaded.scenario.start_poses()
        for n in self.ids:  # base, robots, then the agent
            path = self._write_daemon_config(n, poses[n])
            self.manetd[n] = self._proc(f"manetd-{n}", n, [
                sys.executable, "-m", "manetd.cli", "run", "--config", str(path)])
            if n in self.world.khepera:  # as the unit's ExecStopPost=: wheels stop however it ends
                self.manetd[n].stop_post = [sys.executable, "-m", "manetd.cli", "stop-wheels",
                                            "--config", str(path)]
            self._start(self.manetd[n])
            if n == self.base:
                self.view = self._proc("view", n, [sys.executable, "-m", "manetd.cli", "view",
                                                   "--config", str(path)])
                self._start(self.view)
        self.poller = StatusPoller(sockets, 1.0 / self.opt.status_hz)
        self.poller.start()
        ok = self.run_until(lambda: all(self.poller is not None and self.poller.latest(n) is not None
                                        for n in self.ids), self.opt.startup_timeout_s)
        if not ok:
            missing = [n for n in self.ids if self.poller.latest(n) is None]
            raise TestbedError(f"manetd status never answered for {missing} within "
                               f"{self.opt.startup_timeout_s:g} s; logs in {self.logs}: "
                               + self.manetd[missing[0]].log_tail(1500))
        self.telemetry = self._proc("telemetry", self.agent, [
            sys.executable, "-m", "manetd.telemetry.sender",
            f"{self.mesh.address(self.base)}:{TELEMETRY_PORT}",
            "--rate", f"{scn.traffic.telemetry_rate_hz:g}", "--status-socket", str(sockets[self.agent]),
            "--quiet", "--clock-synced", "yes", "--key-file", str(telemetry_key)])
        self._start(self.telemetry)
        self.t0 = time.monotonic()
        self._next_trace = 0.0

    def _write_daemon_config(self, node: str, pose: Pose) -> Path:
        """Write ``node``'s ``manetd run`` configuration, odometry starting at ``pose``,
        its pose state file in the run's ``state/`` folder."""
        assert self.mesh is not None and self.world is not None
        roster = {n: self.mesh.address(n) for n in self.ids}
        mobile = node in self.world.urg
        state = self.work / "state"
        state.mkdir(exist_ok=True)
        cfg = daemon_config(self.loaded, node, roster, self._key, self._sockets[node],
                            self.world.urg_port(node) if mobile else None,
                            self.world.khepera_port(node) if mobile else None,
                            (pose.x_m, pose.y_m, pose.theta_rad),
                            state_file=state / f"{node}.json",
                            recording_dir=self.work / "recordings" / node,
                            mesh_routing=None if self.routingd is None else self.routingd.mesh_section(node))
        return write_config(self.work / f"manetd-{node}.yaml", cfg)

    def restart_manetd(self, node: str) -> None:
        """Start ``node``'s daemon again with the same configuration, as systemd
        would: once the wheels were stopped (``stop_post``), the daemon takes up
        its pose from its state file and the robot's encoders, nobody tells it."""
        p = self.manetd[node]
        if p.post_running:  # systemd restarts only after ExecStopPost= ended too
            self._pending.append((self.mission_s + 0.1, lambda: self.restart_manetd(node)))
            return
        p.start()

    def mesh_routes(self, node: str) -> dict[str, str]:
        """Destination address -> gateway of the routes ``node``'s routing daemon wrote
        (its kernel table and protocol)."""
        assert self.routingd is not None
        return self.routingd.routes(node)

    def _wait_routes(self) -> None:
        """Until every node has a route to the base; TestbedError naming the daemon's
        binary, how to get it and its log when one exits at start or none comes."""
        assert self.mesh is not None and self.routingd is not None
        base_addr = self.mesh.address(self.base)
        t_end = time.monotonic() + self.opt.warmup_timeout_s
        nodes = [n for n in self.ids if n != self.base]
        while time.monotonic() < t_end:
            self.routingd.check_running(self.routing)
            if all(base_addr in self.mesh_routes(n) for n in nodes):
                return
            time.sleep(0.2)
        raise TestbedError(f"{self.daemon}: no route to the base after {self.opt.warmup_timeout_s:g} s "
                           f"(logs in {self.logs})")

    # -- links and faults ---------------------------------------------------------------
    def block(self, a: str, b: str) -> None:
        """Cut the link between ``a`` and ``b`` (both directions) until :meth:`unblock`."""
        self.blocked.add(frozenset((a, b)))
        self._apply_links()

    def unblock(self, a: str, b: str) -> None:
        self.blocked.discard(frozenset((a, b)))
        self._apply_links()

    def _apply_links(self) -> bool:
        assert self.world is not None and self.emu is not None
        pdr = self.world.delivery()
        keep = 1.0 - self.extra_loss
        out = {}
        for pair, v in pdr.items():
            out[pair] = 0.0 if frozenset(pair) in self.blocked else v * keep
        self.delivery = out
        self.acc.link_checks += 1
        return self.emu.apply(out)

    def on_path_robot(self) -> str | None:
        """A support robot whose daemon says it is on the path now, if any."""
        assert self.poller is not None
        for r in (r.id for r in self.scn.robots):
            if (self.poller.latest(r, max_age_s=3.0) or {}).get("on_path"):
                return r
        return None

    def _fault_target(self, f: Fault) -> str | Wait | None:
        """The node ``f`` hits now (:func:`manetd.sim.faults.fault_target`)."""
        robots = [r.id for r in self.scn.robots]

        def agent_hop() -> str | None:
            assert self.poller is not None
            hop = ((self.poller.latest(self.agent, max_age_s=3.0) or {}).get("path") or {}).get(
                "hop_to_base")
            return None if hop is None else str(hop)

        try:
            return fault_target(f, self.mission_s, robots, self.on_path_robot, agent_hop)
        except ValueError as exc:
            raise TestbedError(str(exc)) from exc

    def _do_fault(self, f: Fault, node: str | None) -> None:
        """Apply ``f`` to ``node`` (None: the whole mesh)."""
        now = self.mission_s
        rec: dict[str, Any] = {"at_s": round(now, 2), "action": f.action, "node": node}
        if node is not None and self.poller is not None:
            rec["node_on_path"] = bool((self.poller.latest(node, max_age_s=3.0) or {}).get("on_path"))
        if f.action == "restart_routing":
            assert node is not None
            self.routing[node].restart()
        elif f.action == "kill_manetd":
            assert node is not None
            self._restarted[node] = (rec, self.manetd[node].pid)
            self.manetd[node].kill()
            relay = node
            self._pending.append((now + f.restart_after_s, lambda: self.restart_manetd(relay)))
        elif f.action == "mesh_loss":
            self.extra_loss = f.loss
            rec["loss"] = f.loss
            self._apply_links()
            assert self.emu is not None
            in_range = [self.emu.loss_percent(a, b) for (a, b), v in self.delivery.items() if v > 0]
            rec["min_loss_percent_in_range"] = min(in_range) if in_range else None
        elif f.action == "mesh_loss_clear":
            self.extra_loss = 0.0
            self._apply_links()
        self.acc.faults_done.append(rec)

    def _check_restarted(self, node: str) -> None:
        """Once a restarted daemon answers: how far its pose is from the truth then
        (``restart_pose_error_m``, ``restart_heading_error_deg`` and whether it
        ``resumed`` its state, in the fault's record). Its pose is its last tick's:
        the errors are the least against the truth over the :data:`RESTART_TRUTH_WINDOW_S`
        before the answer (a robot turning at full rate turns ~10 degrees in a tick's lag)."""
        assert self.poller is not None and self.world is not None
        rec, old_pid = self._restarted[node]
        truths = self._restart_truths.setdefault(node, [])
        with self.world.lock:
            truths.append((time.monotonic(), self.world.world.pose(node)))
        while truths[0][0] < truths[-1][0] - RESTART_TRUTH_WINDOW_S:
            truths.pop(0)
        st = self.poller.latest(node, max_age_s=0.3)
        if st is None or st.get("pid") == old_pid:
            return
        # the new daemon answers: ask it once more, now, so that its pose (at most a
        # tick or two old) is compared with the truth of the same moments
        st = self.poller.poll_one(node, self._sockets[node])
        with self.world.lock:
            truths.append((time.monotonic(), self.world.world.pose(node)))
        if st is None or not st.get("pose"):
            return
        del self._restarted[node]
        del self._restart_truths[node]
        p = st["pose"]
        recent = [t for at, t in truths if at >= truths[-1][0] - RESTART_TRUTH_WINDOW_S]
        rec["restart_pose_error_m"] = round(min(math.hypot(p["x_m"] - t.x_m, p["y_m"] - t.y_m)
                                                for t in recent), 4)
        rec["restart_heading_error_deg"] = round(
            min(abs(math.degrees(wrap_angle(p["theta_rad"] - t.theta_rad))) for t in recent), 2)
        resume = ((st.get("parts") or {}).get("wheels") or {}).get("resume") or {}
        rec["resumed"] = bool(resume.get("resumed"))
        rec["resume_reason"] = resume.get("reason")

    def _procs(self) -> list[ManagedProcess]:
        procs = [*self.routing.values(), *self.manetd.values(), self.lossd, self.telemetry, self.view]
        return [p for p in procs if p is not None]

    def _check_health(self) -> None:
        for p in self._procs():
            ex = p.poll()
            if ex is not None and ex.crash:
                self.unexpected_exits.append((p.name, ex))

    # -- the real-time loop -------------------------------------------------------------
    def agent_finished(self) -> bool:
        """The agent has passed every point of its route in order (true position
        within ``finish_tolerance_m`` of each; the scenario's ``agent.finish_at``
        says whether the route ends at the last waypoint or back at the start)."""
        assert self.world is not None
        route = self.scn.agent.finish_points()
        with self.world.lock:
            p = self.world.world.pose(self.agent)
        while self._route_index < len(route):
            gx, gy = route[self._route_index]
            if math.hypot(p.x_m - gx, p.y_m - gy) > self.opt.finish_tolerance_m:
                break
            self._route_index += 1
        return self._route_index >= len(route)

    def run_until(self, pred: Callable[[], bool] | None, timeout_s: float) -> bool:
        """Run the loop until ``pred()`` holds (True) or ``timeout_s`` passes (False)."""
        assert self.world is not None
        dt_phys = 1.0 / self.opt.physics_hz
        t_end = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            if self._last_step is None:
                self._last_step = now
            dt = now - self._last_step
            if dt > 0:
                self.world.step(min(dt, 0.1))
                self.acc.physics_steps += 1
                self.acc.max_step_s = max(self.acc.max_step_s, dt)
                self._last_step = now
                if self.t0 is not None:
                    with self.world.lock:
                        d = self.world.world.distance(self.agent, self.base)
                    self.acc.max_agent_distance_m = max(self.acc.max_agent_distance_m, d)
            if now >= self._next_links:
                self._next_links = now + 1.0 / self.opt.links_hz
                self._apply_links()
            if now >= self._next_health:
                self._next_health = now + 0.5
                self._check_health()
            if self.t0 is not None:
                self._mission_step(now - self.t0)
                self.agent_finished()  # follows the agent along its route
            if pred is not None and pred():
                return True
            if now >= t_end:
                return False
            time.sleep(max(0.0, self._last_step + dt_phys - time.monotonic()))

    def _mission_step(self, ms: float) -> None:
        for f, node in self.faults.due(ms, self._fault_target):
            self._do_fault(f, node)
        for item in [x for x in self._pending if x[0] <= ms]:
            self._pending.remove(item)
            item[1]()
        for node in list(self._restarted):
            self._check_restarted(node)
        if ms + 1e-9 >= self._next_trace:
            self._next_trace = ms + max(self.scn.trace_period_s, 0.2)
            self._record(ms)
        if self.opt.progress is not None and ms >= self._next_progress:
            self._next_progress = ms + 1.0
            self.opt.progress(ms, self.duration_s)

    def _record(self, ms: float) -> None:
        assert self.world is not None and self.poller is not None
        n = len(self.ids)
        with self.world.lock:
            w = self.world.world
            state = w.state.copy()
            gaps = w.clearances()
            mobile = w.mobile.copy()
        if mobile.any():
            self.acc.min_clearance_m = min(self.acc.min_clearance_m, float(gaps[mobile].min()))
        link = np.zeros((n, n), dtype=bool)
        for (a, b), v in self.delivery.items():
            if v > 0.0:
                link[self.index[a], self.index[b]] = True
        link &= link.T
        states = [self.poller.latest(node, max_age_s=3.0) for node in self.ids]
        roles, on_path, hb, ha, hops = status_row(states, self.index, self.index[self.base])
        self.trace.record(ms, state, roles, on_path, link, hb, ha, hops)

    def run_mission(self) -> bool:
        """Run until the agent has finished (plus the grace) or the duration; returns
        whether the agent reached its last waypoint."""
        assert self.t0 is not None
        remaining = max(0.0, self.duration_s - self.mission_s)
        if not self.opt.stop_when_finished:
            self.run_until(None, remaining)
            return self.agent_finished()
        done = self.run_until(self.agent_finished, remaining)
        if done:
            self._finished_at = self.mission_s
            self.run_until(None, min(self.opt.finished_grace_s,
                                     max(0.0, self.duration_s - self.mission_s)))
        return done

    # -- the end ----------------------------------------------------------------------
    def stop_processes(self) -> dict[str, list[dict[str, Any]]]:
        """Stop telemetry, logger, daemons, routing daemons (SIGTERM by pid); every exit by name."""
        if self.telemetry is not None:
            self.telemetry.stop()
            time.sleep(0.3)  # datagrams in flight over the mesh reach the logger
        for p in (self.lossd, self.view):
            if p is not None:
                p.stop()
        for n in reversed(self.ids):
            if n in self.manetd:
                self.manetd[n].stop()
        for b in self.routing.values():
            b.stop()
        exits: dict[str, list[dict[str, Any]]] = {}
        for p in self._procs():
            exits[p.name] = [{"returncode": e.returncode, "signal": e.sent_signal, "crash": e.crash}
                             for e in p.exits]
            for e in p.exits:
                if e.crash and (p.name, e) not in self.unexpected_exits:
                    self.unexpected_exits.append((p.name, e))
        return exits

    def finish(self) -> dict[str, Any]:
        """Stop every process and return the metrics (the simulator's keys first)."""
        mission_s = max(0.0, self.mission_s)
        finished = self.agent_finished() if self.world is not None else False
        route_len = len(self.scn.agent.finish_points())
        exits = self.stop_processes()
        self.loss = mission_loss(self.db, self.work / "loss", mission_s, self.scn.base.position)
        self.summary = self.loss.summary
        s = self.summary or {}
        acc = self.acc
        index = {n: i for i, n in enumerate(self.ids)}
        sx, sy = self.scn.agent.start[:2]
        tm = trace_metrics(self.trace.arrays(), index[self.base], index[self.agent], (sx, sy))
        wall = time.monotonic() - self.wall_start
        assert self.world is not None
        with self.world.lock:
            w = self.world.world
            agent = w.pose(self.agent)
            collisions = w.collisions
        back = math.hypot(agent.x_m - sx, agent.y_m - sy)
        help_requests = 0
        if self.poller is not None:
            help_requests = sum(help_requests_made(self.poller.latest(n) or {}) for n in self.ids)
        return {
            "scenario": self.scn.name,
            "seed": self.seed,
            "max_agent_distance_m": acc.max_agent_distance_m,
            **self.loss.metrics(),
            "connected_fraction": tm["connected_fraction"],
            "collisions": collisions,
            "min_clearance_m": acc.min_clearance_m,
            "help_requests": help_requests,
            "sim_time_s": mission_s,
            "wall_time_s": wall,
            "realtime_factor": mission_s / wall if wall > 0 else 0.0,
            # beyond the contract
            "testbed": True,
            "routing_daemon": self.daemon,
            "routing_binary": self.routing_binary,
            "mission_finished": finished or self._finished_at is not None,
            "mission_finished_at_s": self._finished_at,
            "route_points_reached": f"{self._route_index}/{route_len}",
            "agent_final_distance_to_start_m": back,
            "agent_back_at_start": back <= 1.0,
            # the Brain's, in the status under "brain" (the top level has none)
            "outbound_end": (((self.poller.latest(self.agent) or {}).get("brain") or {}).get("outbound_end")
                             if self.poller is not None else None),
            "route_fraction": tm["route_fraction"],
            "packets_lost_by_reason": {},
            "logger": s,
            "physics_rate_hz": acc.physics_steps / wall if wall > 0 else 0.0,
            "max_physics_step_s": acc.max_step_s,
            "link_check_rate_hz": acc.link_checks / wall if wall > 0 else 0.0,
            "link_updates": self.emu.updates if self.emu is not None else 0,
            "faults": acc.faults_done,
            "crashes": [f"{name}: exit {e.returncode}" + (f" after signal {e.sent_signal}"
                                                         if e.sent_signal else " unasked")
                        for name, e in self.unexpected_exits],
            "process_exits": exits,
            "status_failures": dict(self.poller.failures) if self.poller is not None else {},
        }

    def write_report(self, metrics: dict[str, Any], out: Path, plots: bool = True) -> Path:
        """The simulator's report (metrics, trace, telemetry, plots) plus ``loss/`` (the
        logger's report), ``logs/`` (every process's log and the configurations),
        ``recordings/`` (every daemon's) and ``recorded/``: ``manetd report`` of them
        and the logger's database, whose metrics are also ``metrics.json``'s
        ``from_recordings``."""
        from manetd.sim.plots import LinkRanges
        from manetd.sim.report import write_report_dir

        loss = self.loss if self.loss is not None else mission_loss(self.db, None, self.mission_s)
        assert self.world is not None
        recorded = self.work / "recorded"
        metrics = {**metrics, "from_recordings": self._report_recordings(recorded, plots)}

        def extra(d: Path) -> None:
            if (self.work / "loss").is_dir():
                shutil.copytree(self.work / "loss", d / "loss")
            self.copy_logs(d / "logs")
            for name, src in (("recordings", self.work / "recordings"), ("recorded", recorded)):
                if src.is_dir():
                    shutil.copytree(src, d / name)

        return write_report_dir(out, metrics, self.trace, loss.telemetry, self.world.world.walls,
                                loss.lost_per_s,
                                f"{self.scn.name} (testbed)", plots=plots, extra=extra,
                                ranges=LinkRanges.of(self.loaded.brain_params))

    def team_view(self) -> dict[str, Any]:
        """What the base's live view serves now (``/team.json``), fetched as a browser
        would, by HTTP from inside the base's namespace."""
        assert self.mesh is not None
        from manetd.daemon.config_sections import ViewSection

        url = f"http://{ViewSection().http}/team.json"
        code = ("import sys, urllib.request; "
                f"sys.stdout.write(urllib.request.urlopen({url!r}, timeout=5).read().decode())")
        return dict(json.loads(self.mesh.exec(self.base, [sys.executable, "-c", code])))

    def _report_recordings(self, out: Path, plots: bool) -> dict[str, Any]:
        """``manetd report`` of the daemons' recordings and the logger's database into
        ``out``; its metrics, or ``{"error": why}`` (the testbed's report goes on)."""
        from manetd.recording.reader import RecordingError, read_recordings
        from manetd.telemetry.mission_report import ReportError, write_mission_report

        assert self.world is not None
        try:
            recs = list(read_recordings([self.work / "recordings"]))
            return write_mission_report(recs, out, self.db if self.db.exists() else None,
                                        self.world.world.walls, f"{self.scn.name} (recorded)",
                                        plots=plots)
        except (RecordingError, ReportError) as exc:
            return {"error": str(exc)}

    def copy_logs(self, dest: Path) -> Path:
        """Logs and generated configurations into ``dest``."""
        dest.mkdir(parents=True, exist_ok=True)
        configs = [*self.work.glob("manetd-*.yaml"), *self.work.glob("olsrd-*.conf")]
        for p in [*self.logs.glob("*.log"), *configs]:
            shutil.copy2(p, dest / p.name)
        return dest

    def close(self) -> list[str]:
        """Stop everything and remove namespaces, links, ptys and the work directory.
        Returns what could not be removed. Idempotent."""
        if self._closed:
            return []
        self._closed = True
        problems: list[str] = []
        if self.poller is not None:
            self.poller.close()
        for q in [self.telemetry, self.lossd, self.view, *self.manetd.values(), *self.routing.values()]:
            if q is not None:
                try:
                    q.stop()
                except OSError as exc:
                    problems.append(f"{q.name}: {exc}")
        if self.mesh is not None:
            problems += self.mesh.close()
            self.mesh.record.path.unlink(missing_ok=True)
        if self.world is not None:
            self.world.close()
        shutil.rmtree(self.work, ignore_errors=True)
        return problems
