"""The daemon's reader of what the routing daemon and the radio say of each link.

:class:`LinkReader` polls, every ``poll_s`` (1 s), the routing daemon's link view and,
on a wireless interface, the radio's station list, and keeps the merged
:class:`manetd.net.linkviews.LinkView`: the control tick reads :meth:`LinkReader.view`
(a dict lookup, never waiting). Each exchange has its own ``timeout_s``; a daemon that
is absent, slow or answering garbage gives an empty view after ``stale_s`` (the last
good view is kept until then), with the reason counted in :attr:`LinkReader.errors`.

- olsrd: ``GET /links HTTP/1.0`` to the jsoninfo plugin (``127.0.0.1:9090`` in
  ``configs/olsrd.conf``), one connection per poll (jsoninfo closes it).
- babeld: its local interface, a Unix socket path (``local-path``) or ``HOST:PORT``
  (``local-port``: babeld listens on ``[::1]``), kept open: ``dump`` per poll.
- radio: nl80211 station info (pyroute2 ``IW``) and the kernel's neighbour table
  (IP -> MAC) of ``interface`` (:mod:`manetd.net.rtnl_socket`), in a worker thread;
  an interface that is not wireless turns this off (``signal: not wireless`` in the
  snapshot).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
from collections import Counter
from collections.abc import Mapping
from typing import Any, Literal

from manetd.mission.linkquality import NO_LINK_OBS, LinkObservation
from manetd.mission.messages import NodeId
from manetd.net.linkviews import (
    MAX_ANSWER_BYTES,
    LinkView,
    LinkViewError,
    babeld_answer_complete,
    parse_babeld_dump,
    parse_olsrd_links,
    station_view,
)

log = logging.getLogger(__name__)

LinkSourceName = Literal["olsrd", "babeld", "none"]


def split_endpoint(text: str) -> tuple[str, int] | str:
    """``HOST:PORT`` (``[v6]:PORT`` too) as (host, port), or a Unix socket path (starts
    with ``/``) as it is; ValueError naming the problem otherwise."""
    if text.startswith("/"):
        return text
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{text!r} is neither HOST:PORT nor a socket path starting with /")
    return host, int(port)


async def _open(endpoint: tuple[str, int] | str) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    if isinstance(endpoint, str):
        return await asyncio.open_unix_connection(endpoint, limit=MAX_ANSWER_BYTES)
    return await asyncio.open_connection(endpoint[0], endpoint[1], limit=MAX_ANSWER_BYTES)


def _retrieved(job: asyncio.Future[Any]) -> None:
    """Done callback: mark ``job``'s exception as retrieved (the next poll reads the
    outcome of a job it still awaits; one whose poll timed out is only replaced)."""
    if not job.cancelled():
        job.exception()


def _close(writer: asyncio.StreamWriter | None) -> None:
    if writer is not None:
        with contextlib.suppress(Exception):
            writer.close()


class LinkReader:
    """Polls ``source`` (and the radio of ``interface``, if given) for link figures.

    Parameters
    ----------
    source:
        ``olsrd``, ``babeld`` or ``none`` (no routing daemon view).
    by_address:
        canonical address -> node (``manetd.net.routes.roster_by_address``).
    endpoint:
        where the daemon answers (``split_endpoint``): jsoninfo for olsrd, the local
        interface for babeld.
    interface:
        the mesh interface whose stations give signal levels; None: no radio figures.
    poll_s, timeout_s, stale_s:
        poll period, the limit on one exchange, and how long a view outlives the last
        good poll (s).
    """

    def __init__(self, source: LinkSourceName, by_address: Mapping[str, NodeId], *,
                 endpoint: str = "", interface: str | None = None, poll_s: float = 1.0,
                 timeout_s: float = 0.5, stale_s: float = 3.0) -> None:
        self.source = source
        self._by_address = dict(by_address)
        self._endpoint = split_endpoint(endpoint) if source != "none" else ""
        self._interface = interface
        self.poll_s = poll_s
        self.timeout_s = timeout_s
        self.stale_s = stale_s
        self._view: Mapping[NodeId, LinkObservation] = NO_LINK_OBS
        self._daemon = LinkView()
        self._radio = LinkView()
        self._daemon_ok_s = self._radio_ok_s = -float("inf")
        self._babel: tuple[asyncio.StreamReader, asyncio.StreamWriter] | None = None
        self._iw: Any = None
        self._ipr: Any = None
        self._ifindex: int | None = None
        self._radio_job: asyncio.Future[tuple[list[tuple[str, Any]], dict[str, str]]] | None = None
        self.signal = "off" if interface is None else "starting"
        """Radio figures: off, starting, on, or why not (``not wireless``)."""
        self.daemon_state = "starting" if source != "none" else "none"
        """The routing daemon's last poll: ``ok``, or what went wrong (for the status)."""
        self.polls = 0
        self.errors: Counter[str] = Counter()
        """Failed polls by reason (``unreachable``, ``timeout``, ``bad_answer``, ...)."""
        self.skipped: Counter[str] = Counter()
        """Entries the parsers left out, by reason (cumulative)."""

    # -- life cycle ---------------------------------------------------------------------

    async def open(self) -> None:
        """Nothing to open up front: a daemon that starts later is picked up by a poll."""

    async def run(self) -> None:
        """Poll until cancelled."""
        loop = asyncio.get_running_loop()
        while True:
            await self.poll(loop.time())
            await asyncio.sleep(self.poll_s)

    async def close(self) -> None:
        """Close the babeld connection and the netlink sockets. Idempotent."""
        if self._babel is not None:
            _close(self._babel[1])
            self._babel = None
        job, self._radio_job = self._radio_job, None
        if job is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(job, 2.0)
        for sock in (self._iw, self._ipr):
            if sock is not None:
                with contextlib.suppress(Exception):
                    await asyncio.to_thread(sock.close)
        self._iw = self._ipr = None

    # -- polling ------------------------------------------------------------------------

    async def poll(self, now_s: float) -> None:
        """One poll of every source at loop time ``now_s`` (s); never raises (but
        cancellation)."""
        self.polls += 1
        if self.source != "none":
            view = await self._guarded(self._poll_daemon(), "daemon")
            if view is not None:
                self._daemon, self._daemon_ok_s = view, now_s
                self.daemon_state = "ok"
            elif now_s - self._daemon_ok_s > self.stale_s:
                self._daemon = LinkView()
        if self.signal in ("starting", "on"):
            view = await self._guarded(self._poll_radio(), "radio")
            if view is not None:
                self._radio, self._radio_ok_s = view, now_s
            elif now_s - self._radio_ok_s > self.stale_s:
                self._radio = LinkView()
        merged = self._daemon.merged(self._radio)
        self._view = merged.links

    async def _guarded(self, exchange: Any, what: str) -> LinkView | None:
        try:
            async with asyncio.timeout(self.timeout_s):
                view: LinkView = await exchange
        except TimeoutError:
            self._fail(what, "timeout", "no answer within the timeout")
        except LinkViewError as exc:
            self._fail(what, "bad_answer", str(exc))
        except (OSError, EOFError, asyncio.IncompleteReadError, asyncio.LimitOverrunError, ValueError) as exc:
            self._fail(what, "unreachable", f"{type(exc).__name__}: {exc}")
        else:
            self.skipped.update(view.skipped)
            return view
        return None

    def _fail(self, what: str, reason: str, detail: str) -> None:
        self.errors[f"{what}_{reason}"] += 1
        if what == "daemon":
            self.daemon_state = f"{reason}: {detail[:120]}"
        if what == "daemon" and self._babel is not None:
            _close(self._babel[1])
            self._babel = None
        log.debug("link figures from the %s: %s (%s)", what, reason, detail)

    async def _poll_daemon(self) -> LinkView:
        if self.source == "olsrd":
            reader, writer = await _open(self._endpoint)
            try:
                writer.write(b"GET /links HTTP/1.0\r\n\r\n")
                await writer.drain()
                data = await reader.read(MAX_ANSWER_BYTES + 1)
                while data and len(data) <= MAX_ANSWER_BYTES:
                    more = await reader.read(MAX_ANSWER_BYTES + 1 - len(data))
                    if not more:
                        break
                    data += more
            finally:
                _close(writer)
            return parse_olsrd_links(data, self._by_address)
        if self._babel is None:
            self._babel = await _open(self._endpoint)
            await self._babel_answer()  # the greeting: BABEL 1.0, version, host, my-id, ok
        self._babel[1].write(b"dump\n")
        await self._babel[1].drain()
        return parse_babeld_dump(await self._babel_answer(), self._by_address)

    async def _babel_answer(self) -> str:
        assert self._babel is not None
        reader = self._babel[0]
        text = ""
        while not babeld_answer_complete(text):
            line = await reader.readline()
            if not line:
                raise EOFError("babeld closed its local interface")
            text += line.decode("utf-8", "replace")
            if len(text) > MAX_ANSWER_BYTES:
                raise LinkViewError(f"babeld's answer is longer than {MAX_ANSWER_BYTES} bytes")
        return text

    async def _poll_radio(self) -> LinkView:
        # a read the timeout gave up on still owns the sockets: the next poll awaits it
        if self._radio_job is None or self._radio_job.done():
            self._radio_job = asyncio.ensure_future(asyncio.to_thread(self._read_radio))
            # a read that outlives its poll's timeout ends with no one awaiting it: its
            # outcome is taken here (or asyncio reports "exception never retrieved")
            self._radio_job.add_done_callback(_retrieved)
        try:
            stations, neighbours = await asyncio.shield(self._radio_job)
        except LookupError as exc:  # no such interface, or not a wireless one
            self.signal = f"not wireless ({exc})"
            return LinkView()
        self.signal = "on"
        return station_view(stations, neighbours, self._by_address)

    def _read_radio(self) -> tuple[list[tuple[str, Any]], dict[str, str]]:
        """Stations (MAC, signal dBm) and the neighbour table (MAC -> IP), blocking: a
        worker thread's. LookupError when the interface has no nl80211 stations to give."""
        from manetd.net.pyroute2_parts import pyroute2_module
        from manetd.net.rtnl_socket import NetlinkError, RouteSocket

        IW = pyroute2_module("iwutil").IW

        if self._ipr is None:
            self._ipr = RouteSocket()
        if self._ifindex is None:
            assert self._interface is not None
            try:
                self._ifindex = socket.if_nametoindex(self._interface)
            except OSError:
                raise LookupError(f"no interface {self._interface}") from None
        try:
            if self._iw is None:
                self._iw = IW()
            stations = []
            for m in self._iw.get_stations(self._ifindex):
                info = m.get_attr("NL80211_ATTR_STA_INFO")
                signal = None if info is None else info.get_attr("NL80211_STA_INFO_SIGNAL")
                stations.append((str(m.get_attr("NL80211_ATTR_MAC")), signal))
        except (NetlinkError, OSError) as exc:  # no nl80211 family, or not a wireless interface
            raise LookupError(f"nl80211: {exc}") from None
        neighbours = {str(n.get_attr("NDA_LLADDR")): str(n.get_attr("NDA_DST"))
                      for n in self._ipr.neighbours(self._ifindex)
                      if n.get_attr("NDA_LLADDR") and n.get_attr("NDA_DST")}
        return stations, neighbours

    # -- for the control tick and status ------------------------------------------------

    def view(self) -> Mapping[NodeId, LinkObservation]:
        """The latest merged view by node (empty without any source)."""
        return self._view

    def snapshot(self) -> Mapping[str, Any]:
        return {"source": self.source, "daemon": self.daemon_state, "signal": self.signal,
                "polls": self.polls, "links": len(self._view), "errors": dict(self.errors),
                "skipped": dict(self.skipped)}
