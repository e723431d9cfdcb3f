"""A fake Khepera III on a pseudo-terminal, speaking its ASCII protocol.

``FakeKhepera()`` answers B, D, E, R, I, N, G, C, V and Z with ``\\r\\n`` line ends
and ``$`` for an unknown command. It records every wheel speed command (``D``)
with the time it arrived on the fake's side (:meth:`FakeKhepera.speed_commands`,
:meth:`FakeKhepera.wait_for_command`), so tests measure the driver's watchdog.

Without a world, the fake integrates its wheel speeds into wheel travel (the
encoders) and a pose (:attr:`FakeKhepera.pose`, differential drive). With
:class:`KheperaHooks` the simulator's world is attached: ``on_speeds`` receives
every wheel speed command (m/s), ``wheel_travel`` gives the encoders' source (m of
travel per wheel), ``ir`` and ``ultrasound`` give the sensor values.

Faults (besides those of :class:`~manetd.hw.ptydevice.PtyDevice`: garbage, stall,
disappear/reappear): :meth:`FakeKhepera.reject` (answer a command with ``$``),
``firmware=(2, 0)`` (old firmware: old unit factors), ``encoder_start`` (counters
near their wrap).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from manetd.geometry import Pose
from manetd.hw.khepera_config import KheperaConfig
from manetd.hw.ptydevice import PtyDevice
from manetd.loc.odometry import compose, delta_from_wheels


@dataclass(frozen=True, slots=True)
class SpeedCommand:
    """A ``D`` command as the fake received it: time (s, fake's clock), units, m/s."""

    time_s: float
    left_units: int
    right_units: int
    left_mps: float
    right_mps: float

    @property
    def is_stop(self) -> bool:
        return self.left_units == 0 and self.right_units == 0


@dataclass(frozen=True)
class KheperaHooks:
    """How a world drives the fake: all optional, all called on the fake's thread.

    ``on_speeds(left_mps, right_mps, time_s)``: a wheel speed command arrived.
    ``wheel_travel(time_s) -> (left_m, right_m)``: total wheel travel (encoders).
    ``ir() -> 11 raw values``; ``ultrasound() -> 5 distances (m, inf = no echo)``.
    """

    on_speeds: Callable[[float, float, float], None] | None = None
    wheel_travel: Callable[[float], tuple[float, float]] | None = None
    ir: Callable[[], Sequence[int]] | None = None
    ultrasound: Callable[[], Sequence[float]] | None = None


class FakeKhepera(PtyDevice):
    """Fake Khepera III on a pty; see the module docstring."""

    def __init__(self, *, firmware: tuple[int, int] = (3, 0), config: KheperaConfig | None = None,
                 hooks: KheperaHooks | None = None, pose: Pose | None = None,
                 encoder_start: tuple[int, int] = (0, 0), battery: Sequence[int] = (
                     7400, -250, -240, 1100, 285, 80),
                 name: str = "khepera0", link_dir: str | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.firmware = firmware
        self.config = config or KheperaConfig()
        self.hooks = hooks or KheperaHooks()
        self.battery = tuple(battery)
        self.units_per_mps, self.m_per_count = self.config.factors(firmware[0])
        self._cond = threading.Condition()
        self._commands: deque[SpeedCommand] = deque(maxlen=100_000)
        self._rejected: set[str] = set()
        self.clock = clock
        self._pose = pose or Pose(0.0, 0.0, 0.0)
        self._travel = [0.0, 0.0]
        self._speed_units = (0, 0)
        self._encoder_offset = [int(encoder_start[0]), int(encoder_start[1])]
        self._t_last = clock()
        self._t0 = clock()
        super().__init__(name, link_dir=link_dir, clock=clock)

    # -- observation and faults ----------------------------------------------------

    def speed_commands(self) -> list[SpeedCommand]:
        with self._cond:
            return list(self._commands)

    def wait_for_command(self, pred: Callable[[SpeedCommand], bool], after_s: float,
                         timeout_s: float) -> SpeedCommand | None:
        """The first recorded command after ``after_s`` (fake's clock) for which
        ``pred`` holds, waiting up to ``timeout_s``; ``None`` on timeout."""
        def find() -> SpeedCommand | None:
            return next((c for c in self._commands if c.time_s > after_s and pred(c)), None)
        with self._cond:
            self._cond.wait_for(lambda: find() is not None, timeout_s)
            return find()

    def reject(self, letter: str, on: bool = True) -> None:
        """Answer command ``letter`` with ``$`` while ``on``."""
        with self._lock:
            (self._rejected.add if on else self._rejected.discard)(letter)

    @property
    def pose(self) -> Pose:
        """Pose integrated from the wheel speeds (world frame, m, rad)."""
        with self._lock:
            self._integrate(self.clock())
            return self._pose

    @property
    def wheel_speeds_mps(self) -> tuple[float, float]:
        lu, ru = self._speed_units
        return lu / self.units_per_mps, ru / self.units_per_mps

    def on_reset(self) -> None:
        with self._lock:
            self._integrate(self.clock())
            self._speed_units = (0, 0)

    # -- model ------------------------------------------------------------------

    def _integrate(self, now: float) -> None:
        dt = now - self._t_last
        self._t_last = now
        if dt <= 0.0:
            return
        vl, vr = self.wheel_speeds_mps
        self._travel[0] += vl * dt
        self._travel[1] += vr * dt
        # the arc of constant wheel speeds, as the driver's odometry integrates it
        self._pose = compose(self._pose, delta_from_wheels(vl * dt, vr * dt, self.config.axle_m))

    def _encoders(self, now: float) -> tuple[int, int]:
        if self.hooks.wheel_travel is not None:
            tl, tr = self.hooks.wheel_travel(now)
        else:
            self._integrate(now)
            tl, tr = self._travel
        bits = self.config.encoder_bits
        span, half = 1 << bits, 1 << (bits - 1)

        def wrap(v: int) -> int:
            return ((v + half) % span) - half

        return (wrap(self._encoder_offset[0] + round(tl / self.m_per_count)),
                wrap(self._encoder_offset[1] + round(tr / self.m_per_count)))

    def on_tick(self, now: float) -> float | None:
        with self._lock:
            self._integrate(now)
        return now + 0.05

    # -- protocol ---------------------------------------------------------------

    def _reply(self, letter: str, *values: int) -> None:
        body = letter.lower() + "".join(f",{v}" for v in values)
        self.send(body.encode("ascii") + b"\r\n")

    def handle_line(self, line: bytes) -> None:
        now = self.clock()
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError:
            self.send(b"$\r\n")
            return
        parts = text.strip().split(",")
        letter = parts[0]
        with self._lock:
            rejected = letter in self._rejected
        if rejected or len(letter) != 1:
            self.send(b"$\r\n")
            return
        try:
            args = [_arg(a) for a in parts[1:]]
        except ValueError:
            self.send(b"$\r\n")
            return
        handler = getattr(self, f"_cmd_{letter.lower()}", None) if letter.isupper() else None
        if handler is None:
            self.send(b"$\r\n")
            return
        handler(now, args)

    def _cmd_b(self, now: float, args: list[int]) -> None:
        self._reply("B", *self.firmware)

    def _cmd_d(self, now: float, args: list[int]) -> None:
        if len(args) != 2:
            self.send(b"$\r\n")
            return
        with self._lock:
            self._integrate(now)
            self._speed_units = (args[0], args[1])
        lm, rm = self.wheel_speeds_mps
        cmd = SpeedCommand(now, args[0], args[1], lm, rm)
        with self._cond:
            self._commands.append(cmd)
            self._cond.notify_all()
        if self.hooks.on_speeds is not None:
            self.hooks.on_speeds(lm, rm, now)
        self._reply("D")

    def _cmd_e(self, now: float, args: list[int]) -> None:
        self._reply("E", *self._speed_units)

    def _cmd_r(self, now: float, args: list[int]) -> None:
        with self._lock:
            self._reply("R", *self._encoders(now))

    def _cmd_i(self, now: float, args: list[int]) -> None:
        if len(args) != 2:
            self.send(b"$\r\n")
            return
        with self._lock:
            cur = self._encoders(now)
            self._encoder_offset[0] += args[0] - cur[0]
            self._encoder_offset[1] += args[1] - cur[1]
        self._reply("I")

    def _cmd_n(self, now: float, args: list[int]) -> None:
        vals = list(self.hooks.ir()) if self.hooks.ir is not None else [40] * 11
        self._reply("N", *vals[:11], int((now - self._t0) * 1000) & 0x7FFFFFFF)

    def _cmd_g(self, now: float, args: list[int]) -> None:
        if len(args) != 1 or not 1 <= args[0] <= 5:
            self.send(b"$\r\n")
            return
        dists = list(self.hooks.ultrasound()) if self.hooks.ultrasound is not None else [1.0] * 5
        d = dists[args[0] - 1]
        if math.isfinite(d) and d < 4.0:
            self._reply("G", 1, round(d * 100), 900, 6, *([0] * 12), 20)
        else:
            self._reply("G", 0, *([0] * 15), 20)

    def _cmd_c(self, now: float, args: list[int]) -> None:
        self._reply("C")

    def _cmd_v(self, now: float, args: list[int]) -> None:
        if len(args) != 1 or not 0 <= args[0] < len(self.battery):
            self.send(b"$\r\n")
            return
        self._reply("V", self.battery[args[0]])

    def _cmd_z(self, now: float, args: list[int]) -> None:
        self._t0 = now
        self._reply("Z")


def _arg(a: str) -> int:
    """A command argument: decimal with an optional width prefix (``d``/``l``)."""
    a = a.strip()
    if a[:1] in ("d", "l"):
        a = a[1:]
    return int(a)
