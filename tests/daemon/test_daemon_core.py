"""The daemon's orchestration with in-test fakes: readiness, loop, watchdog, shutdown."""

from __future__ import annotations

import asyncio
import itertools
import math
import time
from pathlib import Path

import pytest

from manetd.daemon.core import Daemon, DaemonError
from manetd.daemon.sdnotify import Notifier
from manetd.daemon.status_query import async_query_status
from manetd.testing.daemon_harness import NotifyListener

from .daemon_fakes import make_config, make_fakes


async def test_ready_only_after_status_socket_serves(short_tmp: Path, notify: NotifyListener) -> None:
    cfg = make_config(short_tmp)
    f = make_fakes()
    seen_at_ready: list[bool] = []
    notifier = Notifier(notify.environ())
    orig_ready = notifier.ready

    def ready(status: str = "") -> bool:
        seen_at_ready.append(Path(cfg.status.socket).exists() and "link.open" in f.log)
        return orig_ready(status)

    notifier.ready = ready  # type: ignore[method-assign]
    d = Daemon(cfg, f.parts(), notifier)
    await d.start()
    try:
        await asyncio.to_thread(notify.wait_for, "READY")
        assert seen_at_ready == [True]
        # the wheels were stopped as soon as they opened, before anything else
        assert f.log[:2] == ["wheels.open", "wheels.stop"]
        await f.decider.wait_steps(3)
        st = await async_query_status(cfg.status.socket)
        assert st["node"] == "r1"
        assert st["role"] == "on_path"
        assert st["pose"] == {"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5}
        assert st["neighbours"] == ["base"]
        assert st["path"]["predecessor"] == "base" and st["path"]["successor"] == "agent"
        assert st["path"]["hop_to_agent"] == "base"
        assert st["rejected"] == {"bad_mac": 3}
        assert st["loop"]["ticks"] >= 3
        assert {"control", "wheels", "laser", "routes", "link"} <= set(st["tasks"])
    finally:
        await d.close()
    assert not Path(cfg.status.socket).exists()


async def test_loop_runs_on_deadlines_at_its_rate(short_tmp: Path) -> None:
    cfg = make_config(short_tmp, control={"rate_hz": 40.0})
    f = make_fakes()
    d = Daemon(cfg, f.parts())
    await d.start()
    try:
        await f.decider.wait_steps(40)
    finally:
        await d.close()
    assert d.ticker is not None
    t = f.decider.times
    period = 1.0 / 40.0
    t0 = d.ticker.origin_s
    st = d.ticker.stats.snapshot()  # stats survive close
    # tick k is due at t0 + k*P (k counts skipped deadlines too): never early, and
    # the schedule does not drift (a sleep(P)-after-work loop would slide later
    # and later: its median offset would exceed half a period within 40 ticks)
    slots = [math.floor((tk - t0) / period + 1e-9) for tk in t]
    offsets = [tk - t0 - k * period for tk, k in zip(t, slots, strict=True)]
    assert all(o >= -1e-6 for o in offsets)
    assert sorted(offsets)[len(offsets) // 2] < period / 2
    assert slots == sorted(set(slots))  # one tick per deadline at most
    assert st.ticks + st.skipped >= 40
    assert st.rate_hz == pytest.approx(40.0, rel=0.25)


async def test_fresh_laser_drives_stale_laser_stops(short_tmp: Path) -> None:
    cfg = make_config(short_tmp, control={"rate_hz": 50.0, "laser_stale_s": 0.2})
    f = make_fakes()
    loop = asyncio.get_running_loop()
    d = Daemon(cfg, f.parts())
    await d.start()
    try:
        f.laser.put(loop.time() + 100.0)  # "fresh" for the whole test
        await f.decider.wait_steps(2)
        assert f.wheels.wire[-1] != (0.0, 0.0)
        left, right = f.wheels.wire[-1]
        assert left > 0.0 or right > 0.0
        assert d.snapshot()["laser"] == "fresh"
        f.laser.put(loop.time() - 1.0)  # stale now
        await f.decider.wait_steps(2)
        assert f.wheels.wire[-1] == (0.0, 0.0)
        st = d.snapshot()
        assert st["laser"] == "stale" and st["driving"] == "stopped"
        f.laser.scan = None
        await f.decider.wait_steps(2)
        assert d.snapshot()["laser"] == "missing" and f.wheels.wire[-1] == (0.0, 0.0)
    finally:
        await d.close()


async def test_blind_creep_caps_the_point_speed(short_tmp: Path) -> None:
    cfg = make_config(short_tmp, control={"rate_hz": 50.0, "blind": "creep", "creep_speed_mps": 0.01})
    f = make_fakes()
    f.decider.vx_mps, f.decider.vy_mps = 0.2, 0.0
    d = Daemon(cfg, f.parts())
    await d.start()
    try:
        await f.decider.wait_steps(2)
    finally:
        await d.close()
    moving = [w for w in f.wheels.wire if w != (0.0, 0.0)]
    assert moving
    # heading 0.5 rad: the point moves at 0.01 m/s, so no wheel exceeds ~0.01 m/s
    # plus the turn's share (w * L/2 with w <= 0.01/b)
    limit = 0.01 + 0.01 / cfg.drive.lookahead_m * cfg.drive.axle_m / 2
    assert all(abs(v) <= limit + 1e-9 for w in moving for v in w)


async def test_close_stops_wheels_first_then_closes_and_is_idempotent(short_tmp: Path) -> None:
    cfg = make_config(short_tmp)
    f = make_fakes()
    d = Daemon(cfg, f.parts())
    await d.start()
    await f.decider.wait_steps(3)
    steps = len(f.decider.times)
    await asyncio.gather(d.close(), d.close())
    await d.close()
    assert f.wheels.wire[-1] == (0.0, 0.0)
    after_stop = f.log[f.log.index("wheels.stop", 2):]
    assert after_stop == ["wheels.stop", "link.close", "routes.close", "laser.close", "wheels.close"]
    assert all(p.closed == 1 for p in (f.wheels, f.laser, f.routes, f.link))
    assert len(f.decider.times) == steps  # no tick after the stop
    assert set(d.tasks) == {"control", "wheels", "laser", "routes", "link"}
    assert all(t.done() for t in d.tasks.values())


async def test_failed_start_closes_what_it_opened(short_tmp: Path) -> None:
    cfg = make_config(short_tmp)
    f = make_fakes()
    f.link.fail_open = OSError(98, "Address already in use")
    d = Daemon(cfg, f.parts())
    with pytest.raises(DaemonError, match="Address already in use"):
        await d.start()
    assert f.wheels.wire == [(0.0, 0.0), (0.0, 0.0)]
    assert "routes.close" in f.log and "wheels.close" in f.log and "link.close" not in f.log
    assert not Path(cfg.status.socket).exists()


async def test_blocked_loop_stops_watchdog_pings(short_tmp: Path, notify: NotifyListener) -> None:
    # watchdog 0.2 s -> a ping every 0.05 s from the 50 Hz loop
    cfg = make_config(short_tmp, control={"rate_hz": 50.0})
    f = make_fakes()
    f.decider.block_at, f.decider.block_s = 15, 0.6
    d = Daemon(cfg, f.parts(), Notifier(notify.environ(watchdog_usec=200_000)))
    await d.start()
    try:
        await f.decider.wait_steps(40)
    finally:
        await d.close()
    pings = notify.times("WATCHDOG")
    gaps = [b - a for a, b in itertools.pairwise(pings)]
    assert len(pings) >= 8
    # exactly one long silence (the blocked tick), pings before and after it
    long_gaps = [g for g in gaps if g > 0.5]
    assert len(long_gaps) == 1 and long_gaps[0] >= 0.55
    i = gaps.index(long_gaps[0])
    assert i >= 2 and len(gaps) - i >= 3
    assert d.ticker is not None and d.ticker.stats.overruns >= 1


async def test_failing_ticks_send_no_watchdog_and_hold_the_wheels(
        short_tmp: Path, notify: NotifyListener) -> None:
    cfg = make_config(short_tmp, control={"rate_hz": 50.0})
    f = make_fakes()
    f.decider.raise_from = 10
    d = Daemon(cfg, f.parts(), Notifier(notify.environ(watchdog_usec=200_000)))
    await d.start()
    try:
        await f.decider.wait_steps(9)
        t_fail = time.monotonic()
        await f.decider.wait_steps(15)
        st = d.snapshot()
    finally:
        await d.close()
    pings = notify.times("WATCHDOG")
    assert pings and all(p < t_fail + 0.05 for p in pings)
    assert st["healthy"] is False and st["errors"]["tick"] >= 10
    assert f.wheels.wire[-1] == (0.0, 0.0)


async def test_hung_wheel_command_is_unhealthy(short_tmp: Path, notify: NotifyListener) -> None:
    cfg = make_config(short_tmp, control={"rate_hz": 50.0})
    f = make_fakes()
    d = Daemon(cfg, f.parts(), Notifier(notify.environ(watchdog_usec=200_000)))
    await d.start()
    try:
        await f.decider.wait_steps(5)
        f.wheels.hang = True
        await f.decider.wait_steps(2)
        t_hang = time.monotonic()
        await f.decider.wait_steps(8)
        st = d.snapshot()
    finally:
        await d.close()
    assert st["healthy"] is False and st["errors"]["tick"] >= 5
    assert not [p for p in notify.times("WATCHDOG") if p > t_hang + 0.01]
    assert f.wheels.wire[-1] == (0.0, 0.0)


async def test_outbox_goes_to_the_link_and_inbox_is_drained(short_tmp: Path) -> None:
    from manetd.mission.messages import HelpRelease

    from .daemon_fakes import FakeDecision, FakeOutgoing

    cfg = make_config(short_tmp)
    f = make_fakes()
    msg = HelpRelease("r1", 7, "r2")

    def step(*args: object) -> FakeDecision:
        f.decider.times.append(0.0)
        f.decider.inboxes.append(len(args[1].inbox))  # type: ignore[attr-defined]
        if len(f.decider.times) >= f.decider.want:
            f.decider.reached.set()
        return FakeDecision(0.0, 0.0, (FakeOutgoing("r2", msg), FakeOutgoing(None, msg)))

    f.decider.step = step  # type: ignore[method-assign]
    f.link.inbox = [msg, msg]
    d = Daemon(cfg, f.parts())
    await d.start()
    try:
        await f.decider.wait_steps(3)
    finally:
        await d.close()
    assert f.decider.inboxes[0] == 2 and f.decider.inboxes[1:] == [0] * (len(f.decider.inboxes) - 1)
    assert f.link.sent[:2] == [("r2", msg), (None, msg)]
