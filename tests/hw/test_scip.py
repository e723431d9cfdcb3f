"""SCIP 2.0 codec: the byte examples of the SCIP 2.0 specification, round trips, and fuzzing of
every parser (only ScipError, never hangs)."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.hw import scip, scip_commands, scip_scans

# -- the examples of the SCIP 2.0 specification ------------------------------------


def test_checksum_examples() -> None:
    for line, cs in [(b"00", b"P"), (b"99", b"b"), (b"01", b"Q"), (b"0E", b"e")]:
        assert bytes([scip.checksum(line)]) == cs
        assert scip.check_line(line + cs) == line
    with pytest.raises(scip.ScipChecksumError):
        scip.check_line(b"00Q")


def test_info_line_checksum_excludes_semicolon() -> None:
    assert scip_commands.encode_info_line("DMIN", "20") == b"DMIN:20;4\n"
    assert scip_commands.encode_info_line("ARES", "1024") == b"ARES:1024;\\\n"
    reply = scip_commands.parse_reply(b"PP\n00P\nDMIN:20;4\nARES:1024;\\\n")
    assert scip_commands.parse_info(reply) == {"DMIN": "20", "ARES": "1024"}
    with pytest.raises(scip.ScipChecksumError):
        scip_commands.parse_info(scip_commands.parse_reply(b"PP\n00P\nDMIN:20;5\n"))


def test_encoding_examples() -> None:
    assert scip.encode_int(1234, 2) == b"CB"
    assert scip.encode_int(5432, 3) == b"1Dh"
    assert scip.encode_int(16000000, 4) == b"m2@0"
    assert scip.decode_int(b"CB") == 1234
    assert scip.decode_int(b"1Dh") == 5432
    assert scip.decode_int(b"m2@0") == 16000000


def test_full_gd_exchange() -> None:
    assert scip_commands.gd_command(384, 386, 1) == b"GD0384038601\n"
    rx = b"GD0384038601\n00P\nm2@0?\n0?X0CB1DhI\n\n"
    framer = scip_commands.ReplyFramer()
    (block,) = framer.feed(rx)
    raw = scip_scans.decode_scan(scip_commands.parse_reply(block))
    assert raw.timestamp_ms == 16000000
    assert raw.values.tolist() == [1000, 1234, 5432]
    assert scip_scans.encode_scan_reply(b"GD0384038601", "00", 16000000, [1000, 1234, 5432]) == rx


def test_pp_angles_urg04lx() -> None:
    fields = {"MODL": "URG-04LX", "DMIN": "20", "DMAX": "5600", "ARES": "1024", "AMIN": "44",
              "AMAX": "725", "AFRT": "384", "SCAN": "600"}
    p = scip_commands.parse_params(fields)
    assert p.steps == 682 and p.scan_period_s == pytest.approx(0.1)
    assert p.angle_rad(384) == 0.0
    assert p.angle_rad(385) == pytest.approx(math.radians(0.3515625))
    a = p.angles_rad(44, 725)
    assert a.shape == (682,) and a[0] == pytest.approx(-340 * 2 * math.pi / 1024)
    assert p.angles_rad(44, 725, 3).shape == (228,)
    with pytest.raises(scip.ScipError, match="no AFRT"):
        scip_commands.parse_params({k: v for k, v in fields.items() if k != "AFRT"})


def test_value_straddling_two_lines() -> None:
    values = np.arange(682) * 7 % 5600
    payload = scip.encode_values(values)
    framed = scip.frame_data(payload)
    # 682 * 3 = 2046 chars: 31 full lines and one of 62; line 1 ends mid-value
    assert framed.count(b"\n") == 32 and 64 % 3 != 0
    assert scip.decode_values(scip.join_data_lines(framed)).tolist() == values.tolist()


def test_status_meanings() -> None:
    assert scip.status_meaning("GD", "10") == "laser is off (send BM)"
    assert scip.status_meaning("BM", "02") == "laser is already on"
    assert "firmware update" in scip.status_meaning("VV", "0I")
    err = scip.ScipStatusError("MD", "0E")
    assert "0E" in str(err) and "undefined command" in str(err)


def test_md_stream_frames() -> None:
    req = scip_commands.md_command(44, 725, 1, 0, 0)
    assert req == b"MD0044072501000\n"
    ack = b"MD0044072501000\n00P\n\n"
    scan = scip_scans.encode_scan_reply(b"MD0044072501000", "99", 1234, np.full(682, 1500))
    framer = scip_commands.ReplyFramer()
    blocks = framer.feed(ack + scan[:1000]) + framer.feed(scan[1000:])
    assert len(blocks) == 2
    assert scip_commands.parse_reply(blocks[0]).status == "00"
    raw = scip_scans.decode_scan(scip_commands.parse_reply(blocks[1]))
    assert raw.echo.same_request(scip_scans.parse_scan_echo(req.strip()))
    assert raw.values.shape == (682,) and (raw.values == 1500).all()


def test_short_and_long_scans_are_errors() -> None:
    scan = scip_scans.encode_scan_reply(b"GD0044072501", "00", 5, np.full(600, 1000))
    with pytest.raises(scip.ScipError, match="expected 2046"):
        scip_scans.decode_scan(scip_commands.parse_reply(scan[:-1]))
    long = scip_scans.encode_scan_reply(b"GD0044072501", "00", 5, np.full(700, 1000))
    with pytest.raises(scip.ScipError, match="expected 2046"):
        scip_scans.decode_scan(scip_commands.parse_reply(long[:-1]))


def test_timestamp_unwrap_and_clock_mapping() -> None:
    u = scip_scans.TimestampUnwrapper()
    top = (1 << 24) - 50
    assert u.unwrap(top) == pytest.approx(top / 1000)
    assert u.unwrap(50) == pytest.approx(((1 << 24) + 50) / 1000)
    m = scip_scans.ClockMapper(max_drift=0.0)
    # receive delays vary; the smallest offset wins
    assert m.map(1.0, 101.05) == pytest.approx(101.05)
    assert m.map(1.1, 101.11) == pytest.approx(101.11)
    assert m.map(1.2, 101.30) == pytest.approx(101.21)


def test_framer_bounds_memory_and_resyncs() -> None:
    f = scip_commands.ReplyFramer(max_block=1000)
    assert f.feed(b"x" * 1500) == []
    assert f.discarded_bytes == 1500 and f.pending == 0
    assert f.feed(b"\n\nQT\n00P\n\n") == [b"QT\n00P\n"]


def test_command_encoding_rejects_bad_input() -> None:
    assert scip_commands.encode_command("VV", tag="a1") == b"VV;a1\n"
    with pytest.raises(scip.ScipError):
        scip_commands.encode_command("VV", tag="x" * 17)
    with pytest.raises(scip.ScipError):
        scip_commands.encode_command("V\n", "")
    with pytest.raises(scip.ScipError):
        scip_commands.gd_command(500, 400)


# -- round trips --------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 4).flatmap(lambda w: st.tuples(
    st.just(w), st.lists(st.integers(0, (1 << (6 * w)) - 1), min_size=1, max_size=800))))
def test_values_round_trip(case: tuple[int, list[int]]) -> None:
    width, values = case
    framed = scip.frame_data(scip.encode_values(values, width))
    assert scip.decode_values(scip.join_data_lines(framed), width).tolist() == values
    for v in values[:5]:
        assert scip.decode_int(scip.encode_int(v, width)) == v


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 768).flatmap(lambda s: st.tuples(st.just(s), st.integers(s, 768))),
       st.integers(1, 99), st.integers(0, (1 << 24) - 1), st.data())
def test_scan_reply_round_trip(steps: tuple[int, int], cluster: int, ts: int,
                               data: st.DataObject) -> None:
    start, end = steps
    echo = scip_commands.gd_command(start, end, cluster).strip()
    n = scip_scans.parse_scan_echo(echo).count
    values = data.draw(st.lists(st.integers(0, (1 << 18) - 1), min_size=n, max_size=n))
    reply = scip_scans.encode_scan_reply(echo, "00", ts, values)
    (block,) = scip_commands.ReplyFramer().feed(reply)
    raw = scip_scans.decode_scan(scip_commands.parse_reply(block))
    assert raw.timestamp_ms == ts and raw.values.tolist() == values


# -- fuzzing: only ScipError, never a hang --------------------------------------------

GOOD = scip_scans.encode_scan_reply(b"MD0044072501000", "99", 77, np.full(682, 1234))


def _all_parsers(data: bytes) -> None:
    for fn in (
        scip_commands.parse_reply,
        lambda b: scip_scans.decode_scan(scip_commands.parse_reply(b)),
        lambda b: scip_commands.parse_info(scip_commands.parse_reply(b)),
        lambda b: scip_commands.parse_params(scip_commands.parse_info(scip_commands.parse_reply(b))),
        lambda b: scip_scans.decode_time_reply(scip_commands.parse_reply(b)),
        scip_scans.parse_scan_echo,
        scip.decode_int,
        scip.decode_values,
        scip.join_data_lines,
        scip.check_line,
    ):
        with contextlib.suppress(scip.ScipError):
            fn(data)
    f = scip_commands.ReplyFramer(max_block=4096)
    for block in f.feed(data):
        with contextlib.suppress(scip.ScipError):
            scip_scans.decode_scan(scip_commands.parse_reply(block))


@settings(max_examples=400, deadline=2000)
@given(st.binary(max_size=3000))
def test_fuzz_random_bytes(data: bytes) -> None:
    _all_parsers(data)


@settings(max_examples=400, deadline=2000)
@given(st.lists(st.tuples(st.integers(0, len(GOOD) - 1), st.integers(0, 255)), max_size=8),
       st.integers(0, len(GOOD)))
def test_fuzz_mutated_scans(flips: list[tuple[int, int]], cut: int) -> None:
    b = bytearray(GOOD)
    for pos, val in flips:
        b[pos] = val
    _all_parsers(bytes(b[:cut]))
    _all_parsers(bytes(b))


@settings(max_examples=200, deadline=2000)
@given(st.lists(st.sampled_from([b"PP", b"00P", b"DMIN:20;4", b"AMIN:x;0", b"", b"\n",
                                 b"m2@0?", b"0?X0CB1DhI", b"GD0384038601", b"99b"]),
                max_size=12))
def test_fuzz_structured_lines(lines: list[bytes]) -> None:
    _all_parsers(b"\n".join(lines) + b"\n")
