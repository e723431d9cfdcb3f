"""Beacon freshness across restarts, clocks and hostile counters, through the daemon's own
wiring (:func:`manetd.daemon.wiring.build_parts`) and real UDP on loopback.

- a node restarted with any clock (1 s behind, 1970, back from years ahead) is accepted
  by its neighbour within 2 s, and accepts it;
- a restarted receiver never accepts a recorded beacon, whether its sender is still
  beaconing or silent;
- no single validly signed datagram (a counter at 2^64-1, or far ahead of the
  sender's) locks a sender out: its next beacons are accepted within 2 s.
"""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path
from typing import Any

import msgpack
import pytest
import yaml

from manetd.daemon.config import load_config
from manetd.daemon.parts import Parts
from manetd.daemon.wiring import build_parts
from manetd.keys import MAC_BYTES
from manetd.mission.messages import Beacon, Message
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.net.beacons import sign_body
from manetd.testing.daemon_harness import free_udp_port

ADDRS = {"base": "127.0.0.30", "r1": "127.0.0.31", "r2": "127.0.0.32", "agent": "127.0.0.33"}
PERIOD_S = 0.1
ACCEPT_WITHIN_S = 2.0
RECORDED_X = 5000.0  # x_m of every recorded (replayed) beacon


class Node:
    """One node's message link as ``manetd run`` builds it, beaconing to its peer."""

    def __init__(self, tmp: Path, node: str, peer: str, port: int) -> None:
        key = tmp / "team.key"
        if not key.exists():
            key.write_text(bytes(range(1, 33)).hex() + "\n")
            key.chmod(0o640)
        cfg = {
            "node": {"id": node, "kind": "robot"},
            "team": {"base": "base", "agent": "agent", "roster": ADDRS},
            "mesh": {"interface": "lo", "routing": {"source": "static", "static_routes": {peer: peer}},
                     "link_quality": {"source": "none", "signal": False}},
            "beacons": {"port": port, "key_file": str(key)},
            "hardware": {"laser": {"backend": "none"},
                         "base": {"backend": "khepera3", "url": "/dev/null", "state_file": ""}},
            "status": {"socket": str(tmp / f"{node}.sock")},
        }
        self.path = tmp / f"{node}.yaml"
        self.path.write_text(yaml.safe_dump(cfg))
        self.node, self.peer = node, peer
        self.routes = RouteView({peer: peer})
        self.parts: Parts | None = None
        self.got: list[tuple[float, Message]] = []
        self.sent_x = 0.0

    async def start(self, wall_clock_s: float | None = None) -> None:
        """Build and open the link; ``wall_clock_s``: what ``time.time()`` reads meanwhile."""
        real = time.time
        if wall_clock_s is not None:
            time.time = lambda: wall_clock_s  # type: ignore[assignment]
        try:
            self.parts = build_parts(load_config(self.path))
        finally:
            time.time = real  # type: ignore[assignment]
        await self.parts.link.open()

    async def stop(self) -> None:
        if self.parts is not None:
            await self.parts.link.close()
            self.parts = None

    def beacon(self, x: float, on_path: bool = False) -> Beacon:
        return Beacon(self.node, time.time(), x, 1.0, 0.0, 0.0, 0.0,
                      Role.ON_PATH if on_path else Role.OFF_PATH, on_path, None, None, None, None)

    def step(self, now: float, x: float) -> None:
        """Send one beacon (x_m = ``x``) and take what arrived."""
        assert self.parts is not None
        self.parts.link.send(None, self.beacon(x), self.routes)
        self.sent_x = x
        self.got += [(now, m) for m in self.parts.link.drain()]

    def heard(self, since: float, pred: Callable[[Beacon], bool] = lambda b: True) -> float | None:
        """When the first beacon from the peer matching ``pred`` arrived after ``since``."""
        return next((t for t, m in self.got if t >= since and isinstance(m, Beacon)
                     and m.sender == self.peer and pred(m)), None)

    def rejected(self) -> dict[str, int]:
        assert self.parts is not None
        return dict(self.parts.link.rejected())

    def rejected_total(self) -> int:
        return sum(self.rejected().values())


@pytest.fixture
def port() -> int:
    return free_udp_port(ADDRS["r1"])


@pytest.fixture
async def pair(tmp_path: Path, port: int) -> AsyncIterator[tuple[Node, Node]]:
    r1, r2 = Node(tmp_path, "r1", "r2", port), Node(tmp_path, "r2", "r1", port)
    try:
        yield r1, r2
    finally:
        await r1.stop()
        await r2.stop()


@pytest.fixture
def spoofer() -> Iterator[socket.socket]:
    """A socket with r1's address (another port): replays and forgeries claim to be r1."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((ADDRS["r1"], 0))
    try:
        yield s
    finally:
        s.close()


async def pump(nodes: list[Node], seconds: float, before_each: Callable[[], None] | None = None,
               until: Callable[[], bool] | None = None) -> None:
    """Every live node beacons each period for ``seconds`` (x_m: a running count), or
    until ``until()`` holds: a condition that, once true, stays true (what the test
    asserts of the whole window is then already settled)."""
    loop = asyncio.get_running_loop()
    end = loop.time() + seconds
    k = 0
    while loop.time() < end:
        if before_each is not None:
            before_each()
        for n in nodes:
            if n.parts is not None:
                n.step(loop.time(), float(k))
        k += 1
        if until is not None and until():
            return
        await asyncio.sleep(PERIOD_S)


CLOCKS = {
    "1 s behind": (1_765_000_000.0, 1_764_999_999.0),
    "no RTC: 1970": (1_765_000_000.0, 12.5),
    "back from years ahead": (2_100_000_000.0, 1_765_000_000.0),
}


@pytest.mark.parametrize("clocks", CLOCKS.values(), ids=CLOCKS.keys())
async def test_a_node_restarted_with_any_clock_is_accepted_within_2_s(
        pair: tuple[Node, Node], clocks: tuple[float, float]) -> None:
    r1, r2 = pair
    first, restart = clocks
    loop = asyncio.get_running_loop()
    await r1.start(first)
    await r2.start()
    t = loop.time()
    await pump([r1, r2], 1.0)
    assert r2.heard(t) is not None and r1.heard(t) is not None  # both up and talking
    await r1.stop()
    await pump([r2], 0.3)
    r1.got.clear()
    await r1.start(restart)
    t_restart = loop.time()

    def late_from_r1() -> list[Message]:
        """r1's beacons r2 took from 0.3 s after it first accepted the restarted r1."""
        in_r2 = r2.heard(t_restart)
        return [] if in_r2 is None else [m for t, m in r2.got if t >= in_r2 + 0.3
                                         and isinstance(m, Beacon) and m.sender == "r1"]

    # the window ends early once both accepted each other and r2 took 10 later beacons
    await pump([r1, r2], ACCEPT_WITHIN_S + 0.5,
               until=lambda: r1.heard(t_restart) is not None and len(late_from_r1()) >= 10)
    in_r2, in_r1 = r2.heard(t_restart), r1.heard(t_restart)
    assert in_r2 is not None and in_r2 - t_restart <= ACCEPT_WITHIN_S, \
        f"r2 did not accept the restarted r1 within {ACCEPT_WITHIN_S} s: {r2.rejected()}"
    assert in_r1 is not None and in_r1 - t_restart <= ACCEPT_WITHIN_S, \
        f"the restarted r1 did not accept r2 within {ACCEPT_WITHIN_S} s: {r1.rejected()}"
    # and it stays accepted: every later beacon of the restarted r1 reaches r2
    assert len(late_from_r1()) >= 10


def _record(r1: Node, n: int) -> list[bytes]:
    """``n`` signed beacons of r1 (on the path, at a position it no longer holds)."""
    assert r1.parts is not None
    codec: Any = r1.parts.link.codec
    return [codec.encode(r1.beacon(RECORDED_X + i, on_path=True)) for i in range(n)]


@pytest.mark.parametrize("sender_alive", [True, False], ids=["sender beaconing", "sender silent"])
async def test_a_restarted_receiver_never_accepts_a_recorded_beacon(
        pair: tuple[Node, Node], spoofer: socket.socket, port: int, sender_alive: bool) -> None:
    r1, r2 = pair
    loop = asyncio.get_running_loop()
    await r1.start()
    await r2.start()
    recorded = _record(r1, 50)
    for d in recorded[:25]:  # r2 heard some of them live
        spoofer.sendto(d, (ADDRS["r2"], port))
    await pump([r1, r2], 0.5)
    await r2.stop()
    if not sender_alive:
        await r1.stop()
    r2.got.clear()
    await r2.start()
    t = loop.time()
    replays = recorded * 3
    replay = iter(replays)
    sent: list[bytes] = []

    def replay_some() -> None:
        for d in [next(replay, None) for _ in range(5)]:
            if d is not None:
                spoofer.sendto(d, (ADDRS["r2"], port))
                sent.append(d)

    # 5 replays a period, every one sent (30 periods: 3 s on an idle machine, longer
    # when the cores are busy) and taken by r2, which heard r1 again if it beacons
    await pump([r1, r2], 15.0, before_each=replay_some,
               until=lambda: len(sent) == len(replays) and r2.rejected_total() >= len(replays)
               and (not sender_alive or r2.heard(t) is not None))
    stale = [m for _, m in r2.got if isinstance(m, Beacon) and m.x_m >= RECORDED_X]
    assert stale == [], f"{len(stale)} recorded beacons accepted after the restart"
    assert r2.rejected_total() >= len(replays) == 150
    if sender_alive:  # the genuine sender is not locked out by the replays
        heard = r2.heard(t)
        assert heard is not None and heard - t <= ACCEPT_WITHIN_S


def _with_counter(datagram: bytes, counter: Callable[[int], int], key: bytes) -> bytes:
    body = list(msgpack.unpackb(datagram[:-MAC_BYTES]))
    body[2] = counter(body[2])
    body[4] = 777.0  # time_s: marks the forged one
    return sign_body(key, msgpack.packb(body))


HOSTILE_COUNTERS = {
    "2^64-1": lambda c: 2**64 - 1,
    "5 s ahead": lambda c: c + 5000,  # counts are ms of the sender's clock
    "+2^31": lambda c: c + 2**31,
    "+2^40": lambda c: c + 2**40,
}


@pytest.mark.parametrize("counter", HOSTILE_COUNTERS.values(), ids=HOSTILE_COUNTERS.keys())
async def test_no_single_signed_datagram_locks_a_sender_out(
        pair: tuple[Node, Node], spoofer: socket.socket, port: int, tmp_path: Path,
        counter: Callable[[int], int]) -> None:
    r1, r2 = pair
    loop = asyncio.get_running_loop()
    await r1.start()
    await r2.start()
    await pump([r1, r2], 0.5)
    assert r2.heard(0.0) is not None
    key = bytes.fromhex((tmp_path / "team.key").read_text())
    (template,) = _record(r1, 1)
    forged = _with_counter(template, counter, key)
    before = r2.rejected_total()
    spoofer.sendto(forged, (ADDRS["r2"], port))
    await asyncio.sleep(0.05)
    t = loop.time()
    # the window ends early once the forged datagram was refused (counted: it can no
    # longer be adopted) and r1 was heard again
    await pump([r1, r2], ACCEPT_WITHIN_S + 0.5,
               until=lambda: r2.rejected_total() > before and r2.heard(t) is not None)
    assert not any(isinstance(m, Beacon) and m.time_s == 777.0 for _, m in r2.got), \
        "a counter beyond the sender's was adopted"
    assert r2.rejected_total() > before  # refused, and counted
    heard = r2.heard(t)
    assert heard is not None and heard - t <= ACCEPT_WITHIN_S, \
        f"r1 locked out by one datagram: {r2.rejected()}"
