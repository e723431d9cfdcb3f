"""SCIP 2.0 (Hokuyo URG) as a sans-IO codec: bytes in, values out; no port, no clock.

Framing (Hokuyo's SCIP 2.0 specification): a request is a 2-letter command, parameters, an
optional ``;tag`` and LF. A reply is the echo of the request line, a status line
(2 chars + checksum), zero or more data lines (<= 64 chars + checksum) and an empty
line, so every reply ends in LF LF. :class:`ReplyFramer` cuts a byte stream into
reply blocks, :func:`parse_reply` checks a block's structure and status checksum,
:func:`decode_scan` turns a GD/MD reply into a timestamp and range values, with a
vectorised decode of the data lines. Every parser here raises only
:class:`ScipError` (or a subclass) on bad input.

Units: range values are integers in mm as the sensor sends them (values below
DMIN are error codes, see :data:`RANGE_ERROR_CODES`); timestamps are the sensor's
24-bit ms counter; :class:`TimestampUnwrapper` turns them into seconds.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.signedinteger[Any]]
FloatArray = npt.NDArray[np.float64]

LF = 0x0A
#: Largest number of data characters on one data line.
LINE_CHARS = 64
#: The sensor's timestamp counter width (bits); it wraps every 2**24 ms (~4.66 h).
TIMESTAMP_BITS = 24
#: A reply block longer than this (bytes) without LF LF is junk (hostile or lost sync).
MAX_BLOCK_BYTES = 16384

#: Meanings of range values below DMIN (mm), from the SCIP 2.0 / URG-04LX documents.
RANGE_ERROR_CODES: dict[int, str] = {
    0: "no echo (possibly beyond 22 m)",
    1: "low intensity reflection",
    2: "low intensity reflection (dark object)",
    6: "possibility of detection of another object",
    7: "distance error on neighbouring steps",
    8: "others",
    9: "the same step had an error last time",
    18: "strong reflective object",
    19: "non-measurable step",
}

#: Status codes common to all commands.
STATUS_MEANINGS: dict[str, str] = {
    "00": "ok",
    "99": "scan data follows",
    "0A": "unable to create transmission data or reply internally",
    "0B": "buffer shortage, or command repeated that is already being processed",
    "0C": "command with insufficient parameters",
    "0D": "undefined command",
    "0E": "undefined command (or the sensor is in time adjust mode: send TM2)",
    "0F": "command with insufficient parameters",
    "0G": "tag longer than 16 characters",
    "0H": "tag has invalid characters",
    "0I": "sensor is in firmware update mode",
}

#: Status codes of particular commands (command -> status -> meaning).
COMMAND_STATUS: dict[str, dict[str, str]] = {
    "BM": {"01": "unable to control the laser (malfunction)", "02": "laser is already on"},
    "TM": {"01": "invalid control code", "02": "already in time adjust mode",
           "03": "not in time adjust mode", "04": "adjust mode is off"},
    "GD": {"01": "start step has a non-numeric value", "02": "end step has a non-numeric value",
           "03": "cluster count has a non-numeric value", "04": "end step is out of range",
           "05": "end step is smaller than start step", "10": "laser is off (send BM)",
           "50": "hardware trouble"},
    "MD": {"01": "start step has a non-numeric value", "02": "end step has a non-numeric value",
           "03": "cluster count has a non-numeric value", "04": "end step is out of range",
           "05": "end step is smaller than start step",
           "06": "scan interval has a non-numeric value",
           "07": "number of scans has a non-numeric value", "50": "hardware trouble",
           "98": "resumed after a hardware trouble"},
}
COMMAND_STATUS["GS"] = COMMAND_STATUS["GD"]
COMMAND_STATUS["MS"] = COMMAND_STATUS["MD"]

_TAG_RE = re.compile(rb"[A-Za-z0-9 ._+@]{0,16}")
_COMMAND_RE = re.compile(rb"[A-Z]{2}|SCIP2\.0|%[A-Z]{2}")


class ScipError(ValueError):
    """Bad SCIP input: ``str()`` says what was wrong."""


class ScipChecksumError(ScipError):
    """A line's checksum character does not match its content."""


class ScipStatusError(ScipError):
    """The sensor answered with an error status (``status`` and its ``meaning``)."""

    def __init__(self, command: str, status: str) -> None:
        self.command = command
        self.status = status
        self.meaning = status_meaning(command, status)
        super().__init__(f"{command}: status {status!r}: {self.meaning}")


def status_meaning(command: str, status: str) -> str:
    """What ``status`` means in reply to ``command`` (2 letters, e.g. ``"GD"``)."""
    specific = COMMAND_STATUS.get(command[:2], {})
    if status in specific:
        return specific[status]
    return STATUS_MEANINGS.get(status, "unknown status")


# -- checksums and character encoding ----------------------------------------------


def checksum(data: bytes) -> int:
    """SCIP checksum byte of ``data``: ``(sum & 0x3F) + 0x30``."""
    return (sum(data) & 0x3F) + 0x30


def check_line(line: bytes) -> bytes:
    """The content of a data/status ``line`` (without LF) after checking its last
    character, the checksum; raises :class:`ScipChecksumError`."""
    if len(line) < 2:
        raise ScipError(f"line too short for a checksum: {line[:20]!r}")
    body, cs = line[:-1], line[-1]
    if checksum(body) != cs:
        raise ScipChecksumError(f"checksum mismatch on line {line[:20]!r}")
    return body


def encode_int(value: int, width: int) -> bytes:
    """``value`` in ``width`` 6-bit characters, most significant first."""
    if width <= 0 or value < 0 or value >= 1 << (6 * width):
        raise ScipError(f"{value} does not fit in {width} SCIP characters")
    return bytes(((value >> (6 * (width - 1 - i))) & 0x3F) + 0x30 for i in range(width))


def decode_int(chars: bytes) -> int:
    """The integer carried by ``chars`` (each char 6 bits, ``c - 0x30``)."""
    if not chars:
        raise ScipError("empty encoded value")
    v = 0
    for c in chars:
        d = c - 0x30
        if d < 0 or d > 0x3F:
            raise ScipError(f"byte {c:#04x} is not a SCIP character in {chars[:20]!r}")
        v = (v << 6) | d
    return v


def encode_values(values: npt.ArrayLike, width: int = 3) -> bytes:
    """Encode non-negative integers (e.g. ranges in mm) as ``width``-char groups."""
    v = np.asarray(values, dtype=np.int64).ravel()
    if v.size and (v.min() < 0 or v.max() >= 1 << (6 * width)):
        raise ScipError(f"a value does not fit in {width} SCIP characters")
    shifts = 6 * np.arange(width - 1, -1, -1, dtype=np.int64)
    chars = ((v[:, None] >> shifts[None, :]) & 0x3F) + 0x30
    return chars.astype(np.uint8).tobytes()


def _weights(width: int) -> IntArray:
    w = np.left_shift(1, 6 * np.arange(width - 1, -1, -1, dtype=np.int64))
    w.flags.writeable = False
    return w


#: byte -> its 6-bit value (``c - 0x30``), or 0xFF for a byte that is no SCIP character.
_SIX_BIT = bytes((c - 0x30) if 0x30 <= c <= 0x6F else 0xFF for c in range(256))
_WEIGHTS = (_weights(2), _weights(3), _weights(4))
_W3_32 = _WEIGHTS[1].astype(np.int32)
_W3_32.flags.writeable = False
#: (sum of a line mod 256) -> its checksum character.
_CHECKSUM_OF_SUM = bytes((b & 0x3F) + 0x30 for b in range(256))


def decode_values(data: bytes, width: int = 3) -> IntArray:
    """Vectorised decode of ``width``-char groups (a joined data block) to integers."""
    if width < 1 or len(data) % width:
        raise ScipError(f"{len(data)} data characters is not a multiple of {width}")
    six = data.translate(_SIX_BIT)
    if b"\xff" in six:
        raise ScipError("data holds bytes that are not SCIP characters")
    a = np.frombuffer(six, dtype=np.uint8).reshape(-1, width)
    if width == 3:  # 18 bits: exact in int32, half the memory of int64
        out: IntArray = a.astype(np.int32) @ _W3_32
        return out
    w = _WEIGHTS[width - 2] if 2 <= width <= 4 else _weights(width)
    return np.asarray(a.astype(np.int64) @ w, dtype=np.int64)


def frame_data(payload: bytes, line_chars: int = LINE_CHARS) -> bytes:
    """Split ``payload`` into data lines of ``line_chars`` chars, each with its
    checksum and LF (what the sensor sends; used by the fake and by tests)."""
    out = bytearray()
    for i in range(0, len(payload), line_chars):
        chunk = payload[i:i + line_chars]
        out += chunk
        out.append(checksum(chunk))
        out.append(LF)
    return bytes(out)


def join_data_lines(block: bytes) -> bytes:
    """Data characters of consecutive data ``block`` lines (each ``data + checksum +
    LF``), every checksum checked. Full 64-char lines are checked at once with numpy;
    a block of other shapes falls back to line by line."""
    n = len(block)
    if n == 0:
        return b""
    if block[-1] != LF:
        raise ScipError("data lines do not end in LF")
    stride = LINE_CHARS + 2
    full = n // stride
    rest = n - full * stride
    end = full * stride
    if not full or (0 < rest < 3) or block[stride - 1:end:stride] != b"\n" * full:
        return _join_slow(block)
    lines = np.frombuffer(block, dtype=np.uint8, count=end).reshape(full, stride)
    body = lines[:, :LINE_CHARS]
    # sum mod 256 per line, then (& 0x3F) + 0x30 by table: fewer numpy calls
    expect = body.sum(axis=1, dtype=np.uint8).tobytes().translate(_CHECKSUM_OF_SUM)
    if expect != block[LINE_CHARS:end:stride]:
        got = block[LINE_CHARS:end:stride]
        bad = next(i for i in range(full) if expect[i] != got[i])
        raise ScipChecksumError(f"checksum mismatch on data line {bad}")
    head = body.tobytes()
    if rest == 0:
        return head
    tail = block[end:-1]
    if LF in tail:
        return _join_slow(block)
    return head + check_line(tail)


def _join_slow(block: bytes) -> bytes:
    lines = block[:-1].split(b"\n")
    out = []
    for i, line in enumerate(lines):
        if len(line) > LINE_CHARS + 1:
            raise ScipError(f"data line {i} is {len(line)} bytes long (max {LINE_CHARS + 1})")
        out.append(check_line(line))
    return b"".join(out)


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
