"""Routes and neighbours from the kernel over rtnetlink: pyroute2's netlink socket
and its route and neighbour messages, without its IPRoute API.

pyroute2's ``AsyncIPRoute``/``IPRoute`` (``iproute.linux``) bring every rtnetlink
message the library knows (links with their kinds' plugins, traffic control,
probes, which import ``ssl``) and a mock kernel for tests (``unittest.mock``): 3 MB
of a daemon's memory and, through ``ssl``, OpenSSL. The daemon asks the kernel two
things: every route (a dump, then the route groups' events: the route source,
:mod:`manetd.net.netlink`) and the neighbour table of one interface (the radio's
stations' addresses, :mod:`manetd.net.linkreader`). Both are the same netlink
requests pyroute2's API sends (an ``rtmsg``/``ndmsg`` of family ``AF_UNSPEC``,
``NLM_F_REQUEST | NLM_F_DUMP``), parsed into the same pyroute2 message classes.

Imports pyroute2's parts (:mod:`manetd.net.pyroute2_parts`) when imported itself:
import this module where netlink is used, not before.
"""

from __future__ import annotations

import socket
from collections.abc import AsyncIterator
from typing import Any, ClassVar

from manetd.net.pyroute2_parts import pyroute2_module

_netlink = pyroute2_module("netlink")
_rtnl = pyroute2_module("netlink.rtnl")
_Marshal: Any = pyroute2_module("netlink.marshal").Marshal
_AsyncNetlinkSocket: Any = pyroute2_module("netlink.nlsocket").AsyncNetlinkSocket
_NetlinkSocket: Any = pyroute2_module("netlink.nlsocket").NetlinkSocket
rtmsg: Any = pyroute2_module("netlink.rtnl.rtmsg").rtmsg
ndmsg: Any = pyroute2_module("netlink.rtnl.ndmsg").ndmsg
NetlinkError: Any = pyroute2_module("netlink.exceptions").NetlinkError

DUMP = _netlink.NLM_F_REQUEST | _netlink.NLM_F_DUMP


class _RouteMarshal(_Marshal):  # type: ignore[misc]  # pyroute2 is untyped
    """Routes and neighbours (everything else: pyroute2's generic ``nlmsg``), with the
    ``event`` name pyroute2's rtnetlink marshal gives each message."""

    msg_map: ClassVar[dict[int, Any]] = {
        _rtnl.RTM_NEWROUTE: rtmsg, _rtnl.RTM_DELROUTE: rtmsg, _rtnl.RTM_GETROUTE: rtmsg,
        _rtnl.RTM_NEWNEIGH: ndmsg, _rtnl.RTM_DELNEIGH: ndmsg, _rtnl.RTM_GETNEIGH: ndmsg}

    def fix_message(self, msg: Any) -> None:
        name = _rtnl.RTM_VALUES.get(msg["header"]["type"])
        if name is not None:
            msg["event"] = name


class AsyncRouteSocket(_AsyncNetlinkSocket):  # type: ignore[misc]
    """An rtnetlink socket on the event loop: ``await bind(groups=...)``, then
    :meth:`dump_routes` and the groups' events from ``get()`` (pyroute2's
    ``AsyncNetlinkSocket``). ``fileno``: a socket already made (another namespace's)."""

    marshal_class = _RouteMarshal

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**{**kwargs, "family": _netlink.NETLINK_ROUTE})

    async def dump_routes(self) -> AsyncIterator[Any]:
        """Every route of every table and family (``rtmsg``), as the kernel gives them."""
        msg = rtmsg()
        msg["family"] = socket.AF_UNSPEC
        out: AsyncIterator[Any] = await self.nlm_request(msg, _rtnl.RTM_GETROUTE, DUMP)
        return out


class RouteSocket(_NetlinkSocket):  # type: ignore[misc]
    """Blocking form of :class:`AsyncRouteSocket` (pyroute2's ``NetlinkSocket``: an
    event loop of its own), for a worker thread."""

    async_class = AsyncRouteSocket

    def neighbours(self, ifindex: int) -> list[Any]:
        """The kernel's neighbour entries (``ndmsg``) on interface ``ifindex``."""
        msg = ndmsg()
        msg["family"] = socket.AF_UNSPEC
        return [m for m in self.nlm_request(msg, _rtnl.RTM_GETNEIGH, DUMP) if m["ifindex"] == ifindex]
