"""The UDP endpoint on loopback: messages both ways, size check, handler errors, close."""

from __future__ import annotations

import asyncio
import socket
from collections import Counter

import pytest

from manetd.mission.messages import Beacon, HelpOffer, Message
from manetd.mission.role import Role
from manetd.net.beacons import BeaconCodec
from manetd.net.beacons_verify import BeaconVerifier
from manetd.net.transport import Address, MessageEndpoint, open_endpoint

KEY = b"k" * 32
TEAM = ["r1", "r2"]


def beacon(sender: str) -> Beacon:
    return Beacon(sender, 12.0, 1.0, 2.0, 0.5, 0.0, 0.0, Role.OFF_PATH, False, None, None, "base", None)


class Inbox:
    def __init__(self) -> None:
        self.queue: asyncio.Queue[tuple[Message, Address]] = asyncio.Queue()

    def __call__(self, msg: Message, addr: Address) -> None:
        self.queue.put_nowait((msg, addr))

    async def get(self) -> tuple[Message, Address]:
        return await asyncio.wait_for(self.queue.get(), 5.0)


async def pair(host: str) -> tuple[MessageEndpoint, MessageEndpoint, Inbox, Inbox]:
    ia, ib = Inbox(), Inbox()
    a = await open_endpoint(BeaconCodec(KEY, "r1"), BeaconVerifier(KEY, TEAM, self_id="r1"), ia, (host, 0))
    b = await open_endpoint(BeaconCodec(KEY, "r2"), BeaconVerifier(KEY, TEAM, self_id="r2"), ib, (host, 0))
    return a, b, ia, ib


async def introduce(a: MessageEndpoint, b: MessageEndpoint, to_b: Address) -> None:
    """``a`` beacons to ``b`` until each proved itself to the other: ``b`` challenges the
    first beacon (back to its source), ``a`` answers and challenges ``b`` in turn."""
    for _ in range(100):
        if a.verifier.freshness["synced"] and b.verifier.freshness["synced"]:
            return
        a.send(beacon(a.codec.sender), to_b)
        await asyncio.sleep(0.02)
    raise AssertionError(f"never in step: {a.verifier.freshness}, {b.verifier.freshness}")


@pytest.mark.parametrize("host", ["127.0.0.1", "::1"])
async def test_messages_both_ways(host: str) -> None:
    a, b, ia, ib = await pair(host)
    try:
        assert not a.send(beacon("r2"), b.local_address[:2])  # not this node's message: refused
        assert a.stats.send_errors == 1 and a.stats.sent == 0
        await introduce(a, b, b.local_address[:2])
        assert b.verifier.rejected["unknown_session"] >= 1  # the first beacon: a session to prove
        while not ib.queue.empty():
            ib.queue.get_nowait()
        sent_a, sent_b = a.stats.sent, b.stats.sent
        assert a.send(beacon("r1"), b.local_address[:2])
        msg, addr = await ib.get()
        assert msg == beacon("r1") and addr[1] == a.local_address[1]
        offer = HelpOffer("r2", "r1", 3, 1.25)
        assert b.send(offer, addr)
        assert (await ia.get())[0] == offer
        assert a.stats.sent == sent_a + 1 and b.stats.sent == sent_b + 1
    finally:
        await a.close()
        await b.close()
        await a.close()


async def test_dual_stack_socket_talks_to_ipv4_peers() -> None:
    inbox = Inbox()
    pinned = BeaconVerifier(KEY, TEAM, self_id="r2", source_addresses={"127.0.0.1": "r1"})
    ep = await open_endpoint(BeaconCodec(KEY, "r2"), pinned, inbox, ("::", 0))
    v4 = await open_endpoint(BeaconCodec(KEY, "r1"), BeaconVerifier(KEY, TEAM, self_id="r1"),
                             Inbox(), ("127.0.0.1", 0))
    try:
        port = ep.local_address[1]
        await introduce(v4, ep, ("127.0.0.1", port))  # challenges go back through the dual stack
        assert v4.send(beacon("r1"), ("127.0.0.1", port))
        msg, addr = await inbox.get()
        assert msg == beacon("r1") and addr[0] == "::ffff:127.0.0.1"  # source check unmapped it
        assert ep.send(beacon("r2"), ("127.0.0.1", v4.local_address[1]))  # IPv4 peer from a v6 socket
    finally:
        await ep.close()
        await v4.close()


async def test_bad_datagrams_are_counted_and_the_endpoint_keeps_working() -> None:
    a, b, _, ib = await pair("127.0.0.1")
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        dest = b.local_address[:2]
        raw.sendto(b"\0" * 2000, dest)
        raw.sendto(b"\0" * 5, dest)
        raw.sendto(b"\1" * 64, dest)

        def boom(msg: Message, addr: Address) -> None:
            ib(msg, addr)
            raise RuntimeError("handler bug")

        b.on_message = boom  # a failing handler is logged, not fatal
        await introduce(a, b, dest)
        a.send(beacon("r1"), dest)
        assert (await ib.get())[0] == beacon("r1")
        assert b.verifier.rejected - Counter({"unknown_session": 5}) == {
            "oversized": 1, "undersized": 1, "bad_mac": 1}
        a.send(beacon("r1"), dest)
        assert (await ib.get())[0] == beacon("r1")
    finally:
        raw.close()
        await a.close()
        await b.close()
    assert not a.send(beacon("r1"), dest)  # closed


async def test_own_broadcasts_coming_back_are_dropped_unread_and_counted() -> None:
    # the kernel loops a node's broadcasts back to it, from its address and port: dropped
    # before the verifier (no own_message, no MAC computed), counted apart from errors;
    # the same address from another port is a datagram like any other
    inbox = Inbox()
    ep = await open_endpoint(BeaconCodec(KEY, "r1"), BeaconVerifier(KEY, TEAM, self_id="r1"), inbox,
                             ("127.0.0.1", 0), own_host="127.0.0.1")
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        me = ep.local_address[:2]
        for _ in range(3):
            assert ep.send(beacon("r1"), me)
        raw.sendto(b"\1" * 64, me)
        for _ in range(100):
            if ep.verifier.rejected:
                break
            await asyncio.sleep(0.01)
        assert ep.stats.own_echoes == 3 and ep.stats.send_errors == 0
        assert ep.verifier.rejected == {"bad_mac": 1} and inbox.queue.empty()
    finally:
        raw.close()
        await ep.close()


async def test_port_in_use_is_a_clear_error() -> None:
    a, b, _, _ = await pair("127.0.0.1")
    try:
        with pytest.raises(OSError, match="in use"):
            await open_endpoint(BeaconCodec(KEY, "r1"), BeaconVerifier(KEY, TEAM, self_id="r1"),
                                Inbox(), ("127.0.0.1", a.local_address[1]))
    finally:
        await a.close()
        await b.close()
