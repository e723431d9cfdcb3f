"""Telemetry datagram codec (sans-IO): bytes in, :class:`TelemetryPacket` out, signed.

Wire format, version 2, big-endian (network order)::

    offset  size  field
         0     4  magic b"MNTL"
         4     1  version (2; 1 had a CRC-32 in place of the MAC)
         5     1  flags: bit 0 pose present, bit 1 sender clock synchronised
         6     2  length: whole datagram in bytes (header + padding + MAC)
         8     8  run_id (unsigned 64-bit, random at every sender start)
        16     8  seq (unsigned, < 2**62, 0 for the first packet of a run)
        24     8  send_time_ns (signed, ns since the Unix epoch, sender's CLOCK_REALTIME)
        32    24  x_m, y_m, theta_rad (float64; zero when bit 0 is clear)
        56     n  padding (zero bytes) up to the chosen size
    length-16 16  MAC: HMAC-SHA256(telemetry key, bytes [0, length - 16))[:16]

The telemetry key (``manetd keygen``, the key-file rule of :mod:`manetd.keys`) is
held by the agent's sender and the base's logger only: nobody else on the mesh can
make a datagram the logger takes, whatever run id and sequence number it carries.
A recorded datagram still verifies: :mod:`manetd.telemetry.seqtrack` counts a copy
as a duplicate and refuses one from behind its window.

:meth:`TelemetryCodec.decode` raises only :class:`WireError`, whose ``reason`` is one
of :data:`REASONS` (the counter key for rejected datagrams).
"""

from __future__ import annotations

import hmac
import math
import struct
from dataclasses import dataclass
from typing import Final

from manetd.geometry import Pose
from manetd.keys import MAC_BYTES, MIN_KEY_BYTES, TruncatedHmac

MAGIC: Final = b"MNTL"
VERSION: Final = 2
FLAG_POSE: Final = 0x01
FLAG_CLOCK_SYNCED: Final = 0x02
KNOWN_FLAGS: Final = FLAG_POSE | FLAG_CLOCK_SYNCED

_HEADER = struct.Struct("!4sBBHQQqddd")
HEADER_SIZE: Final = _HEADER.size  # 56 bytes
MIN_SIZE: Final = HEADER_SIZE + MAC_BYTES  # 72 bytes: no padding
MAX_SIZE: Final = 65507  # largest UDP payload over IPv4
MAX_SEQ: Final = 2**62 - 1  # counts of packets stay within signed 64-bit integers

NOT_TELEMETRY: Final = "not_telemetry"
UNKNOWN_VERSION: Final = "unknown_version"
TRUNCATED: Final = "truncated"
BAD_LENGTH: Final = "bad_length"
BAD_MAC: Final = "bad_mac"
BAD_FIELD: Final = "bad_field"
REASONS: Final = (NOT_TELEMETRY, UNKNOWN_VERSION, TRUNCATED, BAD_LENGTH, BAD_MAC, BAD_FIELD)


class WireError(ValueError):
    """A datagram is not a valid telemetry packet. ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}")


@dataclass(frozen=True, slots=True)
class TelemetryPacket:
    """One telemetry datagram.

    ``run_id``: the sender run (unsigned 64-bit); ``seq``: sequence number in the run;
    ``send_time_ns``: sender's wall clock at send (ns since the Unix epoch);
    ``pose``: the agent's pose (m, m, rad) when its status socket answered, else None;
    ``clock_synced``: the sender's clock was synchronised (NTP/PTP) when it sent;
    ``size_b``: datagram size (bytes, with padding).
    """

    run_id: int
    seq: int
    send_time_ns: int
    pose: Pose | None = None
    clock_synced: bool = False
    size_b: int = MIN_SIZE


class TelemetryCodec:
    """Encoder and decoder of signed telemetry datagrams under one telemetry ``key``
    (>= 16 bytes, :func:`manetd.keys.load_key`)."""

    def __init__(self, key: bytes) -> None:
        if len(key) < MIN_KEY_BYTES:
            raise ValueError(f"telemetry key must be at least {MIN_KEY_BYTES} bytes")
        self._mac = TruncatedHmac(bytes(key))

    def encode(self, packet: TelemetryPacket) -> bytes:
        """The datagram for ``packet``; padded with zero bytes to ``packet.size_b``.

        Raises ``ValueError`` when a field is out of range (size, seq, run id, pose).
        """
        size = packet.size_b
        if not MIN_SIZE <= size <= MAX_SIZE:
            raise ValueError(f"size_b {size} out of range [{MIN_SIZE}, {MAX_SIZE}] bytes")
        if not 0 <= packet.seq <= MAX_SEQ:
            raise ValueError(f"seq {packet.seq} out of range [0, 2**62)")
        if not 0 <= packet.run_id < 2**64:
            raise ValueError(f"run_id {packet.run_id} out of range [0, 2**64)")
        flags = FLAG_CLOCK_SYNCED if packet.clock_synced else 0
        x = y = th = 0.0
        if packet.pose is not None:
            x, y, th = packet.pose.x_m, packet.pose.y_m, packet.pose.theta_rad
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                raise ValueError(f"pose {packet.pose} is not finite")
            flags |= FLAG_POSE
        head = _HEADER.pack(MAGIC, VERSION, flags, size, packet.run_id, packet.seq,
                            packet.send_time_ns, x, y, th)
        body = head + bytes(size - MIN_SIZE)
        return body + self._mac.mac(body)

    def decode(self, data: bytes) -> TelemetryPacket:
        """Parse and verify one datagram. Raises :class:`WireError` (and nothing else) on
        bad input; the MAC is checked before any field is believed."""
        n = len(data)
        if n < len(MAGIC):
            if n and data == MAGIC[:n]:
                raise WireError(TRUNCATED, f"{n} bytes, shorter than the magic")
            raise WireError(NOT_TELEMETRY, f"{n} bytes, no telemetry magic")
        if data[:4] != MAGIC:
            raise WireError(NOT_TELEMETRY, f"magic {bytes(data[:4])!r} is not {MAGIC!r}")
        if n < 5:
            raise WireError(TRUNCATED, f"{n} bytes, no version byte")
        if data[4] != VERSION:
            raise WireError(UNKNOWN_VERSION, f"version {data[4]}, this logger reads version {VERSION}")
        if n < MIN_SIZE:
            raise WireError(TRUNCATED, f"{n} bytes, shorter than the {MIN_SIZE}-byte minimum")
        _, _, flags, length, run_id, seq, send_ns, x, y, th = _HEADER.unpack_from(data)
        if length < MIN_SIZE:
            raise WireError(BAD_LENGTH, f"declared length {length} below the {MIN_SIZE}-byte minimum")
        if n < length:
            raise WireError(TRUNCATED, f"{n} bytes of a declared {length}")
        if n > length:
            raise WireError(BAD_LENGTH, f"{n} bytes, declared length {length}")
        body = bytes(data[:length - MAC_BYTES])
        if not hmac.compare_digest(self._mac.mac(body), bytes(data[length - MAC_BYTES:length])):
            raise WireError(BAD_MAC, "not signed with the telemetry key (forged, corrupted, another key)")
        if flags & ~KNOWN_FLAGS:
            raise WireError(BAD_FIELD, f"unknown flag bits 0x{flags & ~KNOWN_FLAGS:02x}")
        if seq > MAX_SEQ:
            raise WireError(BAD_FIELD, f"seq {seq} >= 2**62")
        pose = None
        if flags & FLAG_POSE:
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                raise WireError(BAD_FIELD, "pose is not finite")
            pose = Pose(x, y, th)
        return TelemetryPacket(run_id=run_id, seq=seq, send_time_ns=send_ns, pose=pose,
                               clock_synced=bool(flags & FLAG_CLOCK_SYNCED), size_b=n)


def header_seq(data: bytes) -> int | None:
    """The sequence number field of a datagram, unverified (a relay or a test proxy
    looking at traffic it cannot verify), or None when too short."""
    return int.from_bytes(data[16:24], "big") if len(data) >= 24 else None


def run_id_hex(run_id: int) -> str:
    """``run_id`` as the 16 hex digits shown to users."""
    return f"{run_id:016x}"


def parse_run_id(text: str) -> int:
    """A run id from its hex form (as printed by :func:`run_id_hex`); ``ValueError`` if bad."""
    try:
        value = int(text, 16)
    except ValueError:
        raise ValueError(f"run id {text!r} is not hexadecimal (e.g. 0123456789abcdef)") from None
    if not 0 <= value < 2**64:
        raise ValueError(f"run id {text!r} does not fit 64 bits")
    return value
