"""The daemon's link figures: LinkReader against a fake babeld local interface (Unix
socket, the captured 1.12.1 greeting and dump) and a fake olsrd jsoninfo (TCP); an
absent, slow, garbage-speaking or dying daemon is counted and gives an empty view
after stale_s, never blocking; the control tick hands the view to the Brain."""

from __future__ import annotations

import asyncio
import contextlib
import gc
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path

import pytest

from manetd.daemon.core import Daemon
from manetd.daemon.wiring import brain as make_brain
from manetd.daemon.wiring import link_figures
from manetd.mission.linkquality import LinkObservation
from manetd.net.linkreader import LinkReader, split_endpoint
from manetd.net.routes import roster_by_address

from .daemon_fakes import make_config, make_fakes

FIXTURES = Path(__file__).parent.parent / "net" / "linkviews"
BABEL_TEAM = roster_by_address({"a": "10.99.0.1", "b": "10.99.0.2"})
OLSR_TEAM = roster_by_address({"base": "10.88.0.1", "r1": "10.88.0.2", "r2": "10.88.0.3", "r3": "10.88.0.4"})
B_LOSSY = LinkObservation(rxcost=256, txcost=279, cost=279)


class FakeBabeld:
    """babeld's local interface on a Unix socket: the greeting, then per ``dump`` the
    answer ``dump_text()`` gives (``stall``: answer nothing)."""

    def __init__(self, path: Path) -> None:
        text = (FIXTURES / "babeld-1.12.1-a-lossy.dump").read_text()
        self.greeting, self.dump = text.split("ok\n", 1)[0] + "ok\n", text.split("ok\n", 1)[1]
        self.path = path
        self.stall = False
        self.connections = 0
        self.dumps = 0
        self.server: asyncio.Server | None = None
        self.writers: list[asyncio.StreamWriter] = []

    async def start(self) -> None:
        self.server = await asyncio.start_unix_server(self._serve, str(self.path))

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.connections += 1
        self.writers.append(writer)
        writer.write(self.greeting.encode())
        with contextlib.suppress(ConnectionError):
            while line := await reader.readline():
                if line == b"dump\n" and not self.stall:
                    self.dumps += 1
                    writer.write(self.dump.encode())
                    await writer.drain()

    async def stop(self) -> None:
        assert self.server is not None
        self.server.close()
        for w in self.writers:
            w.close()
        await self.server.wait_closed()
        self.writers.clear()


@pytest.fixture
async def babeld(short_tmp: Path) -> AsyncIterator[FakeBabeld]:
    fake = FakeBabeld(short_tmp / "babeld.sock")
    await fake.start()
    yield fake
    with contextlib.suppress(Exception):
        await fake.stop()


def reader_for(babeld: FakeBabeld, **kw: float) -> LinkReader:
    return LinkReader("babeld", BABEL_TEAM, endpoint=str(babeld.path), **{"timeout_s": 0.3, **kw})


async def test_babeld_dump_per_poll_on_one_connection(babeld: FakeBabeld) -> None:
    r = reader_for(babeld)
    for k in range(3):
        await r.poll(float(k))
    assert r.view() == {"b": B_LOSSY}
    assert babeld.connections == 1 and babeld.dumps == 3 and not r.errors
    await r.close()


async def test_absent_daemon_is_an_empty_view_with_the_failures_counted(short_tmp: Path) -> None:
    r = LinkReader("babeld", BABEL_TEAM, endpoint=str(short_tmp / "nobody.sock"))
    await r.poll(0.0)
    assert r.view() == {} and r.errors == {"daemon_unreachable": 1}
    r2 = LinkReader("olsrd", OLSR_TEAM, endpoint="127.0.0.1:1")  # nothing listens on port 1
    await r2.poll(0.0)
    assert r2.view() == {} and r2.errors == {"daemon_unreachable": 1}


async def test_a_daemon_that_stalls_or_dies_keeps_the_view_until_stale_then_empties_it(
        babeld: FakeBabeld) -> None:
    r = reader_for(babeld, stale_s=2.5)
    await r.poll(0.0)
    babeld.stall = True
    t0 = time.monotonic()
    await r.poll(1.0)
    assert time.monotonic() - t0 < 0.3 + 0.5  # bounded by the timeout (slack for busy cores)
    assert r.errors == {"daemon_timeout": 1} and r.view() == {"b": B_LOSSY}  # 1 s old: kept
    babeld.stall = False
    await babeld.stop()
    await r.poll(2.0)
    await r.poll(3.0)  # 3 s after the last good poll, more than stale_s
    assert r.view() == {} and r.errors["daemon_unreachable"] == 2
    await babeld.start()  # back: a new connection
    await r.poll(4.0)
    assert r.view() == {"b": B_LOSSY} and babeld.connections == 2
    await r.close()


async def test_garbage_is_a_counted_bad_answer(babeld: FakeBabeld) -> None:
    babeld.dump = ("add neighbour 1 address fe80::1 if x reach ffff\n" * 3
                   + "HTTP/1.1\n" + "x" * 5000 + "\nok\n")
    r = reader_for(babeld)
    await r.poll(0.0)
    assert r.view() == {} and r.skipped == {"bad_line": 3} and not r.errors  # bad lines, a usable answer
    babeld.dump = "\x00" * 100 + "\n" + "z" * (1 << 20) + "\nok\n"  # longer than any answer read
    await r.poll(10.0)
    assert r.view() == {} and sum(r.errors.values()) == 1
    await r.close()


async def test_olsrd_jsoninfo_over_tcp() -> None:
    answer = (FIXTURES / "olsrd-jsoninfo-links.http").read_bytes()
    requests: list[bytes] = []

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        requests.append(await reader.readuntil(b"\r\n\r\n"))
        writer.write(answer)
        await writer.drain()
        writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    try:
        r = LinkReader("olsrd", OLSR_TEAM, endpoint=f"127.0.0.1:{port}")
        await r.poll(0.0)
        assert requests == [b"GET /links HTTP/1.0\r\n\r\n"]
        assert r.view()["r2"] == LinkObservation(lq=0.443137, nlq=0.372549, etx=6.058)
        assert set(r.view()) == {"base", "r2", "r3"} and r.skipped == {"unknown_address": 1}
    finally:
        server.close()
        await server.wait_closed()


async def test_an_interface_that_is_not_wireless_turns_the_radio_off() -> None:
    r = LinkReader("none", BABEL_TEAM, interface="lo", timeout_s=10.0)  # a worker thread: busy cores
    await r.poll(0.0)
    assert r.signal.startswith("not wireless") and r.view() == {}
    await r.poll(1.0)
    assert r.polls == 2 and not r.errors
    await r.close()
    r2 = LinkReader("none", BABEL_TEAM, interface="no-such-if0", timeout_s=10.0)
    await r2.poll(0.0)
    assert r2.signal.startswith("not wireless")
    await r2.close()


async def test_a_radio_read_that_outlives_its_timeout_reports_no_lost_exception() -> None:
    # the nl80211 read runs in a thread; a poll that timed out leaves it behind and the
    # next one replaces it: its LookupError must not end as "exception never retrieved"
    loop = asyncio.get_running_loop()
    reported: list[dict[str, object]] = []
    loop.set_exception_handler(lambda _loop, ctx: reported.append(ctx))
    try:
        r = LinkReader("none", BABEL_TEAM, interface="no-such-if0", timeout_s=1e-9)
        await r.poll(0.0)
        job = r._radio_job
        assert job is not None
        while not job.done():
            await asyncio.sleep(0.01)
        r.timeout_s = 10.0
        await r.poll(1.0)  # a new read: the old job is dropped
        assert r.signal.startswith("not wireless")
        del job
        gc.collect()
        await asyncio.sleep(0)
        assert not [c for c in reported if "never retrieved" in str(c.get("message"))]
        await r.close()
    finally:
        loop.set_exception_handler(None)


def test_endpoints_and_wiring_from_the_configuration(short_tmp: Path) -> None:
    assert split_endpoint("[::1]:33123") == ("::1", 33123) and split_endpoint("/run/b.sock") == "/run/b.sock"
    for bad in ("localhost", ":80", "h:0", "h:99999", "h:x"):
        with pytest.raises(ValueError):
            split_endpoint(bad)
    by = roster_by_address({"base": "127.0.0.1", "agent": "127.0.0.2", "r1": "127.0.0.3"})
    cfg = make_config(short_tmp, mesh={"routing": {"source": "netlink", "daemon": "babeld", "protocol": 42},
                                       "link_quality": {"babeld_local": "/run/babel.sock", "signal": False}})
    r = link_figures(cfg, by)
    assert r is not None and r.source == "babeld" and r.signal == "off"
    none = make_config(short_tmp, mesh={"link_quality": {"source": "none", "signal": False}})
    assert link_figures(none, by) is None


async def test_the_tick_hands_the_view_to_the_brain(short_tmp: Path, babeld: FakeBabeld) -> None:
    cfg = make_config(short_tmp)
    f = make_fakes()
    reader = LinkReader("babeld", roster_by_address({"r1": "10.99.0.1", "base": "10.99.0.2"}),
                        endpoint=str(babeld.path), poll_s=0.05)
    parts = f.parts()
    parts.links = reader
    d = Daemon(cfg, parts)
    await d.start()
    try:
        await f.decider.wait_steps(200)
        await until(lambda: bool(f.decider.link_obs[-1]))
        assert f.decider.link_obs[-1] == {"base": B_LOSSY}
        assert "links" in d.tasks and d.snapshot()["parts"]["links"]["links"] == 1
    finally:
        await d.close()
    brain = make_brain(cfg)
    from manetd.geometry import Pose
    from manetd.mission.brain import BrainInputs
    from manetd.mission.routeview import RouteView

    brain.step(0.0, BrainInputs(Pose(0.0, 0.0, 0.0), RouteView({"base": "base"}), (), (), {"base": B_LOSSY}))
    assert brain.link_obs == {"base": B_LOSSY}
    assert brain.snapshot()["link_obs"] == {"base": B_LOSSY.as_dict()}


async def until(cond: Callable[[], bool], timeout_s: float = 5.0) -> None:
    t_end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < t_end, "condition not met in time"
        await asyncio.sleep(0.02)


def test_a_bad_endpoint_or_period_is_a_config_error_naming_the_key(short_tmp: Path) -> None:
    from manetd.yamlconf import ConfigError

    for lq, key in [({"babeld_local": "localhost"}, "mesh.link_quality.babeld_local"),
                    ({"olsrd_jsoninfo": "h:0"}, "mesh.link_quality.olsrd_jsoninfo"),
                    ({"poll_interval_s": 0}, "mesh.link_quality.poll_interval_s"),
                    ({"timeout_s": 1e9}, "mesh.link_quality.timeout_s"),
                    ({"source": "olsrd"}, "mesh.link_quality.source")]:
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            make_config(short_tmp, mesh={"link_quality": lq})
