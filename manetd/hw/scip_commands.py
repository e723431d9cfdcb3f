"""SCIP 2.0 commands and replies (sans-IO): command lines, reply framing and parsing,
the sensor's info and parameters (``VV``/``PP``). Encoding: :mod:`manetd.hw.scip`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from manetd.hw.scip import (
    _COMMAND_RE,
    _TAG_RE,
    LF,
    MAX_BLOCK_BYTES,
    FloatArray,
    ScipChecksumError,
    ScipError,
    ScipStatusError,
    check_line,
    checksum,
)

# -- requests ----------------------------------------------------------------------


def encode_command(command: str, params: str = "", tag: str = "") -> bytes:
    """Request line for ``command`` (e.g. ``"GD"``) with ``params`` and ``tag``."""
    cmd = command.encode("ascii", "replace")
    if not _COMMAND_RE.fullmatch(cmd):
        raise ScipError(f"{command!r} is not a SCIP command")
    p = params.encode("ascii", "replace")
    if not p.isalnum() and p:
        raise ScipError(f"parameters {params!r} must be letters and digits")
    t = tag.encode("ascii", "replace")
    if not _TAG_RE.fullmatch(t):
        raise ScipError(f"tag {tag!r}: at most 16 chars of [A-Za-z0-9 ._+@]")
    return cmd + p + (b";" + t if t else b"") + b"\n"


def gd_command(start: int, end: int, cluster: int = 1, tag: str = "") -> bytes:
    """``GD`` request: one scan of steps ``start..end`` grouped by ``cluster``."""
    _check_steps(start, end, cluster)
    return encode_command("GD", f"{start:04d}{end:04d}{cluster:02d}", tag)


def md_command(start: int, end: int, cluster: int = 1, interval: int = 0, scans: int = 0,
               tag: str = "") -> bytes:
    """``MD`` request: stream scans (``scans`` 0 = until ``QT``), skipping
    ``interval`` scans between two sent."""
    _check_steps(start, end, cluster)
    if not 0 <= interval <= 9 or not 0 <= scans <= 99:
        raise ScipError(f"interval {interval} must be 0..9 and scans {scans} 0..99")
    return encode_command("MD", f"{start:04d}{end:04d}{cluster:02d}{interval:1d}{scans:02d}", tag)


def _check_steps(start: int, end: int, cluster: int) -> None:
    if not (0 <= start <= end <= 9999 and 0 <= cluster <= 99):
        raise ScipError(f"steps {start}..{end} cluster {cluster} out of range")


# -- replies -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Reply:
    """One reply block: ``echo`` (request line without LF), ``status`` (2 chars,
    checksum checked; 1 char ``"0"``/``"E"`` from a SCIP 1.1 sensor) and the raw
    data ``body`` (the lines after the status, each with its checksum and LF)."""

    echo: bytes
    status: str
    body: bytes

    @property
    def command(self) -> str:
        """The echoed command's letters (``"GD"``, ``"MD"``, ``"SCIP2.0"``...)."""
        if self.echo.startswith(b"SCIP2.0"):
            return "SCIP2.0"
        return self.echo[:2].decode("ascii", "replace")

    def lines(self) -> list[bytes]:
        """Data lines of :attr:`body` without LF (checksums not yet checked)."""
        return self.body[:-1].split(b"\n") if self.body else []


def parse_reply(block: bytes) -> Reply:
    """Check a reply ``block`` (from :class:`ReplyFramer`: everything before LF LF,
    the final LF of the last line included or not)."""
    if not block:
        raise ScipError("empty reply")
    if len(block) > MAX_BLOCK_BYTES:
        raise ScipError(f"reply of {len(block)} bytes is longer than {MAX_BLOCK_BYTES}")
    if block[-1] != LF:
        block += b"\n"
    first = block.find(b"\n")
    echo = block[:first]
    if not echo or not 0x20 <= echo[0] < 0x7F:
        raise ScipError(f"reply does not start with an echo: {block[:20]!r}")
    second = block.find(b"\n", first + 1)
    if second < 0:
        raise ScipError(f"reply to {echo[:20]!r} has no status line")
    sline = block[first + 1:second]
    if len(sline) == 1:
        status = sline  # SCIP 1.1 status ("0" ok, "E" error): no checksum
    elif len(sline) == 3:
        status = check_line(sline)
    else:
        raise ScipError(f"status line {sline[:20]!r} of reply to {echo[:20]!r} is not 3 chars")
    try:
        st = status.decode("ascii")
    except UnicodeDecodeError as exc:
        raise ScipError(f"status {status!r} is not ASCII") from exc
    return Reply(echo=echo, status=st, body=block[second + 1:])


class ReplyFramer:
    """Cuts a SCIP byte stream into reply blocks (sans-IO).

    ``feed(data)`` returns the complete blocks seen so far (each ends with the LF of
    its last line; the blank line is dropped). Bytes beyond :data:`MAX_BLOCK_BYTES`
    without LF LF are discarded (counted in :attr:`discarded_bytes`), so a hostile
    or lost stream cannot grow memory; the stream is back in sync at the next LF LF.
    """

    __slots__ = ("_buf", "discarded_bytes", "max_block")

    def __init__(self, max_block: int = MAX_BLOCK_BYTES) -> None:
        self._buf = bytearray()
        self.max_block = max_block
        self.discarded_bytes = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf += data
        out: list[bytes] = []
        start = 0
        buf = self._buf
        while True:
            end = buf.find(b"\n\n", start)
            if end < 0:
                break
            block = bytes(buf[start:end + 1])
            start = end + 2
            # Leading LFs (a blank line after lost sync) are not a block.
            block = block.lstrip(b"\n")
            if block:
                out.append(block)
        del buf[:start]
        if len(buf) > self.max_block:
            self.discarded_bytes += len(buf)
            buf.clear()
        return out

    def clear(self) -> None:
        """Forget buffered bytes (after reconnecting)."""
        self._buf.clear()

    @property
    def pending(self) -> int:
        """Bytes buffered waiting for the end of a block."""
        return len(self._buf)


def parse_info(reply: Reply) -> dict[str, str]:
    """``KEY:VALUE;S`` lines of a VV/PP/II reply; the checksum S excludes ``;``."""
    if reply.status != "00":
        raise ScipStatusError(reply.command, reply.status)
    out: dict[str, str] = {}
    for line in reply.lines():
        if len(line) < 3 or line[-2] != 0x3B:  # ';'
            raise ScipError(f"info line {line[:30]!r} is not KEY:VALUE;S")
        body = line[:-2]
        if checksum(body) != line[-1]:
            raise ScipChecksumError(f"checksum mismatch on info line {line[:30]!r}")
        key, sep, value = body.partition(b":")
        if not sep or not key:
            raise ScipError(f"info line {line[:30]!r} has no KEY:")
        try:
            out[key.decode("ascii")] = value.decode("ascii")
        except UnicodeDecodeError as exc:
            raise ScipError(f"info line {line[:30]!r} is not ASCII") from exc
    return out


def encode_info_line(key: str, value: str) -> bytes:
    """One ``KEY:VALUE;S`` line with LF (for fakes and tests)."""
    body = f"{key}:{value}".encode("ascii")
    return body + b";" + bytes([checksum(body)]) + b"\n"


@dataclass(frozen=True, slots=True)
class SensorParams:
    """The PP reply: ranges (m) and step geometry of the sensor.

    ``amin..amax`` are the first and last valid steps, ``afrt`` the step straight
    ahead, ``ares`` steps per full turn; ``scan_rpm`` the mirror speed.
    """

    model: str
    dmin_m: float
    dmax_m: float
    ares: int
    amin: int
    amax: int
    afrt: int
    scan_rpm: int

    @property
    def steps(self) -> int:
        """Number of valid steps (682 on the URG-04LX)."""
        return self.amax - self.amin + 1

    @property
    def scan_period_s(self) -> float:
        """Time (s) of one mirror turn."""
        return 60.0 / self.scan_rpm

    def angle_rad(self, step: float) -> float:
        """Angle (rad) of ``step``, counter-clockwise from straight ahead."""
        return (step - self.afrt) * 2.0 * math.pi / self.ares

    def angles_rad(self, start: int, end: int, cluster: int = 1) -> FloatArray:
        """Angle (rad) of each value of a scan of steps ``start..end`` grouped by
        ``cluster`` (the centre of each group)."""
        c = max(1, cluster)
        first = np.arange(start, end + 1, c, dtype=np.float64)
        last = np.minimum(first + c - 1, end)
        return (0.5 * (first + last) - self.afrt) * 2.0 * math.pi / self.ares


def parse_params(info: dict[str, str]) -> SensorParams:
    """:class:`SensorParams` from the fields of a PP reply (:func:`parse_info`)."""
    def num(key: str) -> int:
        raw = info.get(key)
        if raw is None:
            raise ScipError(f"PP reply has no {key}")
        digits = raw.split(" ")[0].strip()
        if not digits.isdigit() or len(digits) > 9:
            raise ScipError(f"PP {key}={raw[:20]!r} is not a number")
        return int(digits)

    p = SensorParams(model=info.get("MODL", ""), dmin_m=num("DMIN") / 1000.0,
                     dmax_m=num("DMAX") / 1000.0, ares=num("ARES"), amin=num("AMIN"),
                     amax=num("AMAX"), afrt=num("AFRT"), scan_rpm=num("SCAN"))
    if not (p.ares > 0 and p.amin <= p.afrt <= p.amax and 0 < p.dmin_m < p.dmax_m
            and p.scan_rpm > 0):
        raise ScipError(f"PP values are inconsistent: {p}")
    return p
