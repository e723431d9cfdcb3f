"""SCIP 2.0 scans and sensor time (sans-IO): scan echoes, scan decoding (and the
fake sensor's scan and status replies), the 24-bit timestamp unwrapped and mapped
to the host clock (s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manetd.hw.scip import (
    _CHECKSUM_OF_SUM,
    LF,
    LINE_CHARS,
    TIMESTAMP_BITS,
    IntArray,
    ScipChecksumError,
    ScipError,
    ScipStatusError,
    check_line,
    checksum,
    decode_int,
    decode_values,
    encode_int,
    encode_values,
    frame_data,
    join_data_lines,
)
from manetd.hw.scip_commands import Reply, parse_reply


@dataclass(frozen=True, slots=True)
class ScanEcho:
    """Parameters of a GD/GS/MD/MS request as echoed in a reply."""

    command: str
    start: int
    end: int
    cluster: int
    interval: int
    remaining: int
    tag: str

    @property
    def width(self) -> int:
        """Characters per value: 2 for GS/MS, 3 for GD/MD."""
        return 2 if self.command in ("GS", "MS") else 3

    @property
    def count(self) -> int:
        """Number of values the scan holds."""
        c = max(1, self.cluster)
        return (self.end - self.start) // c + 1

    def same_request(self, other: ScanEcho) -> bool:
        """Whether ``other`` echoes the same request (the remaining count may differ)."""
        return (self.command, self.start, self.end, self.cluster, self.interval, self.tag) == (
            other.command, other.start, other.end, other.cluster, other.interval, other.tag)


def parse_scan_echo(echo: bytes) -> ScanEcho:
    """The parameters of a GD/GS/MD/MS echo line."""
    line, _, tag_b = echo.partition(b";")
    cmd = line[:2]
    digits = line[2:]
    if cmd in (b"GD", b"GS"):
        need = 10
    elif cmd in (b"MD", b"MS"):
        need = 13
    else:
        raise ScipError(f"echo {echo[:20]!r} is not a scan command")
    if len(digits) != need or not digits.isdigit():
        raise ScipError(f"echo {echo[:30]!r}: expected {need} digits after {cmd!r}")
    d = digits.decode("ascii")
    start, end, cluster = int(d[0:4]), int(d[4:8]), int(d[8:10])
    interval = int(d[10]) if need == 13 else 0
    remaining = int(d[11:13]) if need == 13 else 0
    if end < start:
        raise ScipError(f"echo {echo[:30]!r}: end step before start step")
    return ScanEcho(command=cmd.decode("ascii"), start=start, end=end, cluster=cluster,
                    interval=interval, remaining=remaining,
                    tag=tag_b.decode("ascii", "replace"))


@dataclass(frozen=True, slots=True)
class RawScan:
    """A decoded scan reply: the echoed request, the sensor's 24-bit timestamp (ms)
    and the values (mm; below DMIN = error codes)."""

    echo: ScanEcho
    timestamp_ms: int
    values: IntArray


def decode_scan(reply: Reply, echo: ScanEcho | None = None) -> RawScan:
    """Decode a GD/GS (status 00) or MD/MS (status 99) scan reply.

    ``echo``: the already parsed echo of ``reply`` (see :class:`ScanDecoder`).
    Raises :class:`ScipStatusError` on an error status and :class:`ScipError`
    (:class:`ScipChecksumError` for checksums) when the data is not a whole scan.
    """
    if echo is None:
        echo = parse_scan_echo(reply.echo)
    expected = "99" if echo.command in ("MD", "MS") else "00"
    if reply.status != expected:
        raise ScipStatusError(echo.command, reply.status)
    body = reply.body
    nl = body.find(b"\n")
    if nl < 0:
        raise ScipError(f"{echo.command} reply has no timestamp line")
    ts_line = body[:nl]
    if len(ts_line) != 5:
        raise ScipError(f"{echo.command} timestamp line {ts_line[:20]!r} is not 4 chars + checksum")
    ts = decode_int(check_line(ts_line))
    data = join_data_lines(body[nl + 1:])
    width = echo.width
    if len(data) != echo.count * width:
        raise ScipError(
            f"{echo.command} scan has {len(data)} data chars, expected {echo.count * width}")
    return RawScan(echo=echo, timestamp_ms=ts, values=decode_values(data, width))


class ScanDecoder:
    """Scan decoding for a stream (sans-IO).

    A streamed scan echoes the same line each time (scans ``00``), so the decoder
    keeps the parsed echo; once told the request with :meth:`expect`, a block that
    starts with that echo and the scan status is decoded on a fast path straight
    from the block's bytes (the same checks, fewer copies). Anything else goes
    through :func:`parse_reply` and :func:`decode_scan`.
    """

    __slots__ = ("_echo", "_line", "_nchars", "_prefix")

    def __init__(self) -> None:
        self._line = b""
        self._echo: ScanEcho | None = None
        self._prefix = b""
        self._nchars = 0

    def expect(self, echo_line: bytes) -> ScanEcho:
        """The request line (without LF) whose scans will follow."""
        echo = parse_scan_echo(echo_line)
        self._line, self._echo = echo_line, echo
        status = b"99b" if echo.command in ("MD", "MS") else b"00P"
        self._prefix = echo_line + b"\n" + status + b"\n"
        self._nchars = echo.count * echo.width
        return echo

    def matches(self, block: bytes) -> bool:
        """Whether ``block`` is a scan reply of the expected request."""
        return bool(self._prefix) and block.startswith(self._prefix)

    def decode(self, reply: Reply) -> RawScan:
        if reply.echo != self._line or self._echo is None:
            self._echo = parse_scan_echo(reply.echo)
            self._line = reply.echo
        return decode_scan(reply, self._echo)

    def decode_block(self, block: bytes) -> RawScan:
        """Decode a reply block (as :class:`ReplyFramer` gives it)."""
        echo = self._echo
        if echo is None or not self.matches(block):
            return self.decode(parse_reply(block))
        off = len(self._prefix)
        if len(block) < off + 6 or block[off + 5] != LF:
            raise ScipError(f"{echo.command} timestamp line is not 4 chars + checksum")
        ts = decode_int(check_line(block[off:off + 5]))
        off += 6
        data = _data_chars(block, off)
        if len(data) != self._nchars:
            raise ScipError(
                f"{echo.command} scan has {len(data)} data chars, expected {self._nchars}")
        return RawScan(echo=echo, timestamp_ms=ts, values=decode_values(data, echo.width))


def _data_chars(block: bytes, off: int) -> bytes:
    """:func:`join_data_lines` of ``block[off:]`` without copying it first."""
    n = len(block) - off
    stride = LINE_CHARS + 2
    full = n // stride
    rest = n - full * stride
    end = off + full * stride
    if (not full or 0 < rest < 3 or block[-1] != LF
            or block[off + stride - 1:end:stride] != b"\n" * full):
        return join_data_lines(block[off:])
    lines = np.frombuffer(block, dtype=np.uint8, count=full * stride, offset=off).reshape(
        full, stride)
    body = lines[:, :LINE_CHARS]
    expect = body.sum(axis=1, dtype=np.uint8).tobytes().translate(_CHECKSUM_OF_SUM)
    got = block[off + LINE_CHARS:end:stride]
    if expect != got:
        bad = next(i for i in range(full) if expect[i] != got[i])
        raise ScipChecksumError(f"checksum mismatch on data line {bad}")
    if rest == 0:
        return body.tobytes()
    tail = block[end:-1]
    if LF in tail:
        return join_data_lines(block[off:])
    return body.tobytes() + check_line(tail)


def encode_scan_reply(echo_line: bytes, status: str, timestamp_ms: int,
                      values: npt.ArrayLike, width: int = 3) -> bytes:
    """A whole scan reply (echo, status, timestamp, data lines, blank line): what a
    sensor sends, for the fake and for round-trip tests."""
    st = status.encode("ascii")
    ts = encode_int(timestamp_ms & ((1 << TIMESTAMP_BITS) - 1), 4)
    return (echo_line.rstrip(b"\n") + b"\n" + st + bytes([checksum(st)]) + b"\n"
            + ts + bytes([checksum(ts)]) + b"\n" + frame_data(encode_values(values, width))
            + b"\n")


def encode_status_reply(echo_line: bytes, status: str, body: bytes = b"") -> bytes:
    """A reply with a status and optional data ``body`` (already framed lines)."""
    st = status.encode("ascii")
    return echo_line.rstrip(b"\n") + b"\n" + st + bytes([checksum(st)]) + b"\n" + body + b"\n"


def decode_time_reply(reply: Reply) -> int:
    """The sensor time (ms, 24 bit) of a ``TM1`` reply."""
    if reply.status != "00":
        raise ScipStatusError("TM", reply.status)
    lines = reply.lines()
    if len(lines) != 1 or len(lines[0]) != 5:
        raise ScipError("TM1 reply must hold one 4-char time line")
    return decode_int(check_line(lines[0]))


class TimestampUnwrapper:
    """The sensor's 24-bit ms counter as a monotonic time in s (sans-IO).

    ``unwrap(ts_ms)`` adds 2**24 ms each time the counter goes backwards by more
    than half its range (a wrap); a small step back (a reset) is returned as is.
    """

    __slots__ = ("_last", "_wraps")

    def __init__(self) -> None:
        self._last: int | None = None
        self._wraps = 0

    def unwrap(self, ts_ms: int) -> float:
        span = 1 << TIMESTAMP_BITS
        ts_ms &= span - 1
        if self._last is not None and ts_ms < self._last and self._last - ts_ms > span // 2:
            self._wraps += 1
        self._last = ts_ms
        return (self._wraps * span + ts_ms) / 1000.0

    def reset(self) -> None:
        self._last = None
        self._wraps = 0


class ClockMapper:
    """Maps sensor time (s) to host time (s) (sans-IO), after Olson's passive
    synchronisation: the offset ``host - sensor`` is the smallest seen, allowed to
    grow by ``max_drift`` (s/s) to follow a clock running slower than the host.

    ``map(sensor_s, host_recv_s)`` returns the host time of the sensor instant.
    """

    __slots__ = ("_last_sensor", "_offset", "max_drift")

    def __init__(self, max_drift: float = 1e-4) -> None:
        self.max_drift = max_drift
        self._offset: float | None = None
        self._last_sensor = 0.0

    def map(self, sensor_s: float, host_recv_s: float) -> float:
        sample = host_recv_s - sensor_s
        if self._offset is None or sensor_s < self._last_sensor:
            self._offset = sample
        else:
            grown = self._offset + self.max_drift * (sensor_s - self._last_sensor)
            self._offset = min(sample, grown)
        self._last_sensor = sensor_s
        return sensor_s + self._offset

    def reset(self) -> None:
        self._offset = None
        self._last_sensor = 0.0
