"""The daemon's message link: who gets a message, and an inbox between two ticks.

:class:`UdpLink` meets the daemon's ``Link`` part protocol (``open``/``run``/
``close``/``snapshot``, ``drain``, ``send``, ``rejected``) on top of one
:class:`~manetd.net.transport.MessageEndpoint`:

- ``send(None, msg, routes)``: beacons. With ``broadcast`` one IPv4 limited
  broadcast (:data:`LIMITED_BROADCAST`) on the mesh ``interface``: every node in radio
  range hears it, one try per frame, whether the routing table lists it or not, as the
  simulator's ``MessageBus`` delivers beacons and olsrd and babeld send their hellos;
  the node's own broadcasts come back to it and are dropped (``own_echoes``). Without,
  one unicast to each one-hop neighbour of ``routes`` (README "Running on a robot");
- ``send(dest, msg, routes)``: to ``dest`` only (path and help messages: the Brain
  names the node, which is a one-hop neighbour or its first hop);
- addresses from the roster (node id -> address) at one UDP ``port``;
- received messages wait in a bounded inbox (oldest dropped, counted as
  ``inbox_overflow``) until ``drain()``;
- the verifier's challenges and answers go to the node's roster address at ``port``
  (unicast, as directed messages, either way).
"""

from __future__ import annotations

import asyncio
import collections
import errno
import logging
from collections.abc import Mapping
from typing import Any

from manetd.mission.messages import Message, NodeId
from manetd.mission.routeview import RouteView
from manetd.net.beacons import BeaconCodec
from manetd.net.beacons_verify import BeaconVerifier
from manetd.net.transport import Address, MessageEndpoint, open_endpoint

log = logging.getLogger(__name__)

LIMITED_BROADCAST = "255.255.255.255"
"""Where broadcast beacons go: the limited broadcast, out of the socket's interface
(SO_BINDTODEVICE) whatever the interface's prefix (a /32 too), never forwarded."""


_BIND_HINTS = {
    errno.ENODEV: "no such interface (mesh.interface)",
    errno.EADDRNOTAVAIL: "the address is not on this machine (beacons.bind_address or the node's "
                         "roster address)",
}


def bind_failure(bind: tuple[str, int], interface: str | None, exc: OSError) -> str:
    """What a failed bind of the beacon socket says: address, port, interface and the cause."""
    host, port = bind
    where = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    on = f" on interface {interface}" if interface is not None else ""
    cause = exc.strerror or str(exc)
    hint = _BIND_HINTS.get(exc.errno or 0)
    return f"cannot bind the beacon socket to UDP {where}{on}: {cause}" + (f" ({hint})" if hint else "")


class UdpLink:
    """Signed mission messages to and from one-hop neighbours over UDP.

    Parameters
    ----------
    codec, verifier:
        this node's :class:`BeaconCodec` and :class:`BeaconVerifier`.
    addresses:
        node id -> address (the team roster) where each node listens on ``port``.
    bind:
        local (address, port) to bind; ``("::", port)`` for every address.
    inbox_max:
        messages kept between two :meth:`drain` calls.
    interface:
        the mesh interface the socket is bound to (SO_BINDTODEVICE), None: any.
    broadcast:
        this node's own address: beacons go by broadcast on ``interface`` (which must be
        set; bind ``0.0.0.0`` to hear the others'), and datagrams from this address at
        its own port (its own broadcasts) are dropped as own echoes. None: beacons by unicast.
    """

    def __init__(self, codec: BeaconCodec, verifier: BeaconVerifier, addresses: Mapping[NodeId, str],
                 port: int, bind: tuple[str, int], *, inbox_max: int = 256,
                 interface: str | None = None, broadcast: str | None = None) -> None:
        if broadcast is not None and interface is None:
            raise ValueError("broadcast beacons need the mesh interface to send them on")
        self.broadcast = broadcast
        self.codec = codec
        self.verifier = verifier
        self.addresses = dict(addresses)
        self.port = port
        self.bind = bind
        self.interface = interface
        self._inbox: collections.deque[Message] = collections.deque()
        self._inbox_max = inbox_max
        self._endpoint: MessageEndpoint | None = None
        self.arrived: asyncio.Event | None = None
        """Set when a message enters the inbox (created by :meth:`open`; cleared by the reader)."""
        self.dropped = collections.Counter[str]()
        """Messages not sent or not kept, by reason (``no_address``, ``inbox_overflow``, ``send_failed``)."""

    async def open(self) -> None:
        """Bind the UDP socket (to :attr:`interface` too when set). Idempotent. A failure is an
        OSError naming the address, port and interface."""
        if self._endpoint is None:
            try:
                self._endpoint = await open_endpoint(self.codec, self.verifier, self._received,
                                                     self.bind, interface=self.interface,
                                                     peer_address=self._address,
                                                     broadcast=self.broadcast is not None,
                                                     own_host=self.broadcast)
            except OSError as exc:
                raise OSError(exc.errno, bind_failure(self.bind, self.interface, exc)) from exc
            self.arrived = asyncio.Event()

    async def run(self) -> None:
        """Nothing to run: datagrams arrive through the endpoint's callbacks."""

    async def close(self) -> None:
        """Close the socket. Idempotent."""
        ep, self._endpoint = self._endpoint, None
        if ep is not None:
            await ep.close()

    @property
    def local_address(self) -> Address:
        if self._endpoint is None:
            raise RuntimeError("link not open")
        return self._endpoint.local_address

    def _address(self, node: NodeId) -> Address | None:
        """Where ``node`` listens: its roster address at :attr:`port`."""
        addr = self.addresses.get(node)
        return None if addr is None else (addr, self.port)

    def _received(self, msg: Message, addr: Address) -> None:
        if len(self._inbox) >= self._inbox_max:
            self._inbox.popleft()
            self.dropped["inbox_overflow"] += 1
        self._inbox.append(msg)
        if self.arrived is not None:
            self.arrived.set()

    def drain(self) -> list[Message]:
        """Messages accepted since the last call, oldest first."""
        out = list(self._inbox)
        self._inbox.clear()
        return out

    def send(self, dest: NodeId | None, msg: Message, routes: RouteView) -> None:
        """To ``dest``, or when None by broadcast (see ``broadcast``) or to every one-hop
        neighbour of ``routes``. Never blocks."""
        if dest is None and self.broadcast is not None:
            self._send_to(msg, [(LIMITED_BROADCAST, self.port)])
            return
        targets = sorted(routes.neighbours) if dest is None else [dest]
        addrs: list[Address] = []
        for node in targets:
            addr = self.addresses.get(node)
            if addr is None:
                self.dropped["no_address"] += 1
                log.debug("no address for %s: %s not sent", node, type(msg).__name__)
            else:
                addrs.append((addr, self.port))
        if addrs:
            self._send_to(msg, addrs)

    def _send_to(self, msg: Message, addrs: list[Address]) -> None:
        sent = 0 if self._endpoint is None else self._endpoint.send_many(msg, addrs)
        if sent < len(addrs):
            self.dropped["send_failed"] += len(addrs) - sent

    def rejected(self) -> Mapping[str, int]:
        """Rejected datagrams by reason (the verifier's and the transport's)."""
        return dict(self.verifier.rejected)

    def snapshot(self) -> Mapping[str, Any]:
        """Counters for the status socket."""
        ep = self._endpoint
        return {"accepted": self.verifier.accepted, "rejected": dict(self.verifier.rejected),
                "freshness": dict(self.verifier.freshness),
                "dropped": dict(self.dropped), "sent": ep.stats.sent if ep else 0,
                "send_errors": ep.stats.send_errors if ep else 0,
                "own_echoes": ep.stats.own_echoes if ep else 0, "inbox": len(self._inbox)}
