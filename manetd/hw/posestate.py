"""Where the robot is, kept across daemon restarts: the pose state file (m, rad, s).

The Khepera III counts its wheel encoders on the robot whatever its host does: a
daemon that is killed and started again (by systemd, by the testbed) finds the
counters where the wheels left them. So the daemon keeps, a few times a second, a
small file (:class:`PoseState`, JSON, one line):

========================  =====================================================
``version``               1
``node``                  the node id that wrote it
``boot_id``               ``/proc/sys/kernel/random/boot_id`` when written
``monotonic_s``           ``time.monotonic()`` (s) of the encoder reading
``belief``                ``[x_m, y_m, theta_rad]``: the pose the Brain was given
``odometry``              ``[x_m, y_m, theta_rad]``: the odometry pose of the reading
                          the belief was computed from (the same as ``belief``
                          without the EKF)
``counts``                ``[left, right]``: the encoder reading of that pose
========================  =====================================================

A starting daemon takes it up (:func:`resume_problem` says why not) only when it is
its own (``node``), from this boot (``boot_id``: a reboot resets the Khepera too)
and when each wheel's travel since (counts now - saved counts, m) is one the motors
could make in the time elapsed (:data:`manetd.hw.khepera_codec.MOTOR_MAX_SPEED_MPS` x
elapsed + :data:`TRAVEL_MARGIN_M`): otherwise the robot was reset, or the file is
not about these counters. Then the odometry resumes from ``odometry`` at
``counts`` (its next reading integrates the travel made while no daemon ran) and
the EKF from ``belief``.

The file is written atomically (a temporary file in the same folder, then
``os.replace``), read without following it into a FIFO or device (regular files of
at most :data:`MAX_STATE_BYTES` only), and parsed by :func:`decode_state`, which
raises only :class:`StateFileError` whose :attr:`~StateFileError.reason` is a
short key for counting (``missing``, ``unreadable``, ``too_large``, ``malformed``,
``unknown_version``, ``bad_field``); :func:`resume_problem` adds ``other_node``,
``no_boot_id``, ``other_boot``, ``clock`` and ``impossible_travel``.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from manetd.geometry import Pose, wrap_angle
from manetd.hw.odometry import counter_delta

STATE_VERSION = 1
MAX_STATE_BYTES = 4096
"""A state file is ~250 bytes; anything beyond this is not one."""
MAX_COORDINATE_M = 1.0e6
"""Largest accepted coordinate (m) of a saved pose."""
MAX_NODE_CHARS = 64
TRAVEL_MARGIN_M = 0.05
"""Travel (m) accepted on top of top speed x elapsed time: encoder quantisation and
the reading's own timing."""
BOOT_ID_PATH = Path("/proc/sys/kernel/random/boot_id")
_BOOT_ID_RE = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
_COUNT_LIMIT = 1 << 63
_KEYS = ("version", "node", "boot_id", "monotonic_s", "belief", "odometry", "counts")


class StateFileError(ValueError):
    """A state file cannot be used; :attr:`reason` is a short key, ``str()`` says why."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class PoseState:
    """What a daemon believed at one encoder reading (see the module docstring)."""

    node: str
    boot_id: str
    monotonic_s: float
    belief: Pose
    odometry: Pose
    counts: tuple[int, int]


# -- codec (sans-IO) ---------------------------------------------------------------


def _pose_list(p: Pose) -> list[float]:
    return [p.x_m, p.y_m, p.theta_rad]


def encode_state(state: PoseState) -> bytes:
    """``state`` as one JSON line (UTF-8)."""
    doc = {"version": STATE_VERSION, "node": state.node, "boot_id": state.boot_id,
           "monotonic_s": state.monotonic_s, "belief": _pose_list(state.belief),
           "odometry": _pose_list(state.odometry), "counts": list(state.counts)}
    return (json.dumps(doc, allow_nan=False, separators=(",", ":")) + "\n").encode("utf-8")


def _refuse_constant(name: str) -> float:
    raise StateFileError("malformed", f"{name} is not a finite number")


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise StateFileError("bad_field", f"{what} is not a number")
    v = float(value)
    if not math.isfinite(v):
        raise StateFileError("bad_field", f"{what} is not finite")
    return v


def _pose(value: object, what: str) -> Pose:
    if not isinstance(value, list) or len(value) != 3:
        raise StateFileError("bad_field", f"{what} is not [x_m, y_m, theta_rad]")
    x, y, th = (_number(v, f"{what}[{i}]") for i, v in enumerate(value))
    for name, v in (("x_m", x), ("y_m", y)):
        if abs(v) > MAX_COORDINATE_M:
            raise StateFileError("bad_field", f"{what} {name} {v:.6g} m is beyond "
                                 f"+-{MAX_COORDINATE_M:g} m")
    if abs(th) > math.pi + 1e-9:
        raise StateFileError("bad_field", f"{what} theta_rad {th:.6g} is outside [-pi, pi]")
    return Pose(x, y, wrap_angle(th))


def _counts(value: object) -> tuple[int, int]:
    if not isinstance(value, list) or len(value) != 2:
        raise StateFileError("bad_field", "counts is not [left, right]")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, int) or not -_COUNT_LIMIT <= v < _COUNT_LIMIT:
            raise StateFileError("bad_field", f"counts[{i}] is not a 64-bit integer")
        out.append(v)
    return out[0], out[1]


def decode_state(data: bytes) -> PoseState:
    """A :class:`PoseState` from a file's bytes; :class:`StateFileError` otherwise."""
    if len(data) > MAX_STATE_BYTES:
        raise StateFileError("too_large", f"{len(data)} bytes, a state file has at most "
                             f"{MAX_STATE_BYTES}")
    try:
        doc: Any = json.loads(data.decode("utf-8"), parse_constant=_refuse_constant)
    except StateFileError:
        raise
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise StateFileError("malformed", f"not a JSON state: {str(exc)[:80]}") from None
    if not isinstance(doc, dict):
        raise StateFileError("malformed", "not a JSON object")
    missing = [k for k in _KEYS if k not in doc]
    if missing:
        raise StateFileError("bad_field", f"missing {', '.join(missing)}")
    if doc["version"] != STATE_VERSION or isinstance(doc["version"], bool):
        raise StateFileError("unknown_version", f"version {str(doc['version'])[:20]!r}, "
                             f"this daemon reads {STATE_VERSION}")
    node, boot = doc["node"], doc["boot_id"]
    if not isinstance(node, str) or not 0 < len(node) <= MAX_NODE_CHARS:
        raise StateFileError("bad_field", "node is not a node id")
    if not isinstance(boot, str) or not (boot == "" or _BOOT_ID_RE.fullmatch(boot)):
        raise StateFileError("bad_field", "boot_id is not a boot id")
    mono = _number(doc["monotonic_s"], "monotonic_s")
    if mono < 0.0:
        raise StateFileError("bad_field", "monotonic_s is negative")
    return PoseState(node, boot, mono, _pose(doc["belief"], "belief"),
                     _pose(doc["odometry"], "odometry"), _counts(doc["counts"]))


# -- the decision (sans-IO) --------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ResumeContext:
    """What the starting daemon knows: its ``node`` id, this ``boot_id`` ("" when
    unknown), ``monotonic_s`` (s) and ``counts`` of its first encoder reading, the
    encoder factor ``m_per_count`` (m), ``counter_bits`` and the wheels' top speed
    ``max_speed_mps`` (m/s)."""

    node: str
    boot_id: str
    monotonic_s: float
    counts: tuple[int, int]
    m_per_count: float
    counter_bits: int
    max_speed_mps: float
    margin_m: float = TRAVEL_MARGIN_M


def wheel_travel_m(state: PoseState, now: ResumeContext) -> tuple[float, float]:
    """Each wheel's travel (m, signed) from the saved reading to ``now.counts``."""
    bits, mpc = now.counter_bits, now.m_per_count
    return (counter_delta(now.counts[0], state.counts[0], bits) * mpc,
            counter_delta(now.counts[1], state.counts[1], bits) * mpc)


def resume_problem(state: PoseState, now: ResumeContext) -> tuple[str, str] | None:
    """Why ``state`` must not be taken up (reason key, message), or None when it can."""
    if state.node != now.node:
        return "other_node", f"written by node {state.node!r}, this is {now.node!r}"
    if not now.boot_id:
        return "no_boot_id", f"cannot tell this boot from another ({BOOT_ID_PATH} unreadable)"
    if state.boot_id != now.boot_id:
        return "other_boot", (f"written during boot {state.boot_id or '(unknown)'}, this is "
                              f"{now.boot_id}: the robot was restarted")
    elapsed = now.monotonic_s - state.monotonic_s
    if elapsed < 0.0:
        return "clock", f"written {-elapsed:.3f} s in the future of this boot's clock"
    limit = now.max_speed_mps * elapsed + now.margin_m
    for side, travel in zip(("left", "right"), wheel_travel_m(state, now), strict=True):
        if abs(travel) > limit:
            return "impossible_travel", (
                f"the {side} wheel travelled {travel:+.3f} m in {elapsed:.3f} s, at most "
                f"{limit:.3f} m is possible at {now.max_speed_mps:.3f} m/s: the Khepera's "
                "counters were reset, or these are not its counts")
    return None


# -- files -------------------------------------------------------------------------


def read_boot_id(path: Path = BOOT_ID_PATH) -> str:
    """This boot's id ("" when it cannot be read)."""
    try:
        text = path.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return ""
    return text if _BOOT_ID_RE.fullmatch(text) else ""


def load_state(path: str | Path) -> PoseState:
    """Read and decode the state file ``path``: a regular file (not followed into a
    FIFO or a device, so it never blocks) of at most :data:`MAX_STATE_BYTES`."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | os.O_NOCTTY)
    except FileNotFoundError:
        raise StateFileError("missing", f"{path}: no state file") from None
    except OSError as exc:
        raise StateFileError("unreadable", f"{path}: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise StateFileError("unreadable", f"{path}: not a regular file")
        if st.st_size > MAX_STATE_BYTES:
            raise StateFileError("too_large", f"{path}: {st.st_size} bytes, a state file has "
                                 f"at most {MAX_STATE_BYTES}")
        data = os.read(fd, MAX_STATE_BYTES + 1)
    except OSError as exc:
        raise StateFileError("unreadable", f"{path}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    return decode_state(data)


def save_state(path: str | Path, state: PoseState) -> None:
    """Write ``state`` to ``path`` atomically (``PATH.tmp``, then ``os.replace``);
    raises OSError."""
    target = Path(path)
    tmp = target.with_name(target.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o640)
    try:
        os.write(fd, encode_state(state))
    finally:
        os.close(fd)
    os.replace(tmp, target)
