"""Health and the status's device figures: the wheels are healthy while every command
given reaches them in time (not measured from ``open``: a daemon whose other parts
were slow to open said UNHEALTHY at its first tick, 0.16 s after READY=1), and the
status gives the battery, the scan rate and the serial links' counters."""

from __future__ import annotations

import asyncio
import time

from manetd.daemon.devices import KheperaWheels, UrgLaser
from manetd.daemon.status_cli import render
from manetd.geometry import Pose
from manetd.hw.fake_khepera import FakeKhepera
from manetd.hw.fake_urg import FakeUrg
from manetd.hw.khepera_config import KheperaConfig
from manetd.hw.urg_config import UrgConfig


async def test_wheels_opened_long_before_the_first_command_are_healthy_until_it_waits() -> None:
    with FakeKhepera(battery=(7400, -250, -240, 1100, 285, 80)) as fake:
        w = KheperaWheels(fake.port, KheperaConfig(), Pose(0.0, 0.0, 0.0), stale_s=0.25)
        await w.open()
        try:
            await asyncio.sleep(0.6)  # the other parts open (recording, routes, ...)
            await w.command(0.05, 0.05)  # the first tick
            first_tick = w.healthy()
            for _ in range(10):  # ticks at 20 Hz
                await asyncio.sleep(0.05)
                await w.command(0.05, 0.05)
            driving = w.healthy()
            snap = w.snapshot()
            fake.stall()  # the serial link stops answering
            t_stall = time.monotonic()
            while w.healthy() and time.monotonic() < t_stall + 3.0:
                await asyncio.sleep(0.05)
                await w.command(0.05, 0.05)
            noticed_s = time.monotonic() - t_stall
            fake.resume()
        finally:
            await w.close()
    assert first_tick and driving
    assert 0.2 <= noticed_s < 1.0  # stale_s plus one exchange's timeout at most
    assert snap["battery"]["voltage_v"] == 7.4 and snap["battery"]["percent"] == 80.0
    assert snap["battery_failures"] == 0 and snap["commands"] >= 5


async def test_status_shows_battery_scan_rate_and_serial_counters() -> None:
    with FakeKhepera() as kfake, FakeUrg(scan_period_s=0.05) as ufake:
        w = KheperaWheels(kfake.port, KheperaConfig(), Pose(0.0, 0.0, 0.0))
        laser = UrgLaser(ufake.port, UrgConfig())
        await w.open()
        await laser.open()
        try:
            await w.command(0.0, 0.0)
            await asyncio.sleep(2.0)
            parts = {"wheels": dict(w.snapshot()), "laser": dict(laser.snapshot())}
            ufake.stall()
            await asyncio.sleep(1.5)
            stalled_hz = laser.scan_rate_hz()
        finally:
            await laser.close()
            await w.close()
    assert 15.0 <= parts["laser"]["scan_rate_hz"] <= 25.0  # the fake scans at 20 Hz
    assert stalled_hz == 0.0
    text = render({"node": "r1", "parts": parts})
    assert "battery 7.40 V 80 %" in text
    assert f"commands {parts['wheels']['commands']}, timeouts 0" in text
    assert f"{parts['laser']['scan_rate_hz']:.1f} scans/s" in text
    assert f"scans {parts['laser']['scans']}, checksum errors 0" in text
