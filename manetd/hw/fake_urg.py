"""A fake Hokuyo URG-04LX speaking SCIP 2.0 byte for byte on a pseudo-terminal.

``FakeUrg(scan_source)`` answers QT, BM, RS, VV, PP, II, TM0/1/2, GD/GS, MD/MS and
SCIP2.0 as the sensor does; ``scan_source()`` returns the ranges of steps
``AMIN..AMAX`` (682 values on the URG-04LX): integers are mm as the sensor sends
them (values below 20 are error codes), floats are m (``nan``/``inf`` become error
code 0, "no echo"). The simulator passes a closure that ray-casts its world at the
robot's pose; without one, :func:`room_scene` gives a fixed scene.

Faults (besides those of :class:`~manetd.hw.ptydevice.PtyDevice`: garbage, stall,
disappear/reappear): :meth:`FakeUrg.corrupt_next_scan` (bad checksum on one data
line of the next scan), :meth:`FakeUrg.reject` (answer a command as unknown,
status ``0E``), ``old_firmware=True`` (powers up in SCIP 1.1: every command gets the
1.1 error status ``E`` until ``SCIP2.0``), :meth:`FakeUrg.enter_time_mode` (as if a
previous client left the sensor in TM mode: commands other than TM get ``0E``).
Unknown commands get status ``0E``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manetd.hw import scip, scip_commands, scip_scans
from manetd.hw.ptydevice import PtyDevice

ScanSource = Callable[[], npt.NDArray[np.generic]]


@dataclass(frozen=True, slots=True)
class FakeUrgParams:
    """What the fake reports in PP/VV (URG-04LX values by default)."""

    model: str = "URG-04LX-UG01(Hokuyo Automatic Co.,Ltd.)"
    dmin_mm: int = 20
    dmax_mm: int = 5600
    ares: int = 1024
    amin: int = 44
    amax: int = 725
    afrt: int = 384
    scan_rpm: int = 600
    max_step: int = 768
    serial: str = "H0000000"
    firmware: str = "3.4.03(17/Dec./2012)"

    @property
    def steps(self) -> int:
        return self.amax - self.amin + 1


def room_scene(radius_m: float = 2.0, params: FakeUrgParams | None = None) -> ScanSource:
    """A fixed scene: the sensor at the centre of a square room of half-width
    ``radius_m`` (m), with a post 0.5 m to its front-left; ranges in m."""
    p = params or FakeUrgParams()
    a = (np.arange(p.amin, p.amax + 1) - p.afrt) * 2.0 * math.pi / p.ares
    walls = radius_m / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))
    post = np.abs(a - 0.6) < 0.1
    ranges = np.where(post, 0.5, walls)
    ranges = np.minimum(ranges, p.dmax_mm / 1000.0 + 1.0)
    frozen = ranges.astype(np.float64)
    return lambda: frozen


def _to_mm(values: npt.NDArray[np.generic]) -> npt.NDArray[np.int64]:
    if np.issubdtype(values.dtype, np.floating):
        v = np.asarray(values, dtype=np.float64)
        ok = np.isfinite(v)
        mm = np.where(ok, np.round(np.where(ok, v, 0.0) * 1000.0), 0.0)
        return np.clip(mm, 0, (1 << 18) - 1).astype(np.int64)
    return np.clip(np.asarray(values, dtype=np.int64), 0, (1 << 18) - 1)


class FakeUrg(PtyDevice):
    """Fake URG on a pty; see the module docstring. ``scan_period_s`` defaults to the
    sensor's 0.1 s (600 rpm); ``timestamp_start_ms`` sets the 24-bit counter at start
    (to test its wrap)."""

    def __init__(self, scan_source: ScanSource | None = None, *,
                 params: FakeUrgParams | None = None, old_firmware: bool = False,
                 scan_period_s: float = 0.1, timestamp_start_ms: int = 0,
                 name: str = "urg0", link_dir: str | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.params = params or FakeUrgParams()
        self.scan_source = scan_source or room_scene(params=self.params)
        self.old_firmware = old_firmware
        self.scan_period_s = scan_period_s
        self.timestamp_start_ms = timestamp_start_ms
        self._rejected: set[str] = set()
        self._streaming: _Stream | None = None
        self._corrupt_next = 0
        self.scans_sent = 0
        self.clock = clock
        self._state_reset()
        super().__init__(name, link_dir=link_dir, clock=clock)

    # -- faults and state --------------------------------------------------------

    def corrupt_next_scan(self, count: int = 1) -> None:
        """Send the next ``count`` streamed/GD scans with one bad data-line checksum."""
        with self._lock:
            self._corrupt_next += count

    def reject(self, command: str, on: bool = True) -> None:
        """Answer ``command`` (2 letters) as unknown (status ``0E``) while ``on``."""
        with self._lock:
            if on:
                self._rejected.add(command)
            else:
                self._rejected.discard(command)

    def enter_time_mode(self) -> None:
        """Put the sensor in time adjust mode, as a client that sent TM0 and died."""
        with self._lock:
            self._tm_mode = True
            self._streaming = None

    @property
    def laser_on(self) -> bool:
        return self._laser_on

    @property
    def streaming(self) -> bool:
        return self._streaming is not None

    def on_reset(self) -> None:
        self._state_reset()

    def _state_reset(self) -> None:
        self._scip2 = not self.old_firmware
        self._laser_on = False
        self._tm_mode = False
        self._streaming = None
        self._t0 = self.clock()

    def set_timestamp(self, ms: int) -> None:
        """Set the sensor's 24-bit ms counter to ``ms`` now (to test its wrap)."""
        with self._lock:
            self.timestamp_start_ms = ms
            self._t0 = self.clock()

    def timestamp_ms(self, now: float | None = None) -> int:
        t = self.clock() if now is None else now
        return (self.timestamp_start_ms + int((t - self._t0) * 1000.0)) & 0xFFFFFF

    # -- protocol ----------------------------------------------------------------

    def handle_line(self, line: bytes) -> None:
        if not self._scip2:
            if line == b"SCIP2.0":
                self._scip2 = True
                self.send(b"SCIP2.0\n0\n\n")
            else:
                self.send(line + b"\nE\n\n")
            return
        head = line.split(b";", 1)[0]
        cmd = "SCIP2.0" if head == b"SCIP2.0" else head[:2].decode("ascii", "replace")
        with self._lock:
            rejected = cmd in self._rejected
        if rejected:
            self.send(scip_scans.encode_status_reply(line, "0E"))
            return
        if self._tm_mode and cmd != "TM":
            self.send(scip_scans.encode_status_reply(line, "0E"))
            return
        handler = {
            "QT": self._qt, "BM": self._bm, "RS": self._rs, "VV": self._vv, "PP": self._pp,
            "II": self._ii, "TM": self._tm, "GD": self._gd, "GS": self._gd, "MD": self._md,
            "MS": self._md, "SCIP2.0": self._scip20,
        }.get(cmd)
        if handler is None:
            self.send(scip_scans.encode_status_reply(line, "0E"))
            return
        handler(line, head[2:])

    def _scip20(self, line: bytes, _: bytes) -> None:
        self.send(scip_scans.encode_status_reply(line, "0E"))

    def _qt(self, line: bytes, _: bytes) -> None:
        self._streaming = None
        self._laser_on = False
        self.send(scip_scans.encode_status_reply(line, "00"))

    def _bm(self, line: bytes, _: bytes) -> None:
        status = "02" if self._laser_on else "00"
        self._laser_on = True
        self.send(scip_scans.encode_status_reply(line, status))

    def _rs(self, line: bytes, _: bytes) -> None:
        self._streaming = None
        self._laser_on = False
        self._t0 = self.clock()
        self.send(scip_scans.encode_status_reply(line, "00"))

    def _info(self, line: bytes, fields: list[tuple[str, str]]) -> None:
        body = b"".join(scip_commands.encode_info_line(k, v) for k, v in fields)
        self.send(scip_scans.encode_status_reply(line, "00", body))

    def _vv(self, line: bytes, _: bytes) -> None:
        p = self.params
        self._info(line, [("VEND", "Hokuyo Automatic Co.,Ltd."), ("PROD", "SOKUIKI Sensor URG-04LX"),
                          ("FIRM", p.firmware), ("PROT", "SCIP 2.0"), ("SERI", p.serial)])

    def _pp(self, line: bytes, _: bytes) -> None:
        p = self.params
        self._info(line, [("MODL", p.model), ("DMIN", str(p.dmin_mm)), ("DMAX", str(p.dmax_mm)),
                          ("ARES", str(p.ares)), ("AMIN", str(p.amin)), ("AMAX", str(p.amax)),
                          ("AFRT", str(p.afrt)), ("SCAN", str(p.scan_rpm))])

    def _ii(self, line: bytes, _: bytes) -> None:
        self._info(line, [("MODL", self.params.model),
                          ("LASR", "ON" if self._laser_on else "OFF"),
                          ("SCSP", f"Initial({self.params.scan_rpm}[rpm])"),
                          ("MESM", "Measuring" if self._laser_on else "Idle"),
                          ("SBPS", "USB only"), ("TIME", f"{self.timestamp_ms():06X}"),
                          ("STAT", "Sensor works well.")])

    def _tm(self, line: bytes, args: bytes) -> None:
        if args == b"0":
            status = "02" if self._tm_mode else "00"
            self._tm_mode = True
            self._streaming = None
            self.send(scip_scans.encode_status_reply(line, status))
        elif args == b"1":
            if not self._tm_mode:
                self.send(scip_scans.encode_status_reply(line, "04"))
                return
            ts = scip.encode_int(self.timestamp_ms(), 4)
            self.send(scip_scans.encode_status_reply(line, "00", ts + bytes([scip.checksum(ts)]) + b"\n"))
        elif args == b"2":
            status = "00" if self._tm_mode else "03"
            self._tm_mode = False
            self.send(scip_scans.encode_status_reply(line, status))
        else:
            self.send(scip_scans.encode_status_reply(line, "01"))

    def _steps(self, args: bytes, need: int) -> tuple[str, tuple[int, ...]]:
        """(status, numbers) of the step parameters of GD/MD."""
        widths = (4, 4, 2, 1, 2)[: 3 if need == 10 else 5]
        if len(args) != need:
            return "0C" if len(args) < need else "0F", ()
        vals: list[int] = []
        pos = 0
        for i, w in enumerate(widths):
            chunk = args[pos:pos + w]
            pos += w
            if not chunk.isdigit():
                return f"0{i + 1}" if i < 3 else f"0{i + 3}", ()
            vals.append(int(chunk))
        start, end = vals[0], vals[1]
        if end > self.params.max_step:
            return "04", ()
        if end < start:
            return "05", ()
        return "00", tuple(vals)

    def _gd(self, line: bytes, args: bytes) -> None:
        status, vals = self._steps(args, 10)
        if status != "00":
            self.send(scip_scans.encode_status_reply(line, status))
            return
        if not self._laser_on:
            self.send(scip_scans.encode_status_reply(line, "10"))
            return
        width = 2 if line.startswith(b"GS") else 3
        self._send_scan(line, "00", vals[0], vals[1], vals[2], width)

    def _md(self, line: bytes, args: bytes) -> None:
        status, vals = self._steps(args, 13)
        if status != "00":
            self.send(scip_scans.encode_status_reply(line, status))
            return
        start, end, cluster, interval, scans = vals
        width = 2 if line.startswith(b"MS") else 3
        self._laser_on = True
        tag = line.split(b";", 1)[1] if b";" in line else None
        self._streaming = _Stream(start, end, cluster, interval, scans, width, tag,
                                  line[:2], self.clock())
        self.send(scip_scans.encode_status_reply(line, "00"))

    def on_tick(self, now: float) -> float | None:
        st = self._streaming
        if st is None:
            return now + self.scan_period_s
        if now < st.next_s:
            return st.next_s
        period = self.scan_period_s * (st.interval + 1)
        st.next_s = max(st.next_s + period, now)
        remaining = 0
        if st.total:
            st.sent += 1
            remaining = st.total - st.sent
        echo = (st.cmd + f"{st.start:04d}{st.end:04d}{st.cluster:02d}{st.interval:1d}"
                f"{remaining:02d}".encode("ascii") + (b";" + st.tag if st.tag is not None else b""))
        self._send_scan(echo, "99", st.start, st.end, st.cluster, st.width)
        if st.total and remaining <= 0:
            self._streaming = None
            self._laser_on = False
        return st.next_s

    def _send_scan(self, echo: bytes, status: str, start: int, end: int, cluster: int,
                   width: int) -> None:
        values = self._step_values(start, end, cluster)
        if width == 2:
            values = np.minimum(values, 4095)
        reply = scip_scans.encode_scan_reply(echo, status, self.timestamp_ms(), values, width)
        with self._lock:
            corrupt = self._corrupt_next > 0
            if corrupt:
                self._corrupt_next -= 1
        if corrupt:
            reply = _corrupt_first_data_line(reply)
        self.scans_sent += 1
        self.send(reply)

    def _step_values(self, start: int, end: int, cluster: int) -> npt.NDArray[np.int64]:
        p = self.params
        src = _to_mm(np.asarray(self.scan_source()))
        if src.shape != (p.steps,):
            raise ValueError(f"scan_source gave {src.shape} values, expected ({p.steps},)")
        full = np.ones(p.max_step + 1, dtype=np.int64)  # outside AMIN..AMAX: code 1
        full[p.amin:p.amax + 1] = src
        sel = full[start:end + 1]
        c = max(1, cluster)
        pad = (-sel.size) % c
        if pad:
            sel = np.concatenate([sel, np.full(pad, sel[-1])])
        return np.asarray(sel.reshape(-1, c).min(axis=1), dtype=np.int64)


def _corrupt_first_data_line(reply: bytes) -> bytes:
    """Flip the checksum char of the first data line (the line after the timestamp)."""
    lines = reply.split(b"\n")
    if len(lines) > 4 and len(lines[3]) >= 2:
        bad = bytes([((lines[3][-1] - 0x30 + 1) & 0x3F) + 0x30])
        lines[3] = lines[3][:-1] + bad
    return b"\n".join(lines)


@dataclass(slots=True)
class _Stream:
    start: int
    end: int
    cluster: int
    interval: int
    total: int
    width: int
    tag: bytes | None
    cmd: bytes
    next_s: float
    sent: int = 0
