"""The robot daemon: one owner of every asyncio task, a fixed-rate control loop.

:class:`Daemon` joins the parts a robot has (:class:`Parts`): the wheels (odometry
and wheel commands), the laser, the routing view, the message link to one-hop
neighbours, and the decision core (the Brain). Each part is reached through a
small protocol (:mod:`manetd.daemon.parts`; the decision core: the Brain's own contract,
:mod:`manetd.mission.contract`, as the simulator drives it), so the same daemon
drives real devices, fake devices on pseudo-terminals and in-test fakes
(``manetd.daemon.wiring`` builds the real ones from a configuration).

Each control tick (default 20 Hz, on deadlines from ``loop.time()``, see
:mod:`manetd.daemon.ticker`): latest pose, obstacles of the latest fresh scan, the route
view and the drained inbox go into ``Brain.step(loop.time())``; its point
velocity becomes wheel speeds (m/s) for the wheels, its outbox goes to the link;
a healthy tick sends ``WATCHDOG=1``; what changed (role, path, neighbours, routes,
help, laser, drive) is logged by :class:`manetd.daemon.story.Story`, once per change
and rate-limited. Without a fresh laser scan the robot does
not drive blind (``control.blind``: stop, or creep at ``creep_speed_mps``), and a
velocity that is not finite becomes zero (:func:`manetd.control.guard.guard_velocity`,
which the simulator applies too).

The pose the Brain is given is handed back to the wheels (``Wheels.remember``),
which keep it across a restart of the daemon (:mod:`manetd.hw.posestate`); a
daemon whose wheels took up such a pose starts from it (the localizer too).

Life cycle: :meth:`Daemon.start` opens the wheels (and stops them), the laser,
the routes, the link and the status socket, starts the named tasks, then sends
``READY=1``. :meth:`Daemon.close` (idempotent) ends the control loop, puts zero
wheel speeds on the wire, then cancels the other tasks and closes link, status
socket, routes, laser and wheels, in that order.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections import Counter
from collections.abc import Awaitable, Mapping, Sequence
from typing import Any

from manetd.control.guard import guard_velocity, laser_state
from manetd.control.unicycle import point_velocity_to_wheels
from manetd.daemon.config import DaemonConfig
from manetd.daemon.parts import LaserScan, Part, Parts
from manetd.daemon.sdnotify import Notifier
from manetd.daemon.snapshot import daemon_snapshot
from manetd.daemon.status import StatusServer
from manetd.daemon.story import Story
from manetd.daemon.ticker import Ticker
from manetd.geometry import Obstacle, Pose
from manetd.mission.contract import BrainInputs, Decision
from manetd.mission.linkquality import NO_LINK_OBS
from manetd.mission.routeview import RouteView

log = logging.getLogger("manetd.daemon")


# ----------------------------------------------------------------------------- daemon


class DaemonError(Exception):
    """The daemon could not start (a port or socket would not open)."""


async def _cancel_and_wait(task: asyncio.Task[None]) -> None:
    """Cancel ``task`` until it is done (a cancellation can be swallowed by code that
    finished at the same moment) and collect its outcome."""
    while not task.done():
        task.cancel()
        await asyncio.wait([task], timeout=0.5)
    if not task.cancelled():
        task.exception()


class Daemon:
    """One robot's daemon. ``start()``, then ``await wait_closed()`` or ``close()``."""

    def __init__(self, config: DaemonConfig, parts: Parts, notifier: Notifier | None = None) -> None:
        self.cfg = config
        self.parts = parts
        self.notifier = notifier if notifier is not None else Notifier({})
        self._tasks: dict[str, asyncio.Task[None]] = {}
        self._opened: list[tuple[str, Part]] = []
        self._closing = False
        self._closed = asyncio.Event()
        self._close_lock = asyncio.Lock()
        self.ticker: Ticker | None = None
        self.status_server = StatusServer(
            config.status.socket, self.snapshot,
            request_timeout_s=config.status.request_timeout_s,
            write_timeout_s=config.status.request_timeout_s,
            max_clients=config.status.max_clients,
            version=lambda: self.ticks_done)  # one snapshot per tick, however many ask
        self.ticks_done = 0
        self.errors: Counter[str] = Counter()
        self.task_failures: dict[str, str] = {}
        self.started_mono_s = time.monotonic()
        # latest tick, for status
        self.pose = Pose(config.initial_pose.x_m, config.initial_pose.y_m,
                         config.initial_pose.theta_rad)
        self.last: Decision | None = None
        self.wheel_cmd_mps = (0.0, 0.0)
        self.laser_state = "none" if parts.laser is None else "missing"
        self.healthy = False
        self.watchdog_sent = 0
        self._last_watchdog_s = -math.inf
        self._last_status_line = ""
        self._last_status_s = -math.inf
        self._route_view = RouteView()
        self._closer: asyncio.Future[None] | None = None
        self.story = Story(config.node.id, config.team.base, config.team.agent, log)

    # -- life cycle ------------------------------------------------------------------

    async def start(self) -> None:
        """Open every port and socket, start the tasks, send ``READY=1``.

        On failure everything opened so far is closed (wheels stopped first) and
        :class:`DaemonError` is raised.
        """
        loop = asyncio.get_running_loop()
        p = self.parts
        order: list[tuple[str, Part | None]] = [
            ("wheels", p.wheels), ("laser", p.laser), ("routes", p.routes), ("link", p.link),
            ("links", p.links), ("recording", p.recorder), ("view", p.view)]
        try:
            for name, part in order:
                if part is None:
                    continue
                await part.open()
                self._opened.append((name, part))
                if name == "wheels" and p.wheels is not None:
                    await p.wheels.stop()
                    self._take_up(p.wheels.resumed())
            await self.status_server.start()
        except Exception as exc:
            await self.close()
            raise DaemonError(f"cannot start: {type(exc).__name__}: {exc}") from exc
        for name, part in self._opened:
            self._spawn(name, part.run())
        c = self.cfg.control
        self.ticker = Ticker(1.0 / c.rate_hz, loop.time, c.stats_window,
                             finish_s=min(c.finish_wait_s, 0.5 / c.rate_hz))
        self.ticker.start()
        self._spawn("control", self._control_loop())
        self.notifier.ready(self._status_line())
        log.info("%s ready: %s", self.cfg.node.id, self._status_line())

    def _take_up(self, resumed: tuple[Pose, tuple[float, float]] | None) -> None:
        """Believe what a previous daemon believed (the wheels resumed its odometry)."""
        if resumed is None:
            return
        belief, travel = resumed
        self.pose = belief
        if self.parts.localizer is not None:
            self.parts.localizer.resume(belief, travel)

    def _spawn(self, name: str, coro: Awaitable[None]) -> None:
        task = asyncio.ensure_future(coro)
        task.set_name(name)
        task.add_done_callback(self._task_done)
        self._tasks[name] = task

    def _task_done(self, task: asyncio.Task[None]) -> None:
        if task.cancelled():
            return
        exc = task.exception()
        if exc is not None:
            self.task_failures[task.get_name()] = f"{type(exc).__name__}: {exc}"
            self.errors[f"task_{task.get_name()}"] += 1
            log.error("task %s failed: %s", task.get_name(), exc, exc_info=exc)
            if task.get_name() == "control" and not self._closing:
                # the control loop is the daemon's heart: without it, stop and exit
                self._closer = asyncio.ensure_future(self.close())

    @property
    def tasks(self) -> Mapping[str, asyncio.Task[None]]:
        """The named tasks, done ones included (read-only view)."""
        return self._tasks

    async def wait_closed(self) -> None:
        await self._closed.wait()

    async def close(self) -> None:
        """Stop: control loop first, zero wheel speed on the wire, then cancel the
        other tasks and close link, status socket, routes, laser, wheels. Idempotent."""
        async with self._close_lock:
            if self._closed.is_set():
                return
            self._closing = True
            self.notifier.stopping("stopping")
            control = self._tasks.get("control")
            if control is not None:
                await _cancel_and_wait(control)
            wheels = dict(self._opened).get("wheels")
            if wheels is not None:
                try:
                    async with asyncio.timeout(1.0):
                        await self._stop_wheels()
                except Exception as exc:
                    self.errors["stop_wheels"] += 1
                    log.error("could not stop the wheels: %s", exc)
            others = [t for t in self._tasks.values() if t is not control]
            for task in others:
                task.cancel()
            for task in others:
                await _cancel_and_wait(task)
            try:
                await self.status_server.close()
            except Exception as exc:
                self.errors["close_status"] += 1
                log.error("closing the status socket: %s", exc)
            for name, part in [x for x in reversed(self._opened) if x[0] != "wheels"] + [
                    x for x in self._opened if x[0] == "wheels"]:
                try:
                    await part.close()
                except Exception as exc:
                    self.errors[f"close_{name}"] += 1
                    log.error("closing %s: %s", name, exc)
            self._opened.clear()
            self.notifier.close()
            self._closed.set()

    async def _stop_wheels(self) -> None:
        if self.parts.wheels is not None:
            await self.parts.wheels.stop()
            self.wheel_cmd_mps = (0.0, 0.0)

    # -- control loop ------------------------------------------------------------------

    async def _control_loop(self) -> None:
        assert self.ticker is not None
        ticker = self.ticker
        while True:
            now = await ticker.wait()
            try:
                await self.tick(now)
                self.healthy = self._parts_alive()
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self.healthy = False
                self.errors["tick"] += 1
                log.exception("control tick failed: %s", exc)
                with contextlib.suppress(Exception):
                    async with asyncio.timeout(ticker.period_s):
                        await self._stop_wheels()
            for sampler in (self.parts.recorder, self.parts.view):
                if sampler is not None:
                    sampler.sample(self, now)
            if self.healthy:
                self._watchdog(now)
            self.story.observe(now, self.last, self._route_view,
                               None if self.parts.laser is None else self.laser_state,
                               None if self.parts.wheels is None else self.parts.wheels.healthy())
            self._status_notify(now)
            self.ticks_done += 1

    @property
    def route_view(self) -> RouteView:
        """The routing view the latest tick used."""
        return self._route_view

    def _parts_alive(self) -> bool:
        essential = ["wheels", "routes", "link"]
        if any(name in self.task_failures for name in essential):
            return False
        return self.parts.wheels is None or self.parts.wheels.healthy()

    async def tick(self, now_s: float) -> None:
        """One control step at loop time ``now_s`` (s)."""
        p = self.parts
        cfg = self.cfg
        scan: LaserScan | None = None
        if p.laser is not None:
            scan = None if "laser" in self.task_failures else p.laser.latest()
            self.laser_state = laser_state(now_s, None if scan is None else scan.stamp_s,
                                           cfg.control.laser_stale_s)
            if self.laser_state != "fresh":
                scan = None
        if p.wheels is not None:
            self.pose = p.wheels.pose()
            if p.localizer is not None:
                try:
                    self.pose = p.localizer.update(p.wheels.travel_m(), scan)
                except Exception as exc:  # a localization bug: keep the odometry pose
                    self.errors["localizer"] += 1
                    log.warning("localization failed: %s", exc)
            p.wheels.remember(self.pose)
        pose = self.pose
        obstacles: Sequence[Obstacle] = ()
        if scan is not None and p.obstacles is not None:
            obstacles = p.obstacles(scan, pose)
        self._route_view = routes = p.routes.view()
        inbox = p.link.drain()
        link_obs = p.links.view() if p.links is not None else NO_LINK_OBS
        out = p.decider.step(now_s, BrainInputs(pose, routes, inbox, obstacles, link_obs))
        self.last = out
        for item in out.outbox:
            try:
                p.link.send(item.dest, item.msg, routes)
            except Exception as exc:  # one bad message must not stop the robot
                self.errors["send"] += 1
                log.warning("send to %s failed: %s", item.dest, exc)
        if p.wheels is None:
            return
        vx, vy, non_finite, _ = guard_velocity(out.vx_mps, out.vy_mps,
                                               p.laser is None or scan is not None, cfg.control)
        if non_finite:
            self.errors["non_finite_velocity"] += 1
        left_radps, right_radps = point_velocity_to_wheels(vx, vy, pose.theta_rad, cfg.drive)
        r = cfg.drive.wheel_radius_m
        left, right = left_radps * r, right_radps * r
        async with asyncio.timeout(self.ticker.period_s if self.ticker else 0.05):
            await p.wheels.command(left, right)
        self.wheel_cmd_mps = (left, right)

    def _watchdog(self, now_s: float) -> None:
        interval = self.notifier.watchdog_s
        if interval is None:
            return
        if now_s - self._last_watchdog_s >= min(interval / 4.0, 1.0):
            if self.notifier.watchdog():
                self.watchdog_sent += 1
            self._last_watchdog_s = now_s

    def _status_line(self) -> str:
        out = self.last
        role = getattr(out.role, "name", str(out.role)).lower() if out is not None else "starting"
        parts = [f"{self.cfg.node.id} {role}"]
        if out is not None and out.on_path:
            parts.append(f"path {out.predecessor or '-'}<{self.cfg.node.id}<{out.successor or '-'}")
        near = sorted(self._route_view.neighbours)
        parts.append(f"neighbours {' '.join(near)}" if near else "no neighbours")
        if self.parts.laser is not None and self.laser_state != "fresh":
            parts.append(f"laser {self.laser_state}: {self.cfg.control.blind}")
        if not self.healthy and out is not None:
            parts.append("UNHEALTHY")
        return ", ".join(parts)

    def _status_notify(self, now_s: float) -> None:
        if not self.notifier.enabled:
            return
        line = self._status_line()
        if line != self._last_status_line and now_s - self._last_status_s >= 1.0:
            self.notifier.status(line)
            self._last_status_line = line
            self._last_status_s = now_s

    # -- status -----------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The status socket's answer (JSON-ready; see :mod:`manetd.daemon.status`):
        :func:`manetd.daemon.snapshot.daemon_snapshot`."""
        return daemon_snapshot(self)
