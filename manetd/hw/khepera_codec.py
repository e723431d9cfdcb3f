"""Khepera III (K-Team) ASCII serial codec (sans-IO; m, m/s): unit factors and motor
limits, command encoding and reply parsing, sensor readings.

K-Team's Khepera III serial protocol: a command is an upper-case letter,
comma-separated arguments (``l`` prefix = 32 bit) and LF; the reply is the same
letter in lower case with comma-separated values and ``\\r\\n``; ``$`` = unknown
command. ``parse_*`` functions raise only :class:`KheperaProtocolError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

#: Order of the 11 IR values of the ``N`` reply.
IR_NAMES = ("back_left", "left_90", "left_45", "front_left", "front_right", "right_45",
            "right_90", "back_right", "back", "ground_right", "ground_left")

_INT_RE = re.compile(rb"-?[0-9]{1,11}")
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1
MAX_REPLY_BYTES = 512

SPEED_UNITS_PER_MPS_OLD = 144010.0
"""Speed units per m/s of firmware < 3 (144.01 per mm/s)."""
SPEED_UNITS_PER_MPS_NEW = 218720.0
"""Speed units per m/s of firmware >= 3 (218.72 per mm/s)."""
M_PER_COUNT_OLD = 0.04629e-3
"""Wheel travel per encoder count (m), firmware < 3."""
M_PER_COUNT_NEW = 0.03068e-3
"""Wheel travel per encoder count (m), firmware >= 3."""
MOTOR_MAX_SPEED_MPS = 48000 / SPEED_UNITS_PER_MPS_OLD
"""The motors' top wheel speed (m/s, 0.333): the firmware's open-loop limit, 48000
units of firmware < 3."""
MOTOR_MIN_SPEED_MPS = 2000 / SPEED_UNITS_PER_MPS_OLD
"""The slowest regulated wheel speed (m/s, 0.0139): 2000 units of firmware < 3."""
SPEED_UNITS_PER_MPS_RANGE = (0.5 * SPEED_UNITS_PER_MPS_OLD, 2.0 * SPEED_UNITS_PER_MPS_NEW)
"""Accepted speed factors (units per m/s): half the old firmware's to twice the new one's."""
M_PER_COUNT_RANGE = (0.5 * M_PER_COUNT_NEW, 2.0 * M_PER_COUNT_OLD)
"""Accepted encoder factors (m per count): half the new firmware's to twice the old one's."""
MAX_SPEED_UNITS = round(MOTOR_MAX_SPEED_MPS * SPEED_UNITS_PER_MPS_RANGE[1])
"""Largest wheel speed :func:`set_speed_command` puts on the wire (units): the motor's
top speed at the largest accepted speed factor."""


class KheperaProtocolError(ValueError):
    """A Khepera reply is malformed; ``str()`` says what was wrong."""


class KheperaUnknownCommandError(KheperaProtocolError):
    """The robot answered ``$``: it does not know the command."""


class KheperaError(Exception):
    """The robot cannot be used: port error, timeout, bad reply during a command."""


class KheperaCommandRefusedError(KheperaError):
    """A wheel command was not sent: not finite, or outside the wire's speed range.
    The driver counts it (``KheperaStats.refused_commands``) and stops the wheels."""


# -- codec -------------------------------------------------------------------------


def encode_command(letter: str, *args: int | str) -> bytes:
    """``letter`` and its arguments as a request line (ints get the ``l`` prefix
    when they do not fit 8 bits; strings are sent as given, e.g. ``"d31"``)."""
    if len(letter) != 1 or not "A" <= letter <= "Z":
        raise KheperaProtocolError(f"command {letter!r} must be one upper-case letter")
    parts = [letter]
    for a in args:
        if isinstance(a, str):
            if not re.fullmatch(r"[a-z]?-?[0-9]{1,11}", a):
                raise KheperaProtocolError(f"argument {a!r} is not a (prefixed) number")
            parts.append(a)
        else:
            if not INT32_MIN <= a <= INT32_MAX:
                raise KheperaProtocolError(f"argument {a} does not fit 32 bits")
            parts.append(str(a) if 0 <= a <= 255 else f"l{a}")
    return ",".join(parts).encode("ascii") + b"\n"


def set_speed_command(left_units: int, right_units: int, limit_units: int = MAX_SPEED_UNITS) -> bytes:
    """``D,l<left>,l<right>`` (speed units of the firmware). Refuses (raises
    :class:`KheperaProtocolError`) a speed that is not an integer or beyond
    ``limit_units`` either way (at most :data:`MAX_SPEED_UNITS`)."""
    limit = min(limit_units, MAX_SPEED_UNITS)
    for side, units in (("left", left_units), ("right", right_units)):
        if isinstance(units, bool) or not isinstance(units, int):
            raise KheperaProtocolError(f"D: {side} speed {units!r} is not an integer")
        if not -limit <= units <= limit:
            raise KheperaProtocolError(f"D: {side} speed {units} units is beyond +-{limit}")
    return f"D,l{left_units},l{right_units}\n".encode("ascii")


def parse_reply(line: bytes, letter: str) -> list[bytes]:
    """Fields after the reply letter of ``line`` (line end stripped) to command
    ``letter``; ``$`` raises :class:`KheperaUnknownCommandError`."""
    if len(line) > MAX_REPLY_BYTES:
        raise KheperaProtocolError(f"reply of {len(line)} bytes is too long")
    body = line.rstrip(b"\r\n")
    if body == b"$":
        raise KheperaUnknownCommandError(f"{letter}: unknown command ($)")
    want = letter.lower().encode("ascii", "replace")
    if not body or body[:1] != want:
        raise KheperaProtocolError(f"reply {body[:30]!r} is not an answer to {letter!r}")
    if len(body) == 1:
        return []
    if body[1:2] != b",":
        raise KheperaProtocolError(f"reply {body[:30]!r}: expected ',' after {want!r}")
    return body[2:].split(b",")


def parse_int(field_b: bytes, what: str) -> int:
    """A signed decimal field (32 bit)."""
    f = field_b.strip()
    if not _INT_RE.fullmatch(f):
        raise KheperaProtocolError(f"{what}: {field_b[:20]!r} is not an integer")
    v = int(f)
    if not INT32_MIN <= v <= INT32_MAX:
        raise KheperaProtocolError(f"{what}: {v} does not fit 32 bits")
    return v


def parse_ints(fields: list[bytes], n: int, what: str) -> tuple[int, ...]:
    if len(fields) != n:
        raise KheperaProtocolError(f"{what}: {len(fields)} values, expected {n}")
    return tuple(parse_int(f, what) for f in fields)


def parse_version(line: bytes) -> tuple[int, int]:
    """``b,version,revision`` -> (version, revision)."""
    v = parse_ints(parse_reply(line, "B"), 2, "B")
    return v[0], v[1]


def parse_pair(line: bytes, letter: str) -> tuple[int, int]:
    """``e,l,r`` / ``r,l,r`` -> (left, right)."""
    v = parse_ints(parse_reply(line, letter), 2, letter)
    return v[0], v[1]


@dataclass(frozen=True, slots=True)
class IrReading:
    """The 11 IR proximity values (raw, 0..4095, higher = closer) in
    :data:`IR_NAMES` order and the robot's timestamp (ms)."""

    values: tuple[int, ...]
    timestamp_ms: int

    def by_name(self) -> dict[str, int]:
        return dict(zip(IR_NAMES, self.values, strict=True))


def parse_ir(line: bytes) -> IrReading:
    v = parse_ints(parse_reply(line, "N"), 12, "N")
    return IrReading(values=v[:11], timestamp_ms=v[11])


@dataclass(frozen=True, slots=True)
class UltrasoundReading:
    """One ultrasound sensor: number of echoes, then up to 5 echoes (distance m,
    amplitude, time ms) and the noise level."""

    echoes: int
    distances_m: tuple[float, ...]
    amplitudes: tuple[int, ...]
    times_ms: tuple[int, ...]
    noise: int

    @property
    def nearest_m(self) -> float:
        """Distance (m) of the first echo, ``inf`` without echo."""
        return self.distances_m[0] if self.echoes > 0 else float("inf")


def parse_ultrasound(line: bytes) -> UltrasoundReading:
    v = parse_ints(parse_reply(line, "G"), 17, "G")
    echoes = v[0]
    if not 0 <= echoes <= 5:
        raise KheperaProtocolError(f"G: echo count {echoes} not in 0..5")
    d = tuple(v[1 + 3 * i] / 100.0 for i in range(echoes))
    a = tuple(v[2 + 3 * i] for i in range(echoes))
    t = tuple(v[3 + 3 * i] for i in range(echoes))
    return UltrasoundReading(echoes=echoes, distances_m=d, amplitudes=a, times_ms=t, noise=v[16])


def parse_battery(line: bytes) -> int:
    """``v,value`` (raw value of the selected battery field)."""
    return parse_ints(parse_reply(line, "V"), 1, "V")[0]


@dataclass(frozen=True, slots=True)
class Battery:
    """Battery state (V, A, A, mAh, degC, %)."""

    voltage_v: float
    current_a: float
    average_current_a: float
    remaining_mah: float
    temperature_c: float
    percent: float
