"""Khepera III (K-Team): ASCII serial codec and driver (m, m/s, s).

Codec (sans-IO, K-Team's Khepera III serial protocol): a command is an upper-case letter,
comma-separated arguments (``l`` prefix = 32 bit) and LF; the reply is the same
letter in lower case with comma-separated values and ``\\r\\n``; ``$`` = unknown
command. ``parse_*`` functions raise only :class:`KheperaProtocolError`.

Driver: :class:`KheperaDriver` over pyserial. ``connect`` reads the firmware (``B``)
and picks the unit factors from it (speed units per m/s, m per encoder count;
both overridable in :class:`KheperaConfig`), stops the wheels, enables the
ultrasound sensors and takes the encoder reference for odometry. ``set_speeds``
takes wheel speeds in m/s, scales both together to the speed limit (keeping the
curvature) and sends ``D``; a speed that is not finite, or units beyond the motor's
top speed (:data:`MOTOR_MAX_SPEED_MPS`), are refused at the encoder
(:class:`KheperaCommandRefusedError`, counted) and the wheels stopped instead. A
watchdog thread sends zero speed when no fresh command came within
``watchdog_timeout_s`` (default 0.5 s); ``close()``, a serial error and interpreter
exit stop the wheels too. Factor and limit ranges: :class:`KheperaConfig`.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import re
import termios
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import serial

from manetd.geometry import Pose
from manetd.hw.odometry import EncoderOdometry
from manetd.hw.porterror import open_error
from manetd.hw.wheelstop import DEFAULT_BAUDRATE
from manetd.loglimit import LogLimiter
from manetd.yamlconf import ConfigError

_log = logging.getLogger(__name__)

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

T = TypeVar("T")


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


# -- configuration ------------------------------------------------------------------


_FACTOR_WHY = "the Khepera III's known factors, halved and doubled"
#: (least, largest, unit, why) of every factor and limit of :class:`KheperaConfig`.
KHEPERA_RANGES: dict[str, tuple[float, float, str, str]] = {
    "speed_units_per_mps": (*SPEED_UNITS_PER_MPS_RANGE, "units per m/s",
                            f"{_FACTOR_WHY} (144010 firmware < 3, 218720 firmware >= 3)"),
    "speed_units_per_mps_old": (*SPEED_UNITS_PER_MPS_RANGE, "units per m/s",
                                f"{_FACTOR_WHY} (144010 firmware < 3)"),
    "speed_units_per_mps_new": (*SPEED_UNITS_PER_MPS_RANGE, "units per m/s",
                                f"{_FACTOR_WHY} (218720 firmware >= 3)"),
    "m_per_count": (*M_PER_COUNT_RANGE, "m",
                    f"{_FACTOR_WHY} (4.629e-05 firmware < 3, 3.068e-05 firmware >= 3)"),
    "m_per_count_old": (*M_PER_COUNT_RANGE, "m", f"{_FACTOR_WHY} (4.629e-05 firmware < 3)"),
    "m_per_count_new": (*M_PER_COUNT_RANGE, "m", f"{_FACTOR_WHY} (3.068e-05 firmware >= 3)"),
    "max_wheel_speed_mps": (MOTOR_MIN_SPEED_MPS, MOTOR_MAX_SPEED_MPS, "m/s",
                            "the motors' regulated minimum to their open-loop top speed"),
    "wheel_diameter_m": (0.0205, 0.082, "m", "the 41 mm wheel, halved and doubled"),
    "axle_m": (0.04425, 0.177, "m", "the 88.5 mm axle, halved and doubled"),
    "watchdog_timeout_s": (0.05, 5.0, "s",
                           "shorter stops the wheels between 20 Hz commands; longer lets a "
                           "robot without a controller drive on for metres"),
    "command_timeout_s": (0.01, 2.0, "s",
                          "a reply takes ~2 ms at 115200 baud; longer blocks the wheel worker"),
    "max_skipped_lines": (0, 64, "lines", "noise lines skipped before a reply"),
    "battery_scale": (1e-6, 1e3, "SI per raw unit", "a scale <= 0 would flip or hide the value"),
}


@dataclass(frozen=True)
class KheperaConfig:
    """Geometry, unit factors and timings (SI). Sources disagree on the geometry and
    the factors depend on the firmware: calibrate, and override here.

    Ranges (:data:`KHEPERA_RANGES`, checked by :meth:`validate`, which the YAML
    loader and :class:`KheperaDriver` call): a wrong factor must not reverse or
    over-drive the wheels.

    - speed factors (``speed_units_per_mps*``): 72005 .. 437440 units per m/s, half
      the old firmware's 144010 to twice the new one's 218720;
    - encoder factors (``m_per_count*``): 1.534e-05 .. 9.258e-05 m, half the new
      firmware's 3.068e-05 to twice the old one's 4.629e-05;
    - ``max_wheel_speed_mps``: 0.0139 .. 0.333 m/s, the motors' regulated minimum
      (2000 units) to their open-loop top speed (48000 units, firmware < 3 units);
    - ``wheel_diameter_m`` 0.0205 .. 0.082 m and ``axle_m`` 0.04425 .. 0.177 m: the
      41 mm wheel and 88.5 mm axle, halved and doubled;
    - ``watchdog_timeout_s`` 0.05 .. 5 s, ``command_timeout_s`` 0.01 .. 2 s,
      ``max_skipped_lines`` 0 .. 64, each ``battery_scale`` 1e-6 .. 1e3.
    """

    baudrate: int = field(default=DEFAULT_BAUDRATE, metadata={"gt": 0})
    wheel_diameter_m: float = field(default=0.041, metadata={"unit": "m"})
    axle_m: float = field(default=0.0885, metadata={"unit": "m"})
    new_units_from_firmware: int = field(default=3, metadata={"ge": 0,
                                                               "doc": "first version of new units"})
    speed_units_per_mps_old: float = SPEED_UNITS_PER_MPS_OLD
    speed_units_per_mps_new: float = SPEED_UNITS_PER_MPS_NEW
    m_per_count_old: float = field(default=M_PER_COUNT_OLD, metadata={"unit": "m"})
    m_per_count_new: float = field(default=M_PER_COUNT_NEW, metadata={"unit": "m"})
    speed_units_per_mps: float | None = None
    m_per_count: float | None = None
    max_wheel_speed_mps: float = field(default=0.298, metadata={"unit": "m/s"})
    encoder_bits: int = field(default=32, metadata={"ge": 8, "le": 64})
    watchdog_timeout_s: float = field(default=0.5, metadata={"unit": "s"})
    command_timeout_s: float = field(default=0.3, metadata={"unit": "s"})
    max_skipped_lines: int = 8
    enable_all_ultrasound: bool = True
    #: Scale of each ``V,k`` raw value to SI (V, A, A, mAh, degC, %): assumed, calibrate.
    battery_scale: tuple[float, float, float, float, float, float] = (
        0.001, 0.001, 0.001, 1.0, 0.1, 1.0)

    def validate(self) -> None:
        """Every factor and limit within :data:`KHEPERA_RANGES`; a
        :class:`~manetd.yamlconf.ConfigError` names the key, the range and why."""
        for key, (lo, hi, unit, why) in KHEPERA_RANGES.items():
            value = getattr(self, key)
            items = value if isinstance(value, tuple) else (value,)
            for i, v in enumerate(items):
                if v is None or ((isinstance(v, int) or math.isfinite(v)) and lo <= v <= hi):
                    continue
                name = f"{key}[{i}]" if isinstance(value, tuple) else key
                raise ConfigError("", name, f"must be in [{lo:.6g}, {hi:.6g}] {unit}, got {v!r}",
                                  f"{why}; calibrate, or leave it out for the default")

    def factors(self, firmware: int) -> tuple[float, float]:
        """(speed units per m/s, m per count) for firmware ``firmware``."""
        new = firmware >= self.new_units_from_firmware
        su = self.speed_units_per_mps
        if su is None:
            su = self.speed_units_per_mps_new if new else self.speed_units_per_mps_old
        mpc = self.m_per_count
        if mpc is None:
            mpc = self.m_per_count_new if new else self.m_per_count_old
        return su, mpc


@dataclass(frozen=True, slots=True)
class Battery:
    """Battery state (V, A, A, mAh, degC, %)."""

    voltage_v: float
    current_a: float
    average_current_a: float
    remaining_mah: float
    temperature_c: float
    percent: float


@dataclass
class KheperaStats:
    commands: int = 0
    protocol_errors: int = 0
    timeouts: int = 0
    skipped_lines: int = 0
    watchdog_stops: int = 0
    refused_commands: int = 0
    last_error: str = ""


def saturate(left_mps: float, right_mps: float, max_mps: float) -> tuple[float, float]:
    """Both wheel speeds scaled by ``max(1, max(|l|, |r|) / max_mps)`` (keeps w/v)."""
    m = max(abs(left_mps), abs(right_mps))
    if m <= max_mps or m == 0.0:
        return left_mps, right_mps
    s = max_mps / m
    return left_mps * s, right_mps * s


# -- driver -------------------------------------------------------------------------


class KheperaDriver:
    """Driver of one Khepera III on ``url`` (see the module docstring).

    Every method is blocking and thread-safe (one lock per port); from asyncio use
    ``asyncio.to_thread``.
    """

    def __init__(self, url: str, config: KheperaConfig | None = None, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.url = url
        self.config = config or KheperaConfig()
        self.config.validate()
        self.clock = clock
        self.stats = KheperaStats()
        self.firmware: tuple[int, int] | None = None
        self.speed_units_per_mps, self.m_per_count = self.config.factors(0)
        self.speed_limit_units = round(MOTOR_MAX_SPEED_MPS * self.speed_units_per_mps)
        self.odometry: EncoderOdometry | None = None
        self._port: serial.SerialBase | None = None
        self._lock = threading.RLock()
        self._last_command_s = 0.0
        self._moving = False
        self._stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        self._closed = False
        self._warnings = LogLimiter(_log, url, noun="warning")

    # -- connection -------------------------------------------------------------

    def connect(self, *, watchdog: bool = True) -> tuple[int, int]:
        """Open the port, read the firmware, stop the wheels, enable ultrasound, take
        the encoder reference; start the watchdog thread. Returns (version, revision)."""
        with self._lock:
            self._close_port()
            try:
                self._port = serial.serial_for_url(self.url, baudrate=self.config.baudrate,
                                                   timeout=self.config.command_timeout_s,
                                                   write_timeout=self.config.command_timeout_s)
            except (serial.SerialException, OSError, ValueError) as exc:
                raise KheperaError(open_error(self.url, exc)) from exc
            self._closed = False
            atexit.register(self.close)
            self.firmware = parse_version(self.transact(b"B\n", "B"))
            self.speed_units_per_mps, self.m_per_count = self.config.factors(self.firmware[0])
            self.speed_limit_units = round(MOTOR_MAX_SPEED_MPS * self.speed_units_per_mps)
            self.stop()
            if self.config.enable_all_ultrasound:
                try:
                    self.transact(encode_command("C", 0, "d31"), "C")
                except KheperaError as exc:
                    _log.warning("%s: cannot enable ultrasound sensors: %s", self.url, exc)
            self.odometry = EncoderOdometry(self.m_per_count, self.config.axle_m,
                                            self.config.encoder_bits)
            self.update_odometry()
        if watchdog:
            self.start_watchdog()
        return self.firmware

    def transact(self, request: bytes, letter: str) -> bytes:
        """Send ``request``, return the reply line to ``letter`` (``\\r\\n`` stripped).
        Lines that are not that reply (stale, noise) are skipped, at most
        ``max_skipped_lines``. Raises :class:`KheperaError` (timeout, port error, ``$``)."""
        with self._lock:
            port = self._port
            if port is None:
                raise KheperaError(f"{self.url}: not connected")
            want = letter.lower().encode("ascii")
            try:
                port.reset_input_buffer()
                port.write(request)
                deadline = self.clock() + self.config.command_timeout_s
                skipped = 0
                while True:
                    raw = port.read_until(b"\n", MAX_REPLY_BYTES)
                    line = raw.rstrip(b"\r\n")
                    if raw.endswith(b"\n"):
                        if line == b"$":
                            self.stats.protocol_errors += 1
                            raise KheperaError(f"{self.url}: {request.strip()!r}: unknown command ($)")
                        if line[:1] == want and (len(line) == 1 or line[1:2] == b","):
                            self.stats.commands += 1
                            return bytes(line)
                        # noise before the reply on the same line: keep its tail
                        tail = line.rfind(want + b",")
                        if tail > 0 or (len(line) > 1 and line.endswith(want)):
                            self.stats.skipped_lines += 1
                            self.stats.commands += 1
                            return line[tail:] if tail > 0 else want
                        skipped += 1
                        self.stats.skipped_lines += 1
                        if skipped > self.config.max_skipped_lines:
                            raise KheperaError(f"{self.url}: {request.strip()!r}: no reply in "
                                               f"{skipped} lines")
                    if self.clock() >= deadline or not raw.endswith(b"\n"):
                        self.stats.timeouts += 1
                        raise KheperaError(f"{self.url}: {request.strip()!r}: no reply within "
                                           f"{self.config.command_timeout_s} s")
            except (serial.SerialException, OSError, termios.error) as exc:
                self.stats.last_error = str(exc)
                self._close_port()
                raise KheperaError(f"{self.url}: port error: {exc}") from exc

    def _parsed(self, request: bytes, letter: str, parse: Callable[[bytes], T]) -> T:
        line = self.transact(request, letter)
        try:
            return parse(line)
        except KheperaProtocolError as exc:
            self.stats.protocol_errors += 1
            self.stats.last_error = str(exc)
            raise KheperaError(f"{self.url}: {exc}") from exc

    # -- motion -----------------------------------------------------------------

    def speed_request(self, left_mps: float, right_mps: float) -> tuple[bytes, int, int]:
        """The ``D`` line and its (left, right) units for wheel speeds (m/s), scaled together to
        ``max_wheel_speed_mps``; :class:`KheperaCommandRefusedError` when a speed is not
        finite or the units would pass the motor's top speed."""
        if not (math.isfinite(left_mps) and math.isfinite(right_mps)):
            raise KheperaCommandRefusedError(f"{self.url}: wheel speeds ({left_mps!r}, {right_mps!r}) "
                                        "m/s are not finite")
        lm, rm = saturate(left_mps, right_mps, self.config.max_wheel_speed_mps)
        lu = round(lm * self.speed_units_per_mps)
        ru = round(rm * self.speed_units_per_mps)
        try:
            return set_speed_command(lu, ru, self.speed_limit_units), lu, ru
        except KheperaProtocolError as exc:
            raise KheperaCommandRefusedError(f"{self.url}: {exc}") from exc

    def set_speeds(self, left_mps: float, right_mps: float) -> tuple[int, int]:
        """Wheel speeds (m/s), scaled together to ``max_wheel_speed_mps``; returns the
        speed units sent. A fresh command for the watchdog. A refused command
        (:meth:`speed_request`) is counted and stops the wheels."""
        with self._lock:
            try:
                request, lu, ru = self.speed_request(left_mps, right_mps)
            except KheperaCommandRefusedError as exc:
                self.stats.refused_commands += 1
                self.stats.last_error = str(exc)
                try:
                    self.stop()
                except KheperaError:
                    self._emergency_stop()
                raise
            try:
                self.transact(request, "D")
            except KheperaError:
                self._emergency_stop()
                raise
            self._last_command_s = self.clock()
            self._moving = lu != 0 or ru != 0
        return lu, ru

    def stop(self) -> None:
        """Zero speed on both wheels."""
        with self._lock:
            self.transact(set_speed_command(0, 0), "D")
            self._moving = False
            self._last_command_s = self.clock()

    def _emergency_stop(self) -> None:
        """Best-effort zero speed after an error (the port may be gone)."""
        port = self._port
        if port is None:
            return
        with contextlib.suppress(serial.SerialException, OSError, termios.error):
            port.write(set_speed_command(0, 0))
            port.flush()
        self._moving = False

    def watchdog_poll(self, now: float) -> bool:
        """Stop the wheels if they move and no fresh command came within the timeout;
        returns whether it stopped them. A robot whose port is gone is tried again at
        every poll, and its warnings are rate-limited (:mod:`manetd.loglimit`: a few per
        10 s, then one line with how many were held back)."""
        with self._lock:
            self._warnings.release(now)
            if not self._moving or now - self._last_command_s <= self.config.watchdog_timeout_s:
                return False
            self._warnings.emit(now, "watchdog", logging.WARNING,
                                f"no speed command for {now - self._last_command_s:.2f} s: "
                                "stopping the wheels")
            self.stats.watchdog_stops += 1
            try:
                self.stop()
            except KheperaError as exc:
                self._warnings.emit(now, "watchdog stop", logging.WARNING, f"watchdog stop failed: {exc}")
                self._emergency_stop()
            return True

    def start_watchdog(self) -> None:
        if self._watchdog is not None:
            return
        self._stop.clear()
        period = self.config.watchdog_timeout_s / 10.0

        def run() -> None:
            while not self._stop.wait(period):
                self.watchdog_poll(self.clock())

        self._watchdog = threading.Thread(target=run, name=f"khepera-watchdog-{self.url}",
                                          daemon=True)
        self._watchdog.start()

    # -- sensors ----------------------------------------------------------------

    def read_speeds(self) -> tuple[float, float]:
        """Measured wheel speeds (m/s)."""
        lu, ru = self._parsed(b"E\n", "E", lambda b: parse_pair(b, "E"))
        return lu / self.speed_units_per_mps, ru / self.speed_units_per_mps

    def read_encoders(self) -> tuple[int, int]:
        """Encoder positions (counts)."""
        return self._parsed(b"R\n", "R", lambda b: parse_pair(b, "R"))

    def update_odometry(self) -> Pose:
        """Read the encoders and integrate the odometry pose (m, rad)."""
        left, right = self.read_encoders()
        assert self.odometry is not None
        return self.odometry.update(left, right)

    def read_ir(self) -> IrReading:
        return self._parsed(b"N\n", "N", parse_ir)

    def read_ultrasound(self, sensor: int = 3) -> UltrasoundReading:
        """Ultrasound sensor ``sensor`` (1..5; 3 is the front one)."""
        if not 1 <= sensor <= 5:
            raise ValueError(f"ultrasound sensor {sensor} not in 1..5")
        return self._parsed(encode_command("G", sensor), "G", parse_ultrasound)

    def read_battery(self) -> Battery:
        vals = []
        for k, scale in enumerate(self.config.battery_scale):
            raw = self._parsed(encode_command("V", k), "V", parse_battery)
            vals.append(float(raw) * scale)
        return Battery(*vals)

    # -- shutdown ---------------------------------------------------------------

    def close(self) -> None:
        """Stop the watchdog, stop the wheels (best effort), close the port. Idempotent."""
        self._stop.set()
        t, self._watchdog = self._watchdog, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=5.0)
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if self._port is not None:
                try:
                    self.stop()
                except KheperaError:
                    self._emergency_stop()
            self._close_port()
        atexit.unregister(self.close)

    def _close_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError, termios.error):
                port.close()

    def __enter__(self) -> KheperaDriver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
