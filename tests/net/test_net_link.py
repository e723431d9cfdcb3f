"""UdpLink: beacons to every one-hop neighbour, directed messages to one node, bounded inbox."""

from __future__ import annotations

import asyncio

from manetd.mission.messages import Beacon, Message, PathMsg
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.net.beacons import BeaconCodec
from manetd.net.beacons_verify import BeaconVerifier
from manetd.net.link import UdpLink

KEY = b"t" * 32
ADDRS = {"r1": "127.0.0.1", "r2": "127.0.0.2", "r3": "127.0.0.3"}


def beacon(sender: str, x: float = 0.0) -> Beacon:
    return Beacon(sender, 1.0, x, 0.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, None, None)


async def links(port: int = 0, inbox_max: int = 256) -> dict[str, UdpLink]:
    out: dict[str, UdpLink] = {}
    for node, addr in ADDRS.items():
        verifier = BeaconVerifier(KEY, list(ADDRS), self_id=node)
        link = UdpLink(BeaconCodec(KEY, node), verifier,
                       {**ADDRS, "ghost": "127.0.0.9"} if node == "r1" else ADDRS, port, (addr, port),
                       inbox_max=inbox_max)
        await link.open()
        port = link.local_address[1]  # the first link picks a free port; the others use it too
        out[node] = link
    for link in out.values():
        link.port = port
    await introduce(out)
    return out


async def introduce(ls: dict[str, UdpLink]) -> None:
    """Beacon until every link proved itself to every other (each first beacon is refused:
    its session is new), then forget the introductions."""
    everyone = RouteView({n: n for n in ls})
    for _ in range(100):
        if all(link.verifier.freshness["synced"] >= len(ls) - 1 for link in ls.values()):
            break
        for node, link in ls.items():
            link.send(None, beacon(node), everyone)
        await asyncio.sleep(0.02)
    else:
        raise AssertionError(f"links never in step: {[dict(x.verifier.freshness) for x in ls.values()]}")
    await asyncio.sleep(0.05)
    for link in ls.values():
        link.drain()
        link.verifier.rejected.clear()
        link.verifier.accepted = 0


async def inbox(link: UdpLink, n: int) -> list[Message]:
    got: list[Message] = []
    assert link.arrived is not None
    while len(got) < n:
        await asyncio.wait_for(link.arrived.wait(), 5.0)
        link.arrived.clear()
        got += link.drain()
    return got


async def test_broadcast_to_neighbours_and_directed_messages() -> None:
    ls = await links()
    try:
        routes = RouteView({"r2": "r2", "r3": "r3", "agent": "r2", "ghost": "ghost"})
        sent = ls["r1"].snapshot()["sent"]
        ls["r1"].send(None, beacon("r1"), routes)           # to r2, r3 and the unroutable ghost
        assert await inbox(ls["r2"], 1) == [beacon("r1")]
        assert await inbox(ls["r3"], 1) == [beacon("r1")]
        path = PathMsg("r1", "agent", 4, 2.0, ("agent", "r1"))
        ls["r1"].send("r3", path, routes)
        ls["r1"].send("agent", path, routes)                # no address: dropped, counted
        assert await inbox(ls["r3"], 1) == [path]
        assert ls["r2"].drain() == []
        snap = ls["r1"].snapshot()
        assert snap["sent"] - sent == 4 and snap["dropped"] == {"no_address": 1}  # ghost had an address
        assert ls["r2"].rejected() == {}
    finally:
        for link in ls.values():
            await link.close()
            await link.close()


async def test_inbox_is_bounded_oldest_dropped() -> None:
    ls = await links(inbox_max=2)
    try:
        routes = RouteView({"r2": "r2"})
        for i in range(3):
            ls["r1"].send(None, beacon("r1", float(i)), routes)
        r2 = ls["r2"]
        while r2.verifier.accepted < 3:
            assert r2.arrived is not None
            await asyncio.wait_for(r2.arrived.wait(), 5.0)
            r2.arrived.clear()
        assert r2.drain() == [beacon("r1", 1.0), beacon("r1", 2.0)]
        assert r2.snapshot()["dropped"] == {"inbox_overflow": 1}
    finally:
        for link in ls.values():
            await link.close()
