"""The telemetry datagram codec: round trips, signatures, and every kind of bad input
rejected by its reason (and only ever with WireError)."""

from __future__ import annotations

import hmac
import math
import struct
import zlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from manetd.geometry import Pose
from manetd.telemetry import wire
from manetd.telemetry.wire import TelemetryCodec, TelemetryPacket, WireError

from .conftest import CODEC, KEY

encode, decode = CODEC.encode, CODEC.decode

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
poses = st.none() | st.builds(Pose, finite, finite, finite)
packets = st.builds(
    TelemetryPacket,
    run_id=st.integers(0, 2**64 - 1), seq=st.integers(0, wire.MAX_SEQ),
    send_time_ns=st.integers(-(2**63), 2**63 - 1), pose=poses, clock_synced=st.booleans(),
    size_b=st.integers(wire.MIN_SIZE, 2000))


@given(packets)
def test_round_trip(pkt: TelemetryPacket) -> None:
    data = encode(pkt)
    assert len(data) == pkt.size_b
    assert decode(data) == pkt


def test_known_layout() -> None:
    pkt = TelemetryPacket(run_id=0x0123456789ABCDEF, seq=5, send_time_ns=1_700_000_000_000_000_000,
                          pose=Pose(1.5, -2.0, 0.25), clock_synced=True, size_b=76)
    data = encode(pkt)
    assert data[:4] == b"MNTL" and data[4] == 2 and data[5] == 0x03
    assert struct.unpack_from("!H", data, 6)[0] == 76
    assert data[8:16] == bytes.fromhex("0123456789abcdef")
    assert struct.unpack_from("!Q", data, 16)[0] == 5
    assert struct.unpack_from("!ddd", data, 32) == (1.5, -2.0, 0.25)
    assert data[56:60] == bytes(4)  # padding
    assert data[60:] == hmac.digest(KEY, data[:60], "sha256")[:16]
    assert wire.header_seq(data) == 5


def test_no_pose_means_zeroed_fields_and_flag_clear() -> None:
    data = encode(TelemetryPacket(run_id=1, seq=0, send_time_ns=0))
    assert data[5] == 0 and data[32:56] == bytes(24)
    assert decode(data).pose is None


GOOD = encode(TelemetryPacket(run_id=99, seq=3, send_time_ns=10, pose=Pose(1, 2, 3), size_b=80))


def _resign(data: bytearray, key: bytes = KEY) -> bytes:
    n = len(data)
    data[n - 16:n] = hmac.digest(key, bytes(data[:n - 16]), "sha256")[:16]
    return bytes(data)


def _patch(offset: int, fmt: str, *values: object) -> bytes:
    """GOOD with a field changed, signed again with the key (a member's bad encoder)."""
    d = bytearray(GOOD)
    struct.pack_into(fmt, d, offset, *values)
    return _resign(d)


def _forged(offset: int, fmt: str, *values: object) -> bytes:
    """GOOD with a field changed by someone without the key: the old CRC-32 made good,
    or signed with another key."""
    d = bytearray(GOOD)
    struct.pack_into(fmt, d, offset, *values)
    return bytes(d[:-4]) + zlib.crc32(bytes(d[:-4])).to_bytes(4, "big")


@pytest.mark.parametrize(("data", "reason"), [
    (b"", wire.NOT_TELEMETRY),
    (b"\x00\x01", wire.NOT_TELEMETRY),
    (b"MN", wire.TRUNCATED),
    (b"XNTL" + GOOD[4:], wire.NOT_TELEMETRY),
    (b"MNTL", wire.TRUNCATED),
    (b"MNTL\x03" + bytes(100), wire.UNKNOWN_VERSION),
    (b"MNTL\x01" + GOOD[5:], wire.UNKNOWN_VERSION),  # version 1: a CRC, no MAC
    (b"MNTL\x00" + GOOD[5:], wire.UNKNOWN_VERSION),
    (GOOD[:71], wire.TRUNCATED),
    (GOOD[:79], wire.TRUNCATED),
    (GOOD + b"\x00", wire.BAD_LENGTH),
    (_patch(6, "!H", 20), wire.BAD_LENGTH),
    (_patch(5, "!B", 0x81), wire.BAD_FIELD),
    (_patch(16, "!Q", 2**62), wire.BAD_FIELD),
    (_patch(16, "!Q", 2**64 - 1), wire.BAD_FIELD),
    (_patch(32, "!d", math.nan), wire.BAD_FIELD),
    (_patch(48, "!d", math.inf), wire.BAD_FIELD),
    (_forged(16, "!Q", 4), wire.BAD_MAC),  # a missing seq made up
    (_forged(8, "!Q", 12345), wire.BAD_MAC),  # another run id
    (_resign(bytearray(GOOD), b"another team's key 0123456789abc"), wire.BAD_MAC),
    (GOOD[:-16] + bytes(16), wire.BAD_MAC),
])
def test_bad_input_names_its_reason(data: bytes, reason: str) -> None:
    with pytest.raises(WireError) as err:
        decode(data)
    assert err.value.reason == reason
    assert reason in str(err.value)


def test_every_truncation_is_rejected() -> None:
    for n in range(len(GOOD)):
        with pytest.raises(WireError) as err:
            decode(GOOD[:n])
        assert err.value.reason in (wire.TRUNCATED, wire.NOT_TELEMETRY)


def test_every_single_bit_flip_is_rejected() -> None:
    for i in range(len(GOOD) * 8):
        d = bytearray(GOOD)
        d[i // 8] ^= 1 << (i % 8)
        with pytest.raises(WireError):
            decode(bytes(d))


@given(st.binary(max_size=200))
def test_arbitrary_bytes_raise_only_wire_error(data: bytes) -> None:
    try:
        pkt = decode(data)
    except WireError as exc:
        assert exc.reason in wire.REASONS
    else:  # only a valid datagram decodes, and it re-encodes to itself
        assert encode(pkt) == data


@pytest.mark.parametrize("pkt", [
    TelemetryPacket(run_id=1, seq=-1, send_time_ns=0),
    TelemetryPacket(run_id=1, seq=2**62, send_time_ns=0),
    TelemetryPacket(run_id=2**64, seq=0, send_time_ns=0),
    TelemetryPacket(run_id=1, seq=0, send_time_ns=0, size_b=71),
    TelemetryPacket(run_id=1, seq=0, send_time_ns=0, size_b=65508),
    TelemetryPacket(run_id=1, seq=0, send_time_ns=0, pose=Pose(math.nan, 0, 0)),
])
def test_encode_refuses_out_of_range(pkt: TelemetryPacket) -> None:
    with pytest.raises(ValueError):
        encode(pkt)


def test_a_short_key_is_refused() -> None:
    with pytest.raises(ValueError, match="at least 16 bytes"):
        TelemetryCodec(b"k" * 15)


def test_run_id_text() -> None:
    assert wire.run_id_hex(255) == "00000000000000ff"
    assert wire.parse_run_id("00000000000000ff") == 255
    assert wire.parse_run_id(wire.run_id_hex(2**64 - 1)) == 2**64 - 1
    for bad in ("zz", "", "1" * 17):
        with pytest.raises(ValueError):
            wire.parse_run_id(bad)
