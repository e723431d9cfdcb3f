"""The device parts of a :class:`~manetd.daemon.core.Daemon` over the :mod:`manetd.hw`
drivers (built by :mod:`manetd.daemon.wiring`).

- :class:`KheperaWheels`: a :class:`manetd.hw.khepera.KheperaDriver` (blocking,
  thread-safe) driven off the event loop: each command sets the wheel speeds and
  reads the encoders in one worker-thread call, so the next tick has a fresh pose;
  it keeps the pose across a restart (:mod:`manetd.hw.posestate`);
- :class:`UrgLaser`: a :class:`manetd.hw.urg.UrgDriver` reader thread (connects,
  streams, reconnects by itself) whose latest scan the control tick reads.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from manetd.daemon.parts import LaserScan
from manetd.geometry import Pose
from manetd.hw.khepera import KheperaDriver
from manetd.hw.khepera_codec import MOTOR_MAX_SPEED_MPS, Battery
from manetd.hw.khepera_config import KheperaConfig
from manetd.hw.posestate import (
    BOOT_ID_PATH,
    PoseState,
    ResumeContext,
    StateFileError,
    load_state,
    read_boot_id,
    resume_problem,
    save_state,
    wheel_travel_m,
)
from manetd.hw.urg import UrgDriver
from manetd.hw.urg_config import UrgConfig
from manetd.hw.urg_records import Scan

log = logging.getLogger("manetd.wheels")

#: Scans the laser's status figure ``scan_rate_hz`` is measured over (2 s at 10 Hz).
SCAN_RATE_SCANS = 21


def _lower_thread_priority(by: int) -> None:
    """Raise the calling thread's nice value by ``by`` (Linux: per thread), so the
    control loop's thread wins the core when a tick is due."""
    tid = threading.get_native_id()
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + by))


class KheperaWheels:
    """A Khepera III through :class:`manetd.hw.khepera.KheperaDriver`.

    ``open`` connects (firmware, stop, encoder reference) and starts the driver's
    motor watchdog thread (wheels stop when no command came for
    ``watchdog_timeout_s``). The odometry then takes up the pose a previous daemon
    left in ``state_file`` when :func:`manetd.hw.posestate.resume_problem` allows it
    (the travel made while no daemon ran is integrated from the encoders), else it
    starts at ``initial_pose``; :attr:`resume` says which, and why
    (:meth:`resumed` hands the saved belief to the daemon).

    The serial exchanges run on a worker thread of their own, so that the control
    loop never waits for the port: :meth:`command` hands over the latest wheel
    speeds and returns; the worker sends them (``D``), reads the encoders (``R``)
    and publishes the odometry pose for the next tick. :meth:`healthy` says whether
    every command given was sent within ``stale_s`` (s) of being given (a daemon
    whose other parts took longer than that to open is not unhealthy at its first
    tick). The worker reads the battery every ``battery_period_s`` (s) between
    commands, for the status. :meth:`stop` puts zero speed on
    the wire itself, after any exchange in flight (the driver's lock orders them).
    The worker also writes the state file, at most every ``state_period_s`` (s,
    default every reading at 20 Hz; ~0.2 ms on tmpfs), with the latest belief
    :meth:`remember` was given and the reading it came from: a restarted daemon
    integrates the travel since in one step, as one arc, so the less of the last
    commands' travel it holds besides the robot's run-on after the daemon died, the
    closer the arc (5 Hz left up to 2.4 cm after a kill mid-turn, every reading
    about 1 cm, ``tests/daemon/test_daemon_process.py``).
    """

    def __init__(self, url: str, config: KheperaConfig, initial_pose: Pose, *,
                 stale_s: float = 0.3, worker_nice: int = 5, node: str = "",
                 state_file: str = "", state_period_s: float = 0.05,
                 boot_id_path: Path = BOOT_ID_PATH, battery_period_s: float = 10.0) -> None:
        self.driver = KheperaDriver(url, config)
        self.battery: Battery | None = None
        self.battery_failures = 0
        self.battery_period_s = battery_period_s
        self._next_battery_s = -math.inf
        self._waiting_since_s: float | None = None  # the oldest command not yet sent
        self._initial = initial_pose
        self._reading = _Reading(initial_pose, (0, 0), -math.inf, (0.0, 0.0))
        self._handed = self._reading
        self.stale_s = stale_s
        self.worker_nice = worker_nice
        self.failures = 0
        self.last_error = ""
        self.commands = 0
        self.node = node
        self.state_file = state_file
        self.state_period_s = state_period_s
        self._boot_id_path = boot_id_path
        self._boot_id = ""
        self.resume: dict[str, Any] = {"state_file": state_file or None, "resumed": False}
        self._resumed: PoseState | None = None
        self.state_writes = 0
        self.state_write_failures = 0
        self._belief: tuple[Pose, _Reading] | None = None
        self._saved: tuple[Pose, Pose, tuple[int, int]] | None = None
        self._next_save_s = -math.inf
        self._target: tuple[float, float] | None = None
        self._cv = threading.Condition()
        self._last_ok_s = -float("inf")
        self._closing = False
        self._thread: threading.Thread | None = None
        self._clock = time.monotonic

    async def open(self) -> None:
        await asyncio.to_thread(self._connect)
        self._thread = threading.Thread(target=self._work, name=f"wheels-{self.driver.url}", daemon=True)
        self._thread.start()

    def _connect(self) -> None:
        self.driver.connect(watchdog=True)
        odometry = self.driver.odometry
        assert odometry is not None and odometry.counts is not None
        self._boot_id = read_boot_id(self._boot_id_path)
        state = self._take_up(odometry.counts, self._clock())
        if state is not None:
            odometry.resume(state.odometry, state.counts)
        else:
            odometry.resume(self._initial, odometry.counts)
        self._publish(self.driver.update_odometry())
        self._handed = self._reading
        self._last_ok_s = self._clock()

    def _take_up(self, counts: tuple[int, int], now_s: float) -> PoseState | None:
        """The state a previous daemon left, when it may be taken up; else None, with
        the reason logged and in :attr:`resume`."""
        if not self.state_file:
            self.resume["reason"] = "off"
            return None
        problem: tuple[str, str] | None
        try:
            state = load_state(self.state_file)
        except StateFileError as exc:
            problem = (exc.reason, str(exc))
        else:
            ctx = ResumeContext(self.node, self._boot_id, now_s, counts, self.driver.m_per_count,
                                self.driver.config.encoder_bits, MOTOR_MAX_SPEED_MPS)
            problem = resume_problem(state, ctx)
        if problem is not None:
            reason, why = problem
            refused = self.resume.setdefault("refused", {})
            refused[reason] = refused.get(reason, 0) + 1
            self.resume.update(reason=reason, detail=why)
            level = logging.INFO if reason == "missing" else logging.WARNING
            log.log(level, "%s: starting at the initial pose %s: %s", self.driver.url,
                    _pose_text(self._initial), why)
            return None
        left, right = wheel_travel_m(state, ctx)
        self._resumed = state
        self.resume.update(resumed=True, reason=None, down_s=round(now_s - state.monotonic_s, 3),
                           travel_m=[round(left, 4), round(right, 4)],
                           belief=_pose_dict(state.belief))
        log.info("%s: resuming from %s (belief %s), %.2f s after it was saved; wheel travel "
                 "since %+.3f / %+.3f m", self.state_file, _pose_text(state.odometry),
                 _pose_text(state.belief), now_s - state.monotonic_s, left, right)
        return state

    def resumed(self) -> tuple[Pose, tuple[float, float]] | None:
        """The belief of the state taken up at :meth:`open` and the wheel travel it
        belongs to: none yet (the odometry took up the state's encoder reading, and
        its travel counts from there), or None (started at ``initial_pose``)."""
        s = self._resumed
        return None if s is None else (s.belief, (0.0, 0.0))

    def _publish(self, pose: Pose) -> None:
        odometry = self.driver.odometry
        counts = odometry.counts if odometry is not None else None
        travel = odometry.travel_m if odometry is not None else (0.0, 0.0)
        self._reading = _Reading(pose, counts or (0, 0), self._clock(), travel)

    def _work(self) -> None:
        if self.worker_nice:
            _lower_thread_priority(self.worker_nice)
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._target is not None or self._closing)
                if self._closing:
                    return
                target, self._target = self._target, None
            assert target is not None
            try:
                self.driver.set_speeds(*target)
                self._publish(self.driver.update_odometry())
            except Exception as exc:
                self.failures += 1
                self.last_error = str(exc)
                continue
            self.commands += 1
            self._last_ok_s = self._clock()
            with self._cv:  # a command given during the exchange waits from now
                self._waiting_since_s = None if self._target is None else self._last_ok_s
            if self._last_ok_s >= self._next_battery_s:
                self._next_battery_s = self._last_ok_s + self.battery_period_s
                self._read_battery()
            if self._last_ok_s >= self._next_save_s:
                self._next_save_s = self._last_ok_s + self.state_period_s
                self._save()

    def _read_battery(self) -> None:
        try:
            self.battery = self.driver.read_battery()
        except Exception as exc:  # the status shows the last reading and the count
            self.battery_failures += 1
            self.last_error = f"battery: {exc}"

    def _save(self) -> None:
        """Write the latest belief and its reading to the state file (when it changed)."""
        held = self._belief
        if not self.state_file or held is None:
            return
        belief, reading = held
        key = (belief, reading.pose, reading.counts)
        if key == self._saved:
            return
        state = PoseState(self.node, self._boot_id, reading.time_s, belief, reading.pose,
                          reading.counts)
        try:
            save_state(self.state_file, state)
        except OSError as exc:
            self.state_write_failures += 1
            if self.state_write_failures == 1:
                log.warning("cannot keep the pose in %s (a restart will start at the initial "
                            "pose): %s", self.state_file, exc)
            return
        self._saved = key
        self.state_writes += 1

    async def run(self) -> None:
        return None

    def pose(self) -> Pose:
        self._handed = self._reading
        return self._handed.pose

    def travel_m(self) -> tuple[float, float]:
        """The wheel travel (m) of the reading the last :meth:`pose` handed."""
        return self._handed.travel_m

    def remember(self, belief: Pose) -> None:
        """The pose the Brain was given this tick, computed from the last :meth:`pose`
        (the worker keeps it in the state file with that reading's counts)."""
        self._belief = (belief, self._handed)

    async def command(self, left_mps: float, right_mps: float) -> None:
        with self._cv:
            if self._waiting_since_s is None:
                self._waiting_since_s = self._clock()
            self._target = (left_mps, right_mps)
            self._cv.notify()

    def healthy(self) -> bool:
        since = self._waiting_since_s
        return since is None or self._clock() - since <= self.stale_s

    async def stop(self) -> None:
        with self._cv:
            self._target = None
        await asyncio.to_thread(self.driver.stop)

    async def close(self) -> None:
        with self._cv:
            self._closing = True
            self._target = None
            self._cv.notify()
        t, self._thread = self._thread, None
        if t is not None:
            await asyncio.to_thread(t.join, 5.0)
        await asyncio.to_thread(self.driver.close)
        self._save()

    def snapshot(self) -> Mapping[str, Any]:
        st = self.driver.stats
        return {"url": self.driver.url, "firmware": self.driver.firmware, "commands": self.commands,
                "protocol_errors": st.protocol_errors, "timeouts": st.timeouts,
                "watchdog_stops": st.watchdog_stops, "refused_commands": st.refused_commands,
                "failures": self.failures,
                "healthy": self.healthy(), "last_error": self.last_error or st.last_error,
                "battery": None if self.battery is None else dataclasses.asdict(self.battery),
                "battery_failures": self.battery_failures,
                "resume": {k: dict(v) if isinstance(v, dict) else v for k, v in self.resume.items()},
                "state": {"writes": self.state_writes, "write_failures": self.state_write_failures}}


@dataclasses.dataclass(frozen=True, slots=True)
class _Reading:
    """One odometry reading of the wheel worker: pose (m, rad), the encoder counts it
    belongs to, when it was taken (``time.monotonic()``, s) and the wheels' travel
    since ``open`` (m, left and right)."""

    pose: Pose
    counts: tuple[int, int]
    time_s: float
    travel_m: tuple[float, float]


def _pose_dict(p: Pose) -> dict[str, float]:
    return {"x_m": round(p.x_m, 4), "y_m": round(p.y_m, 4), "theta_rad": round(p.theta_rad, 5)}


def _pose_text(p: Pose) -> str:
    return f"({p.x_m:.3f} m, {p.y_m:.3f} m, {math.degrees(p.theta_rad):.1f} deg)"


class UrgLaser:
    """A Hokuyo URG through :class:`manetd.hw.urg.UrgDriver`'s reader thread.

    The driver's clock is the loop's (``loop.time``), so a scan's ``host_time_s`` is
    comparable with the control tick's time. The thread stores the latest scan (one
    reference assignment); the loop is not woken per scan.
    """

    def __init__(self, url: str, config: UrgConfig, reader_nice: int = 10) -> None:
        self.reader_nice = reader_nice
        self._url = url
        self._config = config
        self.driver: UrgDriver | None = None
        self._latest: LaserScan | None = None
        self._stamps: deque[float] = deque(maxlen=SCAN_RATE_SCANS)  # host times (s)
        self._clock: Callable[[], float] = time.monotonic
        self.state = "starting"

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self._clock = loop.time
        self.driver = UrgDriver(self._url, self._config, clock=loop.time)
        self.driver.start(self._on_scan, self._on_state)

    def _on_scan(self, scan: Scan) -> None:
        self._latest = LaserScan(scan.ranges_m, scan.angles_rad, scan.host_time_s)
        self._stamps.append(scan.host_time_s)

    def scan_rate_hz(self) -> float:
        """Scans a second over the last :data:`SCAN_RATE_SCANS` scans (Hz); 0 when none
        came for a second."""
        t = tuple(self._stamps)
        if len(t) < 2 or t[-1] <= t[0] or self._clock() - t[-1] > 1.0:
            return 0.0
        return (len(t) - 1) / (t[-1] - t[0])

    def _on_state(self, state: str) -> None:
        if self.state == "starting" and self.reader_nice:
            # on the reader thread: yield the core to the control loop when it is due
            _lower_thread_priority(self.reader_nice)
        self.state = state

    async def run(self) -> None:
        return None

    def latest(self) -> LaserScan | None:
        return self._latest

    async def close(self) -> None:
        drv, self.driver = self.driver, None
        if drv is not None:
            await asyncio.to_thread(drv.stop)
            await asyncio.to_thread(drv.close)
            self.state = "closed"

    def snapshot(self) -> Mapping[str, Any]:
        if self.driver is None:
            return {"state": self.state}
        return {"url": self._url, "state": self.state, "scan_rate_hz": round(self.scan_rate_hz(), 2),
                **dataclasses.asdict(self.driver.stats)}
