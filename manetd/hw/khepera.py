"""Khepera III (K-Team): the serial driver (m, m/s, s). The codec it speaks:
:mod:`manetd.hw.khepera_codec`; its configuration: :mod:`manetd.hw.khepera_config`.

Driver: :class:`KheperaDriver` over pyserial. ``connect`` reads the firmware (``B``)
and picks the unit factors from it (speed units per m/s, m per encoder count;
both overridable in :class:`KheperaConfig`), stops the wheels, enables the
ultrasound sensors and takes the encoder reference for odometry. ``set_speeds``
takes wheel speeds in m/s, scales both together to the speed limit (keeping the
curvature) and sends ``D``; a speed that is not finite, or units beyond the motor's
top speed (:data:`MOTOR_MAX_SPEED_MPS`), are refused at the encoder
(:class:`~manetd.hw.khepera_codec.KheperaCommandRefusedError`, counted) and the wheels stopped instead. A
watchdog thread sends zero speed when no fresh command came within
``watchdog_timeout_s`` (default 0.5 s); ``close()``, a serial error and interpreter
exit stop the wheels too. Factor and limit ranges: :class:`KheperaConfig`.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import termios
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import serial

from manetd.geometry import Pose
from manetd.hw.khepera_codec import (
    MAX_REPLY_BYTES,
    MOTOR_MAX_SPEED_MPS,
    Battery,
    IrReading,
    KheperaCommandRefusedError,
    KheperaError,
    KheperaProtocolError,
    UltrasoundReading,
    encode_command,
    parse_battery,
    parse_ir,
    parse_pair,
    parse_ultrasound,
    parse_version,
    set_speed_command,
)
from manetd.hw.khepera_config import KheperaConfig
from manetd.hw.odometry import EncoderOdometry
from manetd.hw.porterror import open_port
from manetd.loglimit import LogLimiter

_log = logging.getLogger(__name__)

T = TypeVar("T")


def _read_line(port: serial.SerialBase, pending: bytearray) -> bytes:
    """``port.read_until(b"\\n", MAX_REPLY_BYTES)``: a line with its ``\\n``, or what came
    before the port's timeout or the size limit, but read as the bytes arrive rather
    than one ``read(1)`` (a ``select`` and a ``read``) a byte: a third of the driver's
    time. Bytes read past the line stay in ``pending`` (never more than the limit)
    for the next call: one request's lines; the next request starts from an empty
    input buffer anyway."""
    deadline = None if port.timeout is None else time.monotonic() + port.timeout
    while True:
        end = pending.find(b"\n", 0, MAX_REPLY_BYTES)
        if end < 0 and len(pending) < MAX_REPLY_BYTES:
            chunk = port.read(max(1, min(port.in_waiting, MAX_REPLY_BYTES - len(pending))))
            pending += chunk
            if chunk and (deadline is None or time.monotonic() < deadline):
                continue
            end = pending.find(b"\n", 0, MAX_REPLY_BYTES)
        n = end + 1 if end >= 0 else len(pending)
        line = bytes(pending[:n])
        del pending[:n]
        return line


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
            self._port = open_port(self.url, self.config.baudrate, self.config.command_timeout_s,
                                   self.config.command_timeout_s, KheperaError)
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
                pending = bytearray()
                while True:
                    raw = _read_line(port, pending)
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
