"""UDP endpoint for the mission messages: a thin ``asyncio.DatagramProtocol``.

``datagram_received`` checks the size, hands the bytes to
:meth:`BeaconVerifier.decode <manetd.net.beacons_verify.BeaconVerifier.decode>` with the
loop's clock, passes an accepted message to ``on_message``, and sends the freshness
messages the verifier queued (challenges and answers, to the node's address from
``peer_address``, else back to the datagram's source). A datagram from ``own_host`` at
the socket's own port (this node's own broadcast, which the kernel loops back) is
dropped first, counted in
:attr:`TransportStats.own_echoes`. Sending encodes with
:class:`~manetd.net.beacons.BeaconCodec`. No decisions here: who gets what is the
Brain's and the daemon's business.

    ep = await open_endpoint(codec, verifier, on_message, local_addr=("::", 7700))
    ep.send(beacon, ("10.0.0.2", 7700))
    await ep.close()
"""

from __future__ import annotations

import asyncio
import errno
import logging
import socket
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from manetd.mission.messages import Message, NodeId
from manetd.net.beacons import BeaconCodec
from manetd.net.beacons_fresh import ControlMessage
from manetd.net.beacons_verify import BeaconVerifier
from manetd.net.beacons_wire import BeaconError

log = logging.getLogger(__name__)

Address = tuple[Any, ...]
"""A socket address as asyncio gives it: (host, port) or (host, port, flowinfo, scope_id)."""
MessageHandler = Callable[[Message, Address], None]
PeerAddress = Callable[[NodeId], Address | None]
"""Where a node listens (its roster address and port), or None when unknown."""


@dataclass
class TransportStats:
    """Datagrams sent, send failures (socket errors and unencodable messages), ICMP errors
    received, own broadcasts that came back (dropped unread)."""

    sent: int = 0
    send_errors: int = 0
    errors_received: int = 0
    own_echoes: int = 0


class MessageEndpoint(asyncio.DatagramProtocol):
    """One UDP socket carrying signed mission messages both ways.

    ``clock`` gives the receive time (s) passed to the verifier (default: the loop's clock);
    ``peer_address`` where the verifier's freshness messages go (default: back to the
    source of the datagram that caused them); ``own_host`` this node's address as its
    broadcasts come back to it, from the socket's port (None: nothing dropped as own).
    """

    def __init__(self, codec: BeaconCodec, verifier: BeaconVerifier, on_message: MessageHandler,
                 clock: Callable[[], float] | None = None, peer_address: PeerAddress | None = None,
                 own_host: str | None = None) -> None:
        self.codec = codec
        self._own_host = own_host
        self._own: Address | None = None
        self.verifier = verifier
        self.on_message = on_message
        self._clock = clock
        self._peer_address = peer_address
        self.transport: asyncio.DatagramTransport | None = None
        self.stats = TransportStats()
        self._closed: asyncio.Future[None] | None = None
        self._v6 = False

    # -- asyncio callbacks ---------------------------------------------------------

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = typing.cast(asyncio.DatagramTransport, transport)
        sock = transport.get_extra_info("socket")  # asyncio's TransportSocket wrapper
        self._v6 = sock is not None and sock.family == socket.AF_INET6
        if self._own_host is not None and sock is not None:
            self._own = (self._own_host, sock.getsockname()[1])
        self._closed = asyncio.get_running_loop().create_future()

    def datagram_received(self, data: bytes, addr: Address) -> None:
        own = self._own
        if own is not None and addr[1] == own[1] and addr[0] == own[0]:
            self.stats.own_echoes += 1  # our broadcast, looped back: not an error
            return
        if len(data) > self.verifier.max_datagram_bytes:
            self.verifier.reject("oversized", addr, f"{len(data)} bytes")
            return
        now = self._clock() if self._clock is not None else asyncio.get_running_loop().time()
        msg = self.verifier.decode(data, addr, now)
        if self.verifier.outbox:
            self._send_control(addr)
        if msg is None:
            return
        try:
            self.on_message(msg, addr)
        except Exception:
            log.exception("message handler failed on %s from %s", type(msg).__name__, addr)

    def _send_control(self, source: Address) -> None:
        for dest, ctl in self.verifier.take_outbox():
            addr = source if self._peer_address is None else self._peer_address(dest)
            if addr is None:
                self.stats.send_errors += 1
                continue
            self.send_many(ctl, [addr])

    def error_received(self, exc: Exception) -> None:
        # ICMP port/host unreachable after a send to a neighbour that went away: not fatal.
        self.stats.errors_received += 1
        log.debug("UDP error: %s", exc)

    def connection_lost(self, exc: Exception | None) -> None:
        if self._closed is not None and not self._closed.done():
            self._closed.set_result(None)

    # -- API -----------------------------------------------------------------------

    @property
    def local_address(self) -> Address:
        """The bound (host, port, ...) of the socket."""
        if self.transport is None:
            raise RuntimeError("endpoint not open")
        return tuple(self.transport.get_extra_info("sockname"))

    def send(self, msg: Message | ControlMessage, addr: Address) -> bool:
        """Encode, sign and send ``msg`` to ``addr``; False (counted, logged) if it could not go."""
        return self.send_many(msg, [addr]) == 1

    def send_many(self, msg: Message | ControlMessage, addrs: Sequence[Address]) -> int:
        """Encode and sign ``msg`` once, send it to each of ``addrs``; how many went out."""
        if self.transport is None or self.transport.is_closing():
            self.stats.send_errors += len(addrs)
            return 0
        try:
            data = self.codec.encode(msg)
        except BeaconError as exc:
            self.stats.send_errors += len(addrs)
            log.warning("cannot encode %s: %s", type(msg).__name__, exc)
            return 0
        sent = 0
        for addr in addrs:
            if self._v6 and ":" not in str(addr[0]):
                addr = (f"::ffff:{addr[0]}", *addr[1:])  # IPv4 peer through a dual-stack socket
            try:
                self.transport.sendto(data, addr)
            except OSError as exc:
                self.stats.send_errors += 1
                log.debug("send to %s failed: %s", addr, exc)
                continue
            sent += 1
        self.stats.sent += sent
        return sent

    async def close(self) -> None:
        """Close the socket. Idempotent."""
        if self.transport is not None:
            self.transport.close()
        if self._closed is not None:
            await self._closed


async def open_endpoint(codec: BeaconCodec, verifier: BeaconVerifier, on_message: MessageHandler,
                        local_addr: tuple[str, int], *, clock: Callable[[], float] | None = None,
                        interface: str | None = None,
                        peer_address: PeerAddress | None = None, broadcast: bool = False,
                        own_host: str | None = None) -> MessageEndpoint:
    """Bind a UDP socket at ``local_addr`` and return its :class:`MessageEndpoint`.

    ``local_addr`` ``("::", port)`` takes IPv4 and IPv6 (dual stack); ``interface``
    (a name, e.g. ``"wlan0"``) restricts the socket to the mesh interface (SO_BINDTODEVICE,
    needs CAP_NET_RAW on older kernels: leave None under the hardened unit).
    ``broadcast`` allows sending to a broadcast address (SO_BROADCAST; to hear
    broadcasts, bind ``0.0.0.0``); ``own_host``: see :class:`MessageEndpoint`.
    """
    host, port = local_addr
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        if family == socket.AF_INET6:
            sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 0)
        if interface is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_BINDTODEVICE, interface.encode())
        if broadcast:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        sock.bind((host, port))
        sock.setblocking(False)
        loop = asyncio.get_running_loop()
        _, proto = await loop.create_datagram_endpoint(
            lambda: MessageEndpoint(codec, verifier, on_message, clock, peer_address, own_host), sock=sock)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise OSError(exc.errno, f"UDP port {port} on {host} is in use by another process") from exc
        raise
    return proto
