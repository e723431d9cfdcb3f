"""Route sources: the kernel table over netlink (pyroute2); tests feed one by hand
(:class:`manetd.testing.fake_routes.FakeRouteSource`).

Both give the same interface (:class:`RouteSource`)::

    src = NetlinkRouteSource(roster, RouteFilter(table=254, protocol=42))
    await src.start()            # first dump done: src.view() is valid
    async for view in src.routes():   # current view, then every change
        ...
    await src.close()            # idempotent

``start()`` runs the event follower in a task of its own. An owner of tasks (the
daemon, whose ``Part`` protocol this also meets) calls ``await src.open()`` (first
dump) and runs ``src.run()`` (follows events until closed) in a task it names;
``snapshot()`` gives the counters for the status socket.

:class:`NetlinkRouteSource` binds to the IPv4/IPv6 route multicast groups *before*
dumping, so no event between the dump and the subscription is lost (events queued
during the dump are applied after it, in order, which converges on the kernel's
state). On a receive-buffer overflow (ENOBUFS: events were dropped) or any socket
error it closes the socket, opens a new one, and does a full re-dump that replaces
the whole table, so no stale route survives. Everything runs on the event loop
without blocking it: the rtnetlink socket (pyroute2's, :mod:`manetd.net.rtnl_socket`) is
asynchronous, and the socket of a named network namespace (tests, testbed) is opened
in a worker thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import errno
import logging
import socket
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from manetd.mission.messages import NodeId
from manetd.mission.routeview import RouteView
from manetd.net.routes import (
    RouteEntry,
    RouteFilter,
    RouteTable,
    entry_from_netlink,
    event_from_netlink,
)

log = logging.getLogger(__name__)

NETLINK_ROUTE = 0
RTMGRP_IPV4_ROUTE = 0x40
RTMGRP_IPV6_ROUTE = 0x400

ViewCallback = Callable[[RouteView], None]


class RouteSource(Protocol):
    """What the daemon needs from a route source."""

    async def open(self) -> None: ...
    async def run(self) -> None: ...
    async def start(self) -> None: ...
    def view(self) -> RouteView: ...
    def routes(self) -> AsyncIterator[RouteView]: ...
    def snapshot(self) -> dict[str, int]: ...
    async def close(self) -> None: ...


@dataclass
class RouteSourceStats:
    """Counters of a route source: dumps done, events applied, resyncs and their causes."""

    dumps: int = 0
    events: int = 0
    resyncs: int = 0
    overflows: int = 0
    """Receive-buffer overflows (ENOBUFS) seen."""
    errors: int = 0
    """Other socket errors that forced a reconnect."""


class ViewBroadcast:
    """Latest-value broadcast of views to any number of ``routes()`` iterators (and
    to ``on_change``)."""

    def __init__(self, on_change: ViewCallback | None) -> None:
        self._on_change = on_change
        self._waiters: set[asyncio.Event] = set()
        self._closed = False

    def publish(self, view: RouteView) -> None:
        if self._on_change is not None:
            try:
                self._on_change(view)
            except Exception:
                log.exception("route on_change callback failed")
        for ev in self._waiters:
            ev.set()

    def close(self) -> None:
        self._closed = True
        for ev in self._waiters:
            ev.set()

    async def follow(self, current: Callable[[], RouteView]) -> AsyncIterator[RouteView]:
        ev = asyncio.Event()
        self._waiters.add(ev)
        try:
            ev.set()
            while True:
                await ev.wait()
                ev.clear()
                if self._closed:
                    return
                yield current()
        finally:
            self._waiters.discard(ev)


class PublishedRoutes:
    """What every route source shows of its latest view over its ``table``:
    ``snapshot``, ``view`` and ``routes``; :meth:`_publish` after the table changed
    tells the followers (and ``on_change``)."""

    def __init__(self, table: RouteTable, on_change: ViewCallback | None) -> None:
        self._table = table
        self._last: RouteView = table.view()
        self._changes = ViewBroadcast(on_change)
        self.stats = RouteSourceStats()

    def snapshot(self) -> dict[str, int]:
        """Counters for the status socket."""
        return {**dataclasses.asdict(self.stats), "destinations": len(self._last.next_hop)}

    def view(self) -> RouteView:
        """The latest routing view."""
        return self._last

    def routes(self) -> AsyncIterator[RouteView]:
        """The current view, then each new one (a slow reader skips to the latest)."""
        return self._changes.follow(self.view)

    def _publish(self) -> None:
        """The table's view becomes the latest; a changed one goes to the followers
        (when :meth:`_live`)."""
        view = self._table.view()
        if view != self._last:
            self._last = view
            if self._live():
                self._changes.publish(view)

    def _live(self) -> bool:
        """Whether a new view is broadcast now (always, unless the source says not)."""
        return True


class NetlinkRouteSource(PublishedRoutes):
    """The kernel routing table as a stream of :class:`RouteView`.

    Parameters
    ----------
    roster:
        address -> node id of every team member (addresses as text, v4 or v6).
    flt:
        which table and protocol hold the mesh daemon's routes.
    self_id:
        this node's id (routes to it are ignored).
    on_change:
        called with each new view, on the loop (keep it short).
    netns:
        name of a network namespace (``ip netns``) to read instead of the
        process's own; for tests and the testbed.
    rcvbuf_bytes:
        netlink socket receive buffer (bytes); overflowing it triggers a re-dump.
    retry_s:
        pause (s) before reconnecting after a second consecutive failure.
    """

    def __init__(self, roster: Mapping[str, NodeId], flt: RouteFilter, *, self_id: NodeId | None = None,
                 on_change: ViewCallback | None = None, netns: str | None = None,
                 rcvbuf_bytes: int = 1 << 20, retry_s: float = 1.0) -> None:
        super().__init__(RouteTable(roster, flt, self_id=self_id), on_change)
        self._netns = netns
        self._rcvbuf = rcvbuf_bytes
        self._retry_s = retry_s
        self._ipr: Any = None
        self._task: asyncio.Task[None] | None = None
        self._closed = False
        self._running = False

    # -- public API --------------------------------------------------------------

    async def open(self) -> None:
        """Open the socket and do the first dump (raises OSError if netlink is unusable). Idempotent."""
        if self._ipr is None and not self._closed and not self._running:
            await self._connect_and_dump()

    async def run(self) -> None:
        """Follow route events (re-dumping when needed) until :meth:`close`."""
        if self._running:
            raise RuntimeError("NetlinkRouteSource.run() is already running")
        self._running = True
        try:
            await self._follow()
        finally:
            self._running = False

    async def start(self) -> None:
        """:meth:`open`, then :meth:`run` in a task of its own (named ``netlink-routes``)."""
        if self._task is not None or self._closed:
            return
        await self.open()
        self._task = asyncio.get_running_loop().create_task(self.run(), name="netlink-routes")

    async def resync(self) -> None:
        """Force a full re-dump on a new socket (also done by itself after ENOBUFS)."""
        self._close_socket()  # the follower sees the closed socket and reconnects

    async def close(self) -> None:
        """Stop following and close the socket. Idempotent."""
        if self._closed:
            return
        self._closed = True
        task, self._task = self._task, None
        self._close_socket()
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._changes.close()

    # -- internals ---------------------------------------------------------------

    async def _open(self) -> Any:
        # imported lazily: pyroute2 loads only when netlink is used
        from manetd.net.pyroute2_parts import pyroute2_module
        from manetd.net.rtnl_socket import AsyncRouteSocket

        fileno: int | None = None
        if self._netns is not None:
            pr_netns = pyroute2_module("netns")
            sock = await asyncio.to_thread(pr_netns.create_socket, self._netns, socket.AF_NETLINK,
                                           socket.SOCK_DGRAM, NETLINK_ROUTE)
            fileno = sock.detach()
        ipr = AsyncRouteSocket(fileno=fileno, rcvbuf=self._rcvbuf)
        try:
            await ipr.bind(groups=RTMGRP_IPV4_ROUTE | RTMGRP_IPV6_ROUTE)
        except BaseException:
            ipr.close()
            raise
        return ipr

    def _close_socket(self) -> None:
        ipr, self._ipr = self._ipr, None
        if ipr is not None:
            try:
                ipr.close()
            except Exception as exc:  # a socket poisoned by an error may complain on close
                log.debug("netlink close: %s", exc)

    async def _connect_and_dump(self) -> None:
        self._close_socket()
        ipr = await self._open()
        entries: list[RouteEntry] = []
        try:
            async for msg in await ipr.dump_routes():
                entry = entry_from_netlink(msg)
                if entry is not None:
                    entries.append(entry)
        except BaseException:
            ipr.close()
            raise
        if self._closed:  # closed while dumping
            ipr.close()
            return
        self._ipr = ipr
        self.stats.dumps += 1
        self._table.reset(entries)
        self._publish()

    async def _follow(self) -> None:
        failures = 0
        while not self._closed:
            try:
                if self._ipr is None:
                    if self.stats.dumps:
                        self.stats.resyncs += 1
                    await self._connect_and_dump()
                failures = 0
                await self._read_events()
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                if isinstance(exc, OSError) and exc.errno == errno.ENOBUFS:
                    self.stats.overflows += 1
                    log.info("netlink receive buffer overflow: full re-dump")
                else:
                    self.stats.errors += 1
                    log.warning("netlink route socket failed (%s): reconnecting", exc)
                self._close_socket()
                failures += 1
                if failures > 1:
                    await asyncio.sleep(self._retry_s)

    async def _read_events(self) -> None:
        ipr = self._ipr
        while ipr is not None and ipr is self._ipr:
            changed = False
            async for msg in ipr.get():
                event = event_from_netlink(msg)
                if event is not None:
                    self.stats.events += 1
                    changed |= self._table.apply(event)
            if changed:
                self._publish()
        # the socket was replaced or closed under us (resync/close): reconnect


async def dump_routes(*, netns: str | None = None) -> list[RouteEntry]:
    """Every IPv4/IPv6 route of the kernel table, once (``manetd routes``)."""
    src = NetlinkRouteSource({}, RouteFilter(), netns=netns)
    ipr = await src._open()
    try:
        out = []
        async for msg in await ipr.dump_routes():
            entry = entry_from_netlink(msg)
            if entry is not None:
                out.append(entry)
        return out
    finally:
        ipr.close()
