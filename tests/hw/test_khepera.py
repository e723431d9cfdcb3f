"""Khepera III codec, odometry and driver (fake on a pty; real robot with
MANETD_TEST_KHEPERA): watchdog measured on the fake's side, faults one by one."""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Iterator

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.geometry import Pose
from manetd.hw import khepera as kh
from manetd.hw import khepera_codec as khc
from manetd.hw.fake_khepera import FakeKhepera, KheperaHooks
from manetd.hw.khepera import KheperaDriver
from manetd.hw.khepera_codec import KheperaError
from manetd.hw.khepera_config import KheperaConfig
from manetd.hw.odometry import EncoderOdometry, counter_delta
from manetd.testing.async_devices import AsyncKhepera

# -- codec --------------------------------------------------------------------------


def test_protocol_examples() -> None:
    assert khc.set_speed_command(20000, 20000) == b"D,l20000,l20000\n"
    assert khc.parse_reply(b"d\r\n", "D") == []
    assert khc.parse_pair(b"e,20000,20000\r\n", "E") == (20000, 20000)
    assert khc.parse_pair(b"r,-5,2147483647", "R") == (-5, 2147483647)
    assert khc.parse_version(b"b,3,0\r\n") == (3, 0)
    assert khc.encode_command("C", 0, "d31") == b"C,0,d31\n"
    assert khc.encode_command("I", 100000, -3) == b"I,l100000,l-3\n"
    with pytest.raises(khc.KheperaUnknownCommandError):
        khc.parse_reply(b"$\r\n", "E")
    with pytest.raises(khc.KheperaProtocolError, match="not an answer"):
        khc.parse_reply(b"r,1,2", "E")
    with pytest.raises(khc.KheperaProtocolError, match="3 values, expected 2"):
        khc.parse_pair(b"e,1,2,3", "E")


def test_ir_and_ultrasound_replies() -> None:
    ir = khc.parse_ir(b"n," + b",".join(str(i).encode() for i in range(11)) + b",1234\r\n")
    assert ir.values == tuple(range(11)) and ir.timestamp_ms == 1234
    assert ir.by_name()["front_left"] == 3 and ir.by_name()["ground_left"] == 10
    us = khc.parse_ultrasound(b"g,2,35,900,2,120,400,7" + b",0" * 9 + b",15")
    assert us.echoes == 2 and us.distances_m == (0.35, 1.2) and us.noise == 15
    assert us.nearest_m == 0.35
    none = khc.parse_ultrasound(b"g,0" + b",0" * 15 + b",15")
    assert none.nearest_m == math.inf
    with pytest.raises(khc.KheperaProtocolError, match="echo count"):
        khc.parse_ultrasound(b"g,6" + b",0" * 16)


PARSERS = [
    lambda b: khc.parse_reply(b, "E"),
    khc.parse_version,
    lambda b: khc.parse_pair(b, "R"),
    khc.parse_ir,
    khc.parse_ultrasound,
    khc.parse_battery,
]


@settings(max_examples=300, deadline=1000)
@given(st.binary(max_size=600), st.sampled_from(range(len(PARSERS))))
def test_fuzz_parsers_raise_only_their_error(data: bytes, which: int) -> None:
    with contextlib.suppress(khc.KheperaProtocolError):
        PARSERS[which](data)


@settings(max_examples=200, deadline=1000)
@given(st.integers(khc.INT32_MIN, khc.INT32_MAX), st.integers(khc.INT32_MIN, khc.INT32_MAX))
def test_pair_round_trip(a: int, b: int) -> None:
    line = f"r,{a},{b}\r\n".encode()
    assert khc.parse_pair(line, "R") == (a, b)
    req = khc.encode_command("I", a, b)
    assert [int(x.lstrip("l")) for x in req.decode().strip().split(",")[1:]] == [a, b]


def test_saturation_keeps_curvature() -> None:
    left, right = kh.saturate(0.6, 0.3, 0.3)
    assert (left, right) == pytest.approx((0.3, 0.15))
    assert kh.saturate(0.1, -0.2, 0.3) == (0.1, -0.2)


def test_unit_factors_follow_firmware() -> None:
    c = KheperaConfig()
    assert c.factors(2) == (144010.0, 0.04629e-3)
    assert c.factors(3) == (218720.0, 0.03068e-3)
    assert KheperaConfig(speed_units_per_mps=200000.0).factors(2)[0] == 200000.0


# -- odometry -----------------------------------------------------------------------


def test_counter_delta_handles_wrap() -> None:
    assert counter_delta(-(1 << 31) + 4, (1 << 31) - 6) == 10
    assert counter_delta(3, 10) == -7
    assert counter_delta(2, 65530, bits=16) == 8


def test_odometry_straight_and_turn() -> None:
    mpc = 1e-4
    o = EncoderOdometry(mpc, axle_m=0.1)
    o.update(0, 0)
    p = o.update(10000, 10000)  # 1 m straight
    assert (p.x_m, p.y_m, p.theta_rad) == pytest.approx((1.0, 0.0, 0.0))
    quarter = round(math.pi / 2 * 0.05 / mpc)  # spin on the spot by pi/2
    p = o.update(10000 - quarter, 10000 + quarter)
    assert p.theta_rad == pytest.approx(math.pi / 2, abs=1e-3)
    assert (p.x_m, p.y_m) == pytest.approx((1.0, 0.0), abs=1e-9)


def test_odometry_across_counter_wrap() -> None:
    o = EncoderOdometry(1e-4, axle_m=0.1)
    top = (1 << 31) - 100
    o.update(top, top)
    p = o.update(-(1 << 31) + 100, -(1 << 31) + 100)  # 200 counts forward through the wrap
    assert p.x_m == pytest.approx(0.02)


# -- driver -------------------------------------------------------------------------


@pytest.fixture(params=["fake", "real"])
def any_khepera(request: pytest.FixtureRequest) -> Iterator[str]:
    if request.param == "real":
        yield request.getfixturevalue("real_khepera_port")
        return
    f = FakeKhepera()
    try:
        yield f.port
    finally:
        f.close()


@pytest.fixture
def fake() -> Iterator[FakeKhepera]:
    f = FakeKhepera()
    try:
        yield f
    finally:
        f.close()


def test_connect_sensors_and_stop_on_close(any_khepera: str) -> None:
    d = KheperaDriver(any_khepera)
    try:
        fw = d.connect()
        assert fw[0] >= 1
        ir = d.read_ir()
        assert len(ir.values) == 11
        us = d.read_ultrasound(3)
        assert 0 <= us.echoes <= 5
        b = d.read_battery()
        assert 0.0 < b.voltage_v < 20.0 and 0.0 <= b.percent <= 100.0
        d.set_speeds(0.02, 0.02)
        vl, vr = d.read_speeds()
        assert vl == pytest.approx(0.02, abs=0.005) and vr == pytest.approx(0.02, abs=0.005)
    finally:
        d.close()
        d.close()


def test_watchdog_zero_speed_read_back(any_khepera: str) -> None:
    """On any robot: after the last command the measured wheel speed drops to zero
    (the fake's wire-side measure is the next test)."""
    d = KheperaDriver(any_khepera)
    try:
        d.connect()
        d.set_speeds(0.02, 0.02)
        t_last = time.monotonic()
        while True:
            vl, vr = d.read_speeds()
            if vl == 0.0 and vr == 0.0:
                break
            assert time.monotonic() - t_last < 1.5, "wheels still turning 1.5 s after the last command"
        took = time.monotonic() - t_last
    finally:
        d.close()
    assert 0.45 <= took <= 0.8  # watchdog 0.5 s, plus the read that saw it


def test_watchdog_stops_wheels_within_0_6s_on_the_wire(fake: FakeKhepera) -> None:
    d = KheperaDriver(fake.port)
    try:
        d.connect()
        for _ in range(3):
            d.set_speeds(0.1, 0.1)
        last = fake.speed_commands()[-1]
        assert not last.is_stop
        stop = fake.wait_for_command(lambda c: c.is_stop, last.time_s, 2.0)
    finally:
        d.close()
    assert stop is not None, "the watchdog never stopped the wheels"
    assert 0.45 <= stop.time_s - last.time_s <= 0.6
    assert d.stats.watchdog_stops == 1


def test_watchdog_timeout_is_configuration(fake: FakeKhepera) -> None:
    d = KheperaDriver(fake.port, KheperaConfig(watchdog_timeout_s=0.15))
    try:
        d.connect()
        d.set_speeds(0.05, -0.05)
        last = fake.speed_commands()[-1]
        stop = fake.wait_for_command(lambda c: c.is_stop, last.time_s, 2.0)
    finally:
        d.close()
    assert stop is not None and stop.time_s - last.time_s <= 0.2


def test_fresh_commands_keep_the_wheels_turning(fake: FakeKhepera) -> None:
    now = [0.0]
    d = KheperaDriver(fake.port, clock=lambda: now[0])
    try:
        d.connect(watchdog=False)  # the synchronous core, driven with our clock
        d.set_speeds(0.1, 0.1)
        for t in (0.3, 0.6, 0.9):
            now[0] = t
            assert not d.watchdog_poll(t)
            d.set_speeds(0.1, 0.1)
        now[0] = 1.41
        assert d.watchdog_poll(1.41)
        assert fake.speed_commands()[-1].is_stop
        assert not d.watchdog_poll(5.0)  # already stopped: nothing more sent
    finally:
        d.close()


def test_a_khepera_that_is_gone_logs_a_few_warnings_per_10_s_not_two_every_poll(
        fake: FakeKhepera, caplog: pytest.LogCaptureFixture) -> None:
    # the wheels were turning when the robot went (unplugged, powered off): the
    # watchdog tries to stop them at every poll (50 ms), and says so rate-limited
    now = [0.0]
    d = KheperaDriver(fake.port, clock=lambda: now[0])
    caplog.set_level(logging.WARNING, logger="manetd.hw.khepera")
    try:
        d.connect(watchdog=False)
        d.set_speeds(0.1, 0.1)
        fake.disappear()
        polls = 0
        for k in range(1, 201):  # a 10 s outage, polled as the watchdog thread does
            now[0] = 0.5 + 0.05 * k
            polls += d.watchdog_poll(now[0])
        assert polls == 200 and d.stats.watchdog_stops == 200  # it kept trying
        during = [r.getMessage() for r in caplog.records]
        now[0] = 11.0  # 10 s after the first warning: one line says what was held back
        d.watchdog_poll(now[0])
        after = [r.getMessage() for r in caplog.records][len(during):]
    finally:
        d.close()
    burst = 5
    assert len(during) == 2 * burst, during  # was 400: two every poll
    assert sum("no speed command" in m for m in during) == burst
    assert sum("watchdog stop failed" in m for m in during) == burst
    assert all(m.startswith(f"{fake.port}: ") for m in during)
    assert len(after) == 4, after  # the two summaries, then this poll's two
    assert "(195 warnings of watchdog held back by the rate limit, this the latest)" in after[0]
    assert "watchdog stop failed" in after[1] and "195 warnings of watchdog stop held back" in after[1]


def test_odometry_follows_the_fake(fake: FakeKhepera) -> None:
    now = [0.0]
    fk = FakeKhepera(clock=lambda: now[0], encoder_start=((1 << 31) - 50, (1 << 31) - 50))
    d = KheperaDriver(fk.port, clock=lambda: now[0])
    try:
        d.connect(watchdog=False)
        d.set_speeds(0.1, 0.1)
        now[0] = 2.0  # 0.2 m straight on the fake's clock, across the counter wrap
        d.stop()
        p = d.update_odometry()
        assert p.x_m == pytest.approx(fk.pose.x_m, abs=1e-4) and p.x_m == pytest.approx(0.2, abs=1e-3)
        d.set_speeds(-0.05, 0.05)
        now[0] = 3.0
        d.stop()
        p = d.update_odometry()
        assert p.theta_rad == pytest.approx(fk.pose.theta_rad, abs=1e-3)
        assert p.theta_rad == pytest.approx(0.1 / 0.0885, abs=1e-3)
    finally:
        d.close()
        fk.close()


def test_old_firmware_uses_old_units() -> None:
    with FakeKhepera(firmware=(2, 5)) as f:
        d = KheperaDriver(f.port)
        try:
            d.connect()
            assert d.set_speeds(0.1, 0.1) == (14401, 14401)
            assert d.m_per_count == pytest.approx(0.04629e-3)
        finally:
            d.close()


def test_unknown_command_reply(fake: FakeKhepera) -> None:
    fake.reject("N")
    d = KheperaDriver(fake.port)
    try:
        d.connect()
        with pytest.raises(KheperaError, match="unknown command"):
            d.read_ir()
        assert d.read_encoders() is not None  # the driver goes on
    finally:
        d.close()


def test_garbage_is_skipped_within_1s(fake: FakeKhepera) -> None:
    d = KheperaDriver(fake.port)
    try:
        d.connect()
        fake.inject(b"\x00\xffzz,12\r\nq,1\r\nnoise")
        t0 = time.monotonic()
        while True:
            try:
                d.read_encoders()
                break
            except KheperaError:
                assert time.monotonic() - t0 < 1.0
        assert time.monotonic() - t0 < 1.0
    finally:
        d.close()


def test_stall_times_out_and_recovers(fake: FakeKhepera) -> None:
    d = KheperaDriver(fake.port, KheperaConfig(command_timeout_s=0.1))
    try:
        d.connect()
        fake.stall()
        with pytest.raises(KheperaError, match="no reply"):
            d.read_encoders()
        fake.resume()
        d.read_encoders()
        assert d.stats.timeouts == 1
    finally:
        d.close()


def test_device_gone_stops_and_reconnects(fake: FakeKhepera) -> None:
    d = KheperaDriver(fake.port)
    try:
        d.connect()
        d.set_speeds(0.1, 0.1)
        fake.disappear()
        with pytest.raises(KheperaError):
            d.set_speeds(0.1, 0.1)
        fake.reappear()
        t0 = time.monotonic()
        d.connect()
        assert time.monotonic() - t0 < 2.0
        d.set_speeds(0.05, 0.05)
        assert fake.speed_commands()[-1].left_units == round(0.05 * 218720)
    finally:
        d.close()
    assert fake.speed_commands()[-1].is_stop  # close stopped the wheels


def test_hooks_attach_a_world() -> None:
    seen: list[tuple[float, float]] = []
    hooks = KheperaHooks(on_speeds=lambda lm, rm, t: seen.append((lm, rm)),
                         wheel_travel=lambda t: (0.5, 0.5),
                         ir=lambda: [7] * 11, ultrasound=lambda: [0.3, 0.4, 0.5, 0.6, math.inf])
    with FakeKhepera(hooks=hooks, pose=Pose(1.0, 2.0, 0.0)) as f:
        d = KheperaDriver(f.port)
        try:
            d.connect()
            d.set_speeds(0.1, 0.2)
            assert d.read_ir().values == (7,) * 11
            assert d.read_ultrasound(3).nearest_m == pytest.approx(0.5)
            assert d.read_ultrasound(5).echoes == 0
            assert d.read_encoders() == (round(0.5 / 0.03068e-3),) * 2
        finally:
            d.close()
    assert (0.1, 0.2) in [(pytest.approx(a), pytest.approx(b)) for a, b in seen]
    assert seen[-1] == (0.0, 0.0)


async def test_async_wrapper(fake: FakeKhepera) -> None:
    d = KheperaDriver(fake.port)
    a = AsyncKhepera(d)
    await __import__("asyncio").to_thread(d.connect)
    try:
        assert await a.async_set_speeds(0.1, 0.1) == (21872, 21872)
        assert isinstance(await a.async_update_odometry(), Pose)
    finally:
        await a.async_close()
    assert fake.speed_commands()[-1].is_stop
