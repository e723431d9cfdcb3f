"""The daemon's recording part: every control tick sampled, written on a thread.

:meth:`Recorder.sample` runs in the control loop after each tick. It only builds
small dicts of what the tick left (pose, EKF covariance, role, path, routing
neighbours and routes, wheel commands, laser state) and puts them on a bounded
queue; a thread of its own encodes them as JSON and writes them
(:class:`manetd.recording.files.RecordingFiles`), flushing every
``flush_interval_s``. When the queue is full (the disk stalls) a record is dropped
and counted, never waited for. Also sampled: one decimated laser scan every
``scan_period_s``, the link table (:func:`manetd.daemon.linktable.neighbour_links`) and
the Brain's counters every ``links_period_s``, and a ``/faults`` log entry whenever
the laser state, the health, a task failure or an error counter changes.

The part never raises: a recording that cannot open or write is logged and shown
in the status (``parts.recording``), and the daemon goes on.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import queue
import secrets
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

from manetd.daemon.config import DaemonConfig
from manetd.daemon.linktable import neighbour_links
from manetd.geometry import Pose
from manetd.mission.routeview import RouteView
from manetd.recording import schemas as sch
from manetd.recording.files import RecordingFiles

log = logging.getLogger("manetd.recording")

_STOP = object()


class _Scan(Protocol):
    @property
    def ranges_m(self) -> Any: ...

    @property
    def angles_rad(self) -> Any: ...

    @property
    def stamp_s(self) -> float: ...


class _Parts(Protocol):
    @property
    def laser(self) -> Any: ...

    @property
    def localizer(self) -> Any: ...

    @property
    def decider(self) -> Any: ...


class RecordedDaemon(Protocol):
    """What the recorder reads of a daemon after a tick (:class:`manetd.daemon.core.Daemon`)."""

    pose: Pose
    last: Any
    wheel_cmd_mps: tuple[float, float]
    laser_state: str
    healthy: bool
    ticks_done: int

    @property
    def parts(self) -> Any: ...

    @property
    def route_view(self) -> RouteView: ...

    @property
    def errors(self) -> Mapping[str, int]: ...

    @property
    def task_failures(self) -> Mapping[str, str]: ...


def _finite(v: Any) -> Any:
    """``v`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v


def encode(data: Mapping[str, Any]) -> bytes:
    """Compact JSON of a message; non-finite numbers become null."""
    try:
        return json.dumps(data, separators=(",", ":"), allow_nan=False).encode()
    except ValueError:
        return json.dumps(_finite(data), separators=(",", ":"), allow_nan=False).encode()


def file_metadata(cfg: DaemonConfig) -> dict[str, str]:
    """The ``manetd`` metadata record: who recorded, with which team and rate, and the
    Brain's link lengths (``r_max_m``, ``hold_m``: what the report's plots draw)."""
    from manetd import __version__

    return {"node": cfg.node.id, "kind": cfg.node.kind, "base": cfg.team.base,
            "agent": cfg.team.agent, "roster": json.dumps(list(cfg.team.roster)),
            "control_rate_hz": repr(cfg.control.rate_hz), "manetd_version": __version__,
            "routing_daemon": cfg.mesh.routing.daemon, "pid": str(os.getpid()),
            "r_max_m": repr(cfg.brain.r_max_m),
            "hold_m": repr(cfg.brain.hold_fraction * cfg.brain.r_max_m)}


class Recorder:
    """The ``recording`` part of one daemon (see the module docstring)."""

    def __init__(self, cfg: DaemonConfig, wall_ns: Callable[[], int] = time.time_ns,
                 files: RecordingFiles | None = None) -> None:
        self.cfg = cfg
        self.rc = cfg.recording
        self.node = cfg.node.id
        self._wall_ns = wall_ns
        self.files = files if files is not None else RecordingFiles(
            self.rc, self.node, file_metadata(cfg), secrets.token_hex(4))
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=self.rc.queue_max)
        self._thread: threading.Thread | None = None
        self.dropped = 0
        self.samples = 0
        self.sample_errors = 0
        self._last_scan_stamp: float | None = None
        self._next_scan_s = -math.inf
        self._next_links_s = -math.inf
        self._laser_state: str | None = None
        self._healthy: bool | None = None
        self._failures: set[str] = set()
        self._errors: dict[str, int] = {}

    # -- part life cycle ----------------------------------------------------------

    async def open(self) -> None:
        """Start the writer thread (which makes the folder and the first file)."""
        self._thread = threading.Thread(target=self._writer, name="manetd-recording", daemon=True)
        self._thread.start()

    async def run(self) -> None:
        return None

    async def close(self) -> None:
        """Write what is queued, finish the file (summary, footer), end the thread."""
        t = self._thread
        if t is None:
            return
        self._thread = None
        while True:
            try:
                self._queue.put(_STOP, timeout=0.1)
                break
            except queue.Full:
                if not t.is_alive():
                    break
        await asyncio.to_thread(t.join, 5.0)
        if t.is_alive():
            log.error("recording: the writer did not finish within 5 s (the file ends unfinished)")

    def snapshot(self) -> Mapping[str, Any]:
        return {**self.files.snapshot(), "dir": str(self.files.folder), "samples": self.samples,
                "dropped": self.dropped, "sample_errors": self.sample_errors}

    # -- the writer thread ----------------------------------------------------------

    def _writer(self) -> None:
        files = self.files
        files.open()
        interval = self.rc.flush_interval_s
        next_flush = time.monotonic() + interval
        while True:
            try:
                item = self._queue.get(timeout=max(0.0, next_flush - time.monotonic()))
            except queue.Empty:
                item = None
            if item is _STOP:
                break
            if item is not None:
                topic, stamp_ns, data = item
                files.write(topic, stamp_ns, encode(data))
            now = time.monotonic()
            if now >= next_flush:
                files.flush()
                next_flush = max(next_flush + interval, now)
        files.close()

    def _put(self, topic: str, stamp_ns: int, data: Mapping[str, Any]) -> None:
        try:
            self._queue.put_nowait((topic, stamp_ns, data))
        except queue.Full:
            self.dropped += 1

    # -- sampling (control loop) ------------------------------------------------------

    def sample(self, d: RecordedDaemon, now_s: float) -> None:
        """Record the tick just done at loop time ``now_s`` (s). Never raises."""
        if self._thread is None:
            return
        try:
            self._sample(d, now_s)
            self.samples += 1
        except Exception as exc:  # a recording bug must not stop the robot
            self.sample_errors += 1
            if self.sample_errors == 1:
                log.exception("recording: sampling a tick failed: %s", exc)

    def _sample(self, d: RecordedDaemon, now_s: float) -> None:
        ns = self._wall_ns()
        out = d.last
        routes = d.route_view
        pose = d.pose
        role = getattr(out.role, "name", None) if out is not None else None
        vel = [out.vx_mps, out.vy_mps] if out is not None else None
        self._put(sch.STATE, ns, {
            "t_mono_s": now_s, "tick": d.ticks_done,
            "pose": {"x_m": pose.x_m, "y_m": pose.y_m, "theta_rad": pose.theta_rad},
            "covariance": self._covariance(d.parts.localizer),
            "role": role.lower() if isinstance(role, str) else None,
            "on_path": bool(out.on_path) if out is not None else False,
            "path": {"predecessor": out.predecessor if out is not None else None,
                     "successor": out.successor if out is not None else None,
                     "hop_to_base": routes.first_hop(self.cfg.team.base),
                     "hop_to_agent": routes.first_hop(self.cfg.team.agent)},
            "neighbours": sorted(routes.neighbours),
            "routes": dict(routes.next_hop),
            "velocity_mps": vel,
            "wheels_mps": [d.wheel_cmd_mps[0], d.wheel_cmd_mps[1]],
            "laser": d.laser_state, "healthy": d.healthy,
        })
        self._put(sch.POSE, ns, sch.pose_in_frame(ns, pose.x_m, pose.y_m, pose.theta_rad))
        laser = d.parts.laser
        if laser is not None and now_s >= self._next_scan_s:
            scan = laser.latest()
            if scan is not None and scan.stamp_s != self._last_scan_stamp:
                self._last_scan_stamp = scan.stamp_s
                self._next_scan_s = now_s + self.rc.scan_period_s
                self._put(sch.SCAN, ns, self._scan(ns, scan, pose))
        if now_s >= self._next_links_s:
            self._next_links_s = now_s + self.rc.links_period_s
            self._put(sch.LINKS, ns, self._links(d, now_s))
        for level, message in self._faults(d):
            self._put(sch.FAULTS, ns, sch.log_entry(ns, level, message, self.node))

    @staticmethod
    def _covariance(localizer: Any) -> list[list[float]] | None:
        cov = getattr(localizer, "covariance", None)
        if not callable(cov):
            return None
        m = cov()
        return [[float(x) for x in row] for row in m]

    def _scan(self, ns: int, scan: _Scan, pose: Pose) -> dict[str, Any]:
        k = self.rc.scan_beam_step
        ranges = scan.ranges_m[::k]
        angles = scan.angles_rad[::k]
        mount = self.cfg.hardware.laser.mount
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        x = pose.x_m + c * mount.x_m - s * mount.y_m
        y = pose.y_m + s * mount.x_m + c * mount.y_m
        n = len(angles)
        return {"timestamp": sch.stamp(ns), "frame_id": sch.FRAME,
                "pose": sch.planar_pose(x, y, pose.theta_rad + mount.theta_rad),
                "start_angle": float(angles[0]) if n else 0.0,
                "end_angle": float(angles[-1]) if n else 0.0,
                # no return (an error code) is 0: outside range_min..range_max in Foxglove
                "ranges": [float(r) if math.isfinite(r) else 0.0 for r in ranges.tolist()],
                "intensities": []}

    def _links(self, d: RecordedDaemon, now_s: float) -> dict[str, Any]:
        brain = dict(d.parts.decider.snapshot())
        pose = {"x_m": d.pose.x_m, "y_m": d.pose.y_m}
        requester = ((brain.get("help") or {}).get("requester") or {})
        return {"t_mono_s": now_s,
                "links": neighbour_links(pose, brain, self.cfg.mesh.routing.daemon),
                "help_requests_sent": int(requester.get("requests_sent", 0) or 0),
                "outbound_end": brain.get("outbound_end"),
                "waypoint_index": brain.get("waypoint_index")}

    def _faults(self, d: RecordedDaemon) -> Sequence[tuple[int, str]]:
        out: list[tuple[int, str]] = []
        if d.laser_state != self._laser_state:
            level = sch.LOG_INFO if d.laser_state in ("fresh", "none") else sch.LOG_WARNING
            out.append((level, f"laser {d.laser_state}"))
            self._laser_state = d.laser_state
        if d.healthy != self._healthy:
            if self._healthy is not None or not d.healthy:
                out.append((sch.LOG_INFO if d.healthy else sch.LOG_ERROR,
                            "healthy" if d.healthy else "unhealthy"))
            self._healthy = d.healthy
        for name, why in d.task_failures.items():
            if name not in self._failures:
                self._failures.add(name)
                out.append((sch.LOG_ERROR, f"task {name} failed: {why}"))
        for name, count in d.errors.items():
            if count != self._errors.get(name, 0):
                out.append((sch.LOG_WARNING, f"error {name}: {count}"))
                self._errors[name] = count
        return out
