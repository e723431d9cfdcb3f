"""SCIP 2.0 (Hokuyo URG) as a sans-IO codec: bytes in, values out; no port, no clock.

Framing (Hokuyo's SCIP 2.0 specification): a request is a 2-letter command, parameters, an
optional ``;tag`` and LF. A reply is the echo of the request line, a status line
(2 chars + checksum), zero or more data lines (<= 64 chars + checksum) and an empty
line, so every reply ends in LF LF. :class:`~manetd.hw.scip_commands.ReplyFramer` cuts a byte stream into
reply blocks, :func:`~manetd.hw.scip_commands.parse_reply` checks a block's structure and status checksum
(both :mod:`manetd.hw.scip_commands`), :func:`~manetd.hw.scip_scans.decode_scan`
(:mod:`manetd.hw.scip_scans`) turns a GD/MD reply into a timestamp and range values,
with the vectorised decode of the data lines here. This module: errors, checksums,
the 6-bit character encoding and data-line framing. Every parser raises only
:class:`ScipError` (or a subclass) on bad input.

Units: range values are integers in mm as the sensor sends them (values below
DMIN are error codes, see :data:`RANGE_ERROR_CODES`); timestamps are the sensor's
24-bit ms counter; :class:`~manetd.hw.scip_scans.TimestampUnwrapper` turns them into seconds.
"""

from __future__ import annotations

import re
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
