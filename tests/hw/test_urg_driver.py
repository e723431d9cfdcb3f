"""URG driver against the fake sensor on a real pty (and a real sensor when
MANETD_TEST_URG names its port): connect, streaming, and one test per fault."""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import pytest

from manetd.hw import scip_scans
from manetd.hw.fake_urg import FakeUrg, FakeUrgParams
from manetd.hw.scip import ScipError
from manetd.hw.urg import UrgDriver, UrgError
from manetd.hw.urg_config import UrgConfig
from manetd.hw.urg_records import Scan
from manetd.testing.async_devices import AsyncUrg


@pytest.fixture(params=["fake", "real"])
def any_urg(request: pytest.FixtureRequest) -> Iterator[str]:
    """The port of a fake URG, or of the real one (MANETD_TEST_URG)."""
    if request.param == "real":
        yield request.getfixturevalue("real_urg_port")
        return
    fake = FakeUrg(scan_period_s=0.025)
    try:
        yield fake.port
    finally:
        fake.close()


@pytest.fixture
def fake() -> Iterator[FakeUrg]:
    f = FakeUrg(scan_period_s=0.025)
    try:
        yield f
    finally:
        f.close()


def _scans(d: UrgDriver, n: int, timeout_s: float = 5.0) -> list[Scan]:
    out: list[Scan] = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n:
        assert time.monotonic() < deadline, f"only {len(out)} scans of {n}"
        out += d.poll()
    return out


@dataclass
class Collector:
    """Scans and state changes from the reader thread, with events to wait on."""

    scans: list[tuple[float, Scan]] = field(default_factory=list)
    states: list[tuple[float, str]] = field(default_factory=list)
    cond: threading.Condition = field(default_factory=threading.Condition)

    def on_scan(self, s: Scan) -> None:
        with self.cond:
            self.scans.append((time.monotonic(), s))
            self.cond.notify_all()

    def on_state(self, st: str) -> None:
        with self.cond:
            self.states.append((time.monotonic(), st))
            self.cond.notify_all()

    def wait_scan_after(self, t: float, timeout_s: float) -> float:
        with self.cond:
            ok = self.cond.wait_for(lambda: any(ts > t for ts, _ in self.scans), timeout_s)
        assert ok, f"no scan within {timeout_s} s"
        return min(ts for ts, _ in self.scans if ts > t)

    def wait_count(self, st: str, n: int, timeout_s: float) -> None:
        with self.cond:
            ok = self.cond.wait_for(lambda: sum(s == st for _, s in self.states) >= n, timeout_s)
        assert ok, f"state {st!r} not seen {n} times within {timeout_s} s"

    def wait_state(self, st: str, timeout_s: float) -> float:
        with self.cond:
            ok = self.cond.wait_for(lambda: any(s == st for _, s in self.states), timeout_s)
        assert ok, f"state {st!r} not reached within {timeout_s} s"
        return min(ts for ts, s in self.states if s == st)


def test_connect_and_stream(any_urg: str) -> None:
    d = UrgDriver(any_urg)
    try:
        info = d.connect()
        p = info.params
        assert p.dmin_m > 0 and p.dmax_m > p.dmin_m and p.steps > 0
        d.start_streaming()
        scans = _scans(d, 5)
    finally:
        d.close()
    for s in scans:
        assert s.ranges_m.shape == (p.steps,) == s.angles_rad.shape == s.error_codes.shape
        assert s.angles_rad[0] == pytest.approx(p.angle_rad(p.amin))
        assert s.angles_rad[-1] == pytest.approx(p.angle_rad(p.amax))
        # error codes kept apart: nan ranges exactly where a code is
        assert np.array_equal(np.isnan(s.ranges_m), s.error_codes >= 0)
        assert (s.error_codes < round(p.dmin_m * 1000)).all()
    ts = [s.sensor_time_s for s in scans]
    hosts = [s.host_time_s for s in scans]
    assert all(b > a for a, b in itertools.pairwise(ts))
    assert all(b >= a for a, b in itertools.pairwise(hosts))
    assert d.stats.scans == 5 and d.stats.checksum_errors == 0


def test_reconnect_after_close(any_urg: str) -> None:
    """A driver that dies without QT leaves the sensor streaming; the next connect
    (QT and drain) gets clean scans within 2 s."""
    first = UrgDriver(any_urg)
    try:
        first.connect()
        first.start_streaming()
        _scans(first, 2)
    finally:
        first._close_port()  # no QT: as a killed process
    d = UrgDriver(any_urg)
    try:
        t0 = time.monotonic()
        d.connect()
        d.start_streaming()
        scans = _scans(d, 3)
        took = time.monotonic() - t0
    finally:
        d.close()
        first.close()
    assert took < 2.0 + 3 * 0.1
    assert d.stats.checksum_errors == 0 and d.stats.bad_scans == 0
    assert all(s.ranges_m.shape == scans[0].ranges_m.shape for s in scans)


def test_steps_come_from_pp_not_a_constant() -> None:
    params = FakeUrgParams(amin=100, amax=600, afrt=350, ares=1440, dmax_mm=30000)
    scene = np.linspace(0.5, 3.0, params.steps)
    with FakeUrg(lambda: scene, params=params, scan_period_s=0.02) as f:
        d = UrgDriver(f.port)
        try:
            d.connect()
            d.start_streaming()
            (s, *_) = _scans(d, 1)
        finally:
            d.close()
    assert s.ranges_m.shape == (501,)
    np.testing.assert_allclose(s.ranges_m, np.round(scene * 1000) / 1000)
    assert s.angles_rad[0] == pytest.approx((100 - 350) * 2 * math.pi / 1440)


def test_error_codes_are_not_distances() -> None:
    vals = np.full(682, 1500, dtype=np.int64)
    vals[[0, 10, 20, 30]] = [0, 1, 18, 19]
    vals[40] = 20  # DMIN itself is a distance
    with FakeUrg(lambda: vals, scan_period_s=0.02) as f:
        d = UrgDriver(f.port)
        try:
            d.connect()
            d.start_streaming()
            (s, *_) = _scans(d, 1)
        finally:
            d.close()
    assert s.error_codes[[0, 10, 20, 30]].tolist() == [0, 1, 18, 19]
    assert np.isnan(s.ranges_m[[0, 10, 20, 30]]).all()
    assert s.ranges_m[40] == pytest.approx(0.020) and s.error_codes[40] == -1
    assert int(s.valid.sum()) == 678


def test_bad_checksum_drops_that_scan_only(fake: FakeUrg) -> None:
    d = UrgDriver(fake.port)
    try:
        d.connect()
        d.start_streaming()
        before = _scans(d, 3)
        fake.corrupt_next_scan()
        after = _scans(d, 4)
    finally:
        d.close()
    assert d.stats.checksum_errors == 1
    assert d.stats.garbage_replies == 0 and d.stats.bad_scans == 0
    # exactly one scan period is missing from the sensor's timestamps
    gaps = np.diff([s.timestamp_ms for s in [*before, *after]])
    assert sorted(gaps)[-1] >= 45 and sorted(gaps)[-2] < 40
    assert not np.isnan(after[0].ranges_m).all()


GARBAGE = {
    "random bytes": np.random.default_rng(4).integers(0, 256, 3000, dtype=np.uint8).tobytes()
    + b"\n\nMD00\n",
    "no line end": b"\x00\x01noise-without-a-line-end",
    "truncated scan": scip_scans.encode_scan_reply(b"MD0044072501000", "99", 9, np.full(682, 700))[:900],
}


@pytest.mark.parametrize("kind", sorted(GARBAGE))
def test_garbage_back_in_sync_within_1s(fake: FakeUrg, kind: str) -> None:
    d = UrgDriver(fake.port)
    try:
        d.connect()
        d.start_streaming()
        _scans(d, 2)
        garbage = GARBAGE[kind]
        t0 = time.monotonic()
        fake.inject(garbage)
        n0 = d.stats.scans

        def dropped() -> int:
            st = d.stats
            return st.garbage_replies + st.checksum_errors + st.bad_scans + st.skipped_replies

        while d.stats.scans == n0 or dropped() == 0:
            d.poll()
            assert time.monotonic() - t0 < 1.0, "not back in sync within 1 s"
        took = time.monotonic() - t0
        later = _scans(d, 3)
    finally:
        d.close()
    assert took < 1.0
    assert len(later) == 3 and all(s.ranges_m.shape == (682,) for s in later)


def test_device_gone_and_back_reconnects_within_2s(fake: FakeUrg) -> None:
    c = Collector()
    d = UrgDriver(fake.port)
    d.start(c.on_scan, c.on_state)
    try:
        c.wait_scan_after(0.0, 5.0)
        fake.disappear()
        c.wait_state("disconnected", 2.0)
        # the driver keeps trying while the device is gone, without crashing
        gone_scans = len(c.scans)
        c.wait_count("connect_failed", 3, 5.0)
        assert len(c.scans) == gone_scans
        t_back = time.monotonic()
        fake.reappear()
        t_scan = c.wait_scan_after(t_back, 2.0)
    finally:
        d.close()
    assert t_scan - t_back < 2.0
    assert d.stats.disconnects >= 1 and d.stats.connects >= 2


def test_close_leaves_the_sensor_quiet(fake: FakeUrg) -> None:
    c = Collector()
    d = UrgDriver(fake.port)
    d.start(c.on_scan, c.on_state)
    try:
        c.wait_scan_after(0.0, 5.0)
        assert fake.streaming and fake.laser_on
        fake.requests.clear()  # forget the QT of the connect
    finally:
        d.close()
    assert fake.wait_request(lambda r: r == b"QT", 2.0)
    assert not fake.streaming and not fake.laser_on
    assert not d.connected.is_set()


def test_stall_restarts_stream(fake: FakeUrg) -> None:
    c = Collector()
    d = UrgDriver(fake.port, UrgConfig(stall_timeout_s=0.3, command_timeout_s=0.3))
    d.start(c.on_scan, c.on_state)
    try:
        c.wait_scan_after(0.0, 5.0)
        fake.stall()
        c.wait_state("stalled", 2.0)
        t_back = time.monotonic()
        fake.resume()
        c.wait_scan_after(t_back, 2.0)
    finally:
        d.close()
    assert d.stats.stalls >= 1


def test_old_firmware_is_switched_to_scip2() -> None:
    with FakeUrg(old_firmware=True, scan_period_s=0.02) as f:
        d = UrgDriver(f.port)
        try:
            info = d.connect()
            d.start_streaming()
            _scans(d, 2)
        finally:
            d.close()
    assert info.legacy_switched
    assert b"SCIP2.0" in f.requests


def test_time_adjust_mode_is_left(fake: FakeUrg) -> None:
    fake.enter_time_mode()
    d = UrgDriver(fake.port)
    try:
        info = d.connect()
        d.start_streaming()
        _scans(d, 2)
    finally:
        d.close()
    assert info.left_time_mode and b"TM2" in fake.requests


def test_unknown_command_reply_is_a_clear_error(fake: FakeUrg) -> None:
    fake.reject("BM")
    d = UrgDriver(fake.port)
    try:
        with pytest.raises(UrgError, match="BM: undefined command"):
            d.connect()
        fake.reject("BM", on=False)
        d.connect()  # the same driver recovers once the sensor answers
        d.start_streaming()
        _scans(d, 1)
    finally:
        d.close()


def test_timestamp_wrap_keeps_time_monotonic() -> None:
    with FakeUrg(scan_period_s=0.02) as f:
        d = UrgDriver(f.port)
        try:
            d.connect()
            d.start_streaming()
            scans = _scans(d, 2)
            f.set_timestamp((1 << 24) - 100)  # wraps after 100 ms
            scans += _scans(d, 13)
        finally:
            d.close()
    raw = [s.timestamp_ms for s in scans]
    assert any(b < a for a, b in itertools.pairwise(raw)), "no wrap seen"
    t = [s.sensor_time_s for s in scans[2:]]  # after the jump to just before the wrap
    assert all(0 < b - a < 0.5 for a, b in itertools.pairwise(t))


def test_missing_port_is_a_clear_error() -> None:
    d = UrgDriver("/nonexistent/urg")
    with pytest.raises(UrgError, match="cannot open /nonexistent/urg"):
        d.connect()
    d.close()
    d.close()  # idempotent


def test_not_a_scip_device_times_out_cleanly() -> None:
    d = UrgDriver("loop://", UrgConfig(drain_quiet_s=0.05))
    try:
        # loop:// echoes our own request: no status line, so no reply to QT
        with pytest.raises((UrgError, ScipError)):
            d.connect()
    finally:
        d.close()


async def test_async_delivery_into_the_loop(fake: FakeUrg) -> None:
    a = AsyncUrg(UrgDriver(fake.port))
    a.start()
    try:
        s1 = await a.next_scan(5.0)
        s2 = await a.next_scan(5.0)
    finally:
        await a.async_close()
        await a.async_close()
    assert s2.seq > s1.seq and a.latest is not None
