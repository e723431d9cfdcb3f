"""The status socket of a running daemon cannot be monopolised, and a flood of
connections does not delay its control tick.

Attackers and genuine pollers run in their own processes (``status_attack.py``),
as they would on a robot; the daemon runs here with fake parts at 20 Hz. Bounds
are generous and comparative, so that the tests hold with both cores busy.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from manetd.daemon.core import Daemon
from manetd.daemon.ticker import LoopStats

from .daemon_fakes import make_config, make_fakes

ATTACK = Path(__file__).with_name("status_attack.py")
RATE_HZ = 20.0
WINDOW = 40  # ticks the period error statistics cover: 2 s at 20 Hz


@asynccontextmanager
async def _client(*args: str) -> AsyncIterator[asyncio.subprocess.Process]:
    """``status_attack.py ARGS`` started and ready (its first line); killed at the end."""
    proc = await asyncio.create_subprocess_exec(sys.executable, str(ATTACK), *args,
                                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), 30.0)
        assert line == b"ready\n", (line, await proc.stderr.read() if proc.stderr else b"")
        yield proc
    finally:
        if proc.returncode is None:
            proc.kill()
        await proc.wait()


async def _result(proc: asyncio.subprocess.Process) -> Any:
    assert proc.stdout is not None
    out = await asyncio.wait_for(proc.stdout.read(), 120.0)
    await proc.wait()
    return json.loads(out)


async def _stats_after(d: Daemon, seconds: float) -> LoopStats:
    await asyncio.sleep(seconds)
    assert d.ticker is not None
    return d.ticker.stats.snapshot()


async def test_silent_clients_that_reconnect_do_not_starve_genuine_polls(short_tmp: Path) -> None:
    cfg = make_config(short_tmp, control={"rate_hz": RATE_HZ},
                      status={"request_timeout_s": 1.0, "max_clients": 8})
    d = Daemon(cfg, make_fakes().parts())
    await d.start()
    try:
        async with _client("silent", cfg.status.socket, "16", "12") as silent:
            await asyncio.sleep(0.5)  # every slot taken by a silent client
            async with _client("poll", cfg.status.socket, "40", "0.05", "0.2") as poller:
                polls = await _result(poller)
            silent.kill()
        rejected = dict(d.status_server.rejected)
    finally:
        await d.close()
    # today: 0 of 40 (every slot held by a silent client for its 1 s request timeout)
    assert polls["answered"] >= 30, polls
    assert rejected.get("silent_dropped", 0) >= 8, rejected


async def test_a_connect_close_flood_does_not_delay_the_tick(short_tmp: Path) -> None:
    """The reference is the same two flooding processes aimed at a path nobody serves:
    the same CPU taken from the daemon, none of the server's work. With the flood
    on the status socket the tick must be no later than that (x2, or 10 ms)."""
    cfg = make_config(short_tmp, control={"rate_hz": RATE_HZ, "stats_window": WINDOW})
    d = Daemon(cfg, make_fakes().parts())
    await d.start()
    nobody = str(short_tmp / "nobody.sock")
    try:
        async with _client("flood", nobody, "4"), _client("flood", nobody, "4"):
            reference = await _stats_after(d, 2.5)
        async with _client("flood", cfg.status.socket, "6") as flood, \
                _client("flood", cfg.status.socket, "6"):
            await asyncio.sleep(0.5)
            async with _client("poll", cfg.status.socket, "20", "0.05", "0.5") as poller:
                loaded = await _stats_after(d, 2.5)
                polls = await _result(poller)
            flood.kill()
        served, rejected = d.status_server.served, dict(d.status_server.rejected)
    finally:
        await d.close()
    period = 1.0 / RATE_HZ
    # today: p99 300 ms and a quarter of the ticks skipped (reference ~20 ms, none skipped)
    assert loaded.period_error_p99_s <= max(2.0 * reference.period_error_p99_s, 0.2 * period), (
        reference, loaded)
    assert rejected.get("empty_request", 0) >= 100, rejected  # the flood did reach the server
    assert polls["answered"] >= 10, polls  # genuine polls get through the flood
    assert served >= polls["answered"]
