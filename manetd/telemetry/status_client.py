"""The agent's position from the local manetd status socket, polled off the send path.

Contract (served by the daemon): a Unix stream socket; the client connects, sends
``status\\n``; the server answers one JSON object and ``\\n`` and closes. The object
may carry ``"pose": {"x_m": float, "y_m": float, "theta_rad": float}``.

:func:`pose_from_status` is sans-IO and raises only :class:`StatusAnswerError`; the
exchange itself is :func:`manetd.daemon.status_query.query_status`, shared with ``manetd status``.
:class:`PosePoller` queries in its own thread at a low rate (timeout 0.2 s by
default) and keeps the last known pose, so the sender never waits for the socket.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import dataclass
from typing import Any

from manetd.daemon.status import StatusError
from manetd.daemon.status_query import StatusAnswerError, parse_answer
from manetd.daemon.status_query import query_status as query_daemon_status
from manetd.geometry import Pose


def pose_from_status(obj: dict[str, Any]) -> Pose | None:
    """The pose in one decoded status answer (None when the daemon reports no pose).

    Raises :class:`StatusAnswerError` (a :class:`StatusError`) when ``pose`` is not
    three finite numbers ``x_m``, ``y_m``, ``theta_rad``.
    """
    pose = obj.get("pose")
    if pose is None:
        return None
    if not isinstance(pose, dict):
        raise StatusAnswerError("'pose' is not an object")
    values: list[float] = []
    for key in ("x_m", "y_m", "theta_rad"):
        v = pose.get(key)
        f = math.nan
        if isinstance(v, int | float) and not isinstance(v, bool):
            with contextlib.suppress(OverflowError):  # an int beyond float range
                f = float(v)
        if not math.isfinite(f):
            raise StatusAnswerError(f"pose.{key} is {_quote(v)}, not a finite number")
        values.append(f)
    return Pose(values[0], values[1], values[2])


def _quote(value: object, limit: int = 40) -> str:
    """``repr`` of a hostile value, cut to ``limit`` characters."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**limit else "a huge integer"
    return text if len(text) <= limit else text[:limit] + "..."


def parse_status_reply(data: bytes) -> Pose | None:
    """The pose in one raw status reply; :class:`StatusError` on anything else."""
    return pose_from_status(parse_answer(data))


def query_status(path: str, timeout_s: float) -> Pose | None:
    """Ask the status socket at ``path`` once, the whole exchange within ``timeout_s`` (s);
    :class:`StatusError` when it cannot be reached or answers wrongly."""
    return pose_from_status(query_daemon_status(path, timeout_s))


@dataclass(frozen=True, slots=True)
class PoseSample:
    """A pose and the monotonic time (s) it was read."""

    pose: Pose
    read_at_s: float


class PosePoller:
    """Polls the status socket every ``interval_s`` (s) in a daemon thread.

    :meth:`latest` returns the last pose read no more than ``max_age_s`` (s) ago, or
    None; it never blocks on the socket. ``failures`` counts queries that failed
    (absent socket, timeout, bad reply), ``bad_answers`` those of them that got an
    answer it could not use (not JSON, too deep, numbers out of range, no pose of
    three finite numbers); ``last_error`` says why the last one failed. Nothing an
    answer holds stops the thread.
    """

    def __init__(self, path: str, *, interval_s: float = 0.5, timeout_s: float = 0.2,
                 max_age_s: float = 5.0) -> None:
        self.path = path
        self.interval_s = interval_s
        self.timeout_s = timeout_s
        self.max_age_s = max_age_s
        self.queries = 0
        self.failures = 0
        self.bad_answers = 0
        self.last_error = ""
        self._sample: PoseSample | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def poll_once(self) -> None:
        """One query; updates the last known pose on success."""
        self.queries += 1
        try:
            pose = query_status(self.path, self.timeout_s)
        except (OSError, StatusError) as exc:
            self.failures += 1
            if isinstance(exc, StatusAnswerError):
                self.bad_answers += 1
            self.last_error = str(exc) or type(exc).__name__
            return
        if pose is not None:
            self._sample = PoseSample(pose, time.monotonic())  # one reference swap: atomic

    def latest(self, now_s: float | None = None) -> Pose | None:
        """The last pose read within ``max_age_s`` before ``now_s`` (monotonic s), else None."""
        sample = self._sample
        if sample is None:
            return None
        now = time.monotonic() if now_s is None else now_s
        return sample.pose if now - sample.read_at_s <= self.max_age_s else None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="pose-poller", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.poll_once()
            except Exception as exc:  # a bug must not end the pose for the whole run
                self.failures += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
            self._stop.wait(self.interval_s)

    def close(self) -> None:
        """Stop the thread (idempotent); waits at most one query timeout."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(self.timeout_s + 1.0)
            self._thread = None
