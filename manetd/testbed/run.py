"""One testbed run: namespaces, links, the routing daemon (olsrd or babeld), the
world, ``manetd`` per node, the agent's telemetry and the base's logger, in real time.

:class:`TestbedRun` is a context manager; :meth:`TestbedRun.start` brings the run
up (:mod:`manetd.testbed.run_start`: the mesh, the link emulator, the routing
daemon, the logger, the daemons, the telemetry; mission time 0 is when the
telemetry starts).

:meth:`TestbedRun.run_until` is the real-time loop: physics at ``physics_hz``
(>= 20 Hz), link emulation at ``links_hz`` (>= 10 Hz; nft only when a quantised
loss changed), faults at their mission times (:mod:`manetd.testbed.run_faults`), the
trace every ``trace_period_s``, process exits collected every 0.5 s. The daemons'
status (role, path, first hops) comes from a poller thread on their status sockets.

:meth:`TestbedRun.finish` stops telemetry, logger, daemons and routing daemons
(SIGTERM by pid), reads the logger's database, and returns the metrics
(:mod:`manetd.testbed.run_report`: the simulator's keys, see
:data:`manetd.sim.report.METRIC_KEYS`, plus the testbed's own).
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
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from manetd.sim.scenario import LoadedScenario
from manetd.sim.trace import Trace
from manetd.sim.tracemetrics import status_row
from manetd.telemetry.missionloss import MissionLoss, mission_loss
from manetd.testbed.configgen import node_kind
from manetd.testbed.linkemu import LinkEmulator
from manetd.testbed.netns import Mesh
from manetd.testbed.procs import Exit, ManagedProcess
from manetd.testbed.routingd import DaemonName, RoutingDaemons
from manetd.testbed.run_faults import RunFaults
from manetd.testbed.run_options import RunOptions
from manetd.testbed.run_report import Accum, testbed_metrics, write_run_report
from manetd.testbed.run_start import start_run
from manetd.testbed.status_poller import StatusPoller
from manetd.testbed.world import TestbedWorld

Pair = tuple[str, str]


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
        self.sockets = {n: self.work / "status" / f"{n}.sock" for n in self.ids}
        """Each daemon's status socket."""
        self.team_key: Path | None = None
        """The team key file every daemon reads (written at :meth:`start`)."""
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
        self.faults = RunFaults(self, self.opt.faults or self.scn.faults)
        """The run options' faults, else the scenario's (:mod:`manetd.sim.faults`)."""
        self._next_trace = 0.0
        self._last_step: float | None = None
        self._next_links = 0.0
        self._next_health = 0.0
        self._next_progress = 0.0
        self.finished_at_s: float | None = None
        """Mission time (s) the agent had passed its whole route (None: not yet)."""
        self.route_points_reached = 0
        """Points of the agent's route (:meth:`agent_finished`) it has passed, in order."""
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

    def process(self, name: str, ns_node: str | None, cmd: list[str]) -> ManagedProcess:
        """A process of the run named ``name`` (its log ``logs/NAME.log``), in
        ``ns_node``'s namespace (None: the host's); not started."""
        assert self.mesh is not None
        p = ManagedProcess(name=name, cmd=cmd, log_path=self.logs / f"{name}.log",
                           record=self.mesh.record,
                           ns=self.mesh.ns(ns_node) if ns_node is not None else None)
        return p

    @property
    def all_pids(self) -> list[int]:
        """Every pid this run started (for the leftover check)."""
        return [pid for p in self._procs() for pid in p.started_pids]

    def start(self) -> None:
        """Bring the whole run up (:func:`~manetd.testbed.run_start.start_run`); on
        failure the caller's :meth:`close` (or the context manager) tears down what exists."""
        start_run(self)
        self._next_trace = 0.0

    def restart_manetd(self, node: str) -> None:
        """Start ``node``'s daemon again with the same configuration, as systemd
        would: once the wheels were stopped (``stop_post``), the daemon takes up
        its pose from its state file and the robot's encoders, nobody tells it."""
        p = self.manetd[node]
        if p.post_running:  # systemd restarts only after ExecStopPost= ended too
            self.later(self.mission_s + 0.1, lambda: self.restart_manetd(node))
            return
        p.start()

    def later(self, mission_s: float, action: Callable[[], None]) -> None:
        """Run ``action`` once the mission time is ``mission_s`` (s)."""
        self._pending.append((mission_s, action))

    def mesh_routes(self, node: str) -> dict[str, str]:
        """Destination address -> gateway of the routes ``node``'s routing daemon wrote
        (its kernel table and protocol)."""
        assert self.routingd is not None
        return self.routingd.routes(node)

    # -- links and faults ---------------------------------------------------------------
    def block(self, a: str, b: str) -> None:
        """Cut the link between ``a`` and ``b`` (both directions) until :meth:`unblock`."""
        self.blocked.add(frozenset((a, b)))
        self.apply_links()

    def unblock(self, a: str, b: str) -> None:
        self.blocked.discard(frozenset((a, b)))
        self.apply_links()

    def apply_links(self) -> bool:
        """The link emulator takes the radio's delivery ratios now, less the cut links
        and the mesh loss; whether it changed a rule."""
        assert self.world is not None and self.emu is not None
        pdr = self.world.delivery()
        keep = 1.0 - self.extra_loss
        out = {}
        for pair, v in pdr.items():
            out[pair] = 0.0 if frozenset(pair) in self.blocked else v * keep
        self.delivery = out
        self.acc.link_checks += 1
        return self.emu.apply(out)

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
        while self.route_points_reached < len(route):
            gx, gy = route[self.route_points_reached]
            if math.hypot(p.x_m - gx, p.y_m - gy) > self.opt.finish_tolerance_m:
                break
            self.route_points_reached += 1
        return self.route_points_reached >= len(route)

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
                self.apply_links()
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
        self.faults.apply_due(ms)
        for item in [x for x in self._pending if x[0] <= ms]:
            self._pending.remove(item)
            item[1]()
        self.faults.check_restarts()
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
            self.finished_at_s = self.mission_s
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
        """Stop every process, read the logger's database and return the metrics
        (:func:`~manetd.testbed.run_report.testbed_metrics`: the simulator's keys first)."""
        mission_s = max(0.0, self.mission_s)
        finished = self.agent_finished() if self.world is not None else False
        exits = self.stop_processes()
        self.loss = mission_loss(self.db, self.work / "loss", mission_s, self.scn.base.position)
        self.summary = self.loss.summary
        return testbed_metrics(self, mission_s, finished, exits)

    def write_report(self, metrics: dict[str, Any], out: Path, plots: bool = True) -> Path:
        """The report directory (:func:`~manetd.testbed.run_report.write_run_report`)."""
        return write_run_report(self, metrics, out, plots)

    def team_view(self) -> dict[str, Any]:
        """What the base's live view serves now (``/team.json``), fetched as a browser
        would, by HTTP from inside the base's namespace."""
        assert self.mesh is not None
        from manetd.daemon.config_sections import ViewSection

        url = f"http://{ViewSection().http}/team.json"
        code = ("import sys, urllib.request; "
                f"sys.stdout.write(urllib.request.urlopen({url!r}, timeout=5).read().decode())")
        return dict(json.loads(self.mesh.exec(self.base, [sys.executable, "-c", code])))

    def copy_logs(self, dest: Path) -> Path:
        """Logs and generated configurations into ``dest``."""
        dest.mkdir(parents=True, exist_ok=True)
        configs = [*self.work.glob("manetd-*.yaml"), *self.work.glob("olsrd-*.conf")]
        for p in [*self.logs.glob("*.log"), *configs]:
            shutil.copy2(p, dest / p.name)
        return dest

    def keep_data(self, dest: Path, metrics: dict[str, Any]) -> Path:
        """Everything a report is made from into ``dest`` (a report that failed): the
        logs and configurations (:meth:`copy_logs`), every daemon's recordings, the
        logger's database and ``metrics``' JSON."""
        self.copy_logs(dest)
        if (self.work / "recordings").is_dir():
            shutil.copytree(self.work / "recordings", dest / "recordings", dirs_exist_ok=True)
        for p in self.work.glob("loss.sqlite*"):
            shutil.copy2(p, dest / p.name)
        (dest / "metrics.json").write_text(json.dumps(metrics, indent=1, default=str), encoding="utf-8")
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
