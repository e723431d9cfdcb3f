"""Kernel route entries -> :class:`~manetd.mission.routeview.RouteView` (sans-IO).

What the mesh routing daemons write into the kernel (as their sources and a
netlink dump show):

- babeld: table 254, protocol 42, kernel metric 0, ``type unreachable`` for
  infinite-metric routes, one-hop neighbour = host route with gateway == dst;
- olsrd: table 254, protocol = its configured ``RtProto``, flat metric 2,
  one-hop neighbour = host route with gateway == dst.

Only host routes (/32 for IPv4, /128 for IPv6) whose destination is a roster
address count. A route says "destination node D is reachable, first hop G"; G is
the roster node owning the gateway address, or D itself for a one-hop route
(gateway == destination, or an onlink host route without gateway). A route whose
gateway is not a roster address gives no usable first hop and is ignored.

The roster maps *addresses* to nodes, so a node may have several: its node
address, and every address its neighbours' routes may name as gateway. With
babeld that is the node address alone when each node announces the address of
its mesh interface (gateway == destination); when nodes announce another address
(a loopback /32), babeld's next hop is the neighbour's interface address, and
for IPv6 always its link-local address: list those too.

When several routes lead to the same node (IPv4 and IPv6, or two addresses), the
one the kernel would prefer wins: lowest ``priority`` (metric), then IPv4 before
IPv6, then the lowest address, so the result does not depend on dump order.

Nothing here opens a socket: :mod:`manetd.net.netlink` feeds pyroute2 messages in
through :func:`entry_from_netlink`, tests feed :class:`RouteEntry` lists.
"""

from __future__ import annotations

import ipaddress
import logging
import socket
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from manetd.mission.messages import NodeId
from manetd.mission.routeview import RouteView

log = logging.getLogger(__name__)

AF_INET = int(socket.AF_INET)
AF_INET6 = int(socket.AF_INET6)

RTM_NEWROUTE = 24
"""Netlink message type of an added or replaced route."""
RTM_DELROUTE = 25
"""Netlink message type of a deleted route."""

RTN_UNICAST = 1
RTN_LOCAL = 2
RTN_BROADCAST = 3
RTN_ANYCAST = 4
RTN_MULTICAST = 5
RTN_BLACKHOLE = 6
RTN_UNREACHABLE = 7
RTN_PROHIBIT = 8
RTN_THROW = 9

RT_TABLE_MAIN = 254
RTPROT_BOOT = 3
"""What ``ip route add`` without ``proto`` and olsrd with ``RtProto 0`` write."""
RTPROT_BABEL = 42

RTNH_F_ONLINK = 4
"""``rtm_flags`` / next-hop flag: the gateway is on link (``ip route ... onlink``)."""

_HOST_LEN: dict[int, int] = {AF_INET: 32, AF_INET6: 128}


@dataclass(frozen=True, slots=True)
class RouteEntry:
    """One kernel route, reduced to what the routing view needs.

    ``dst`` is the destination address without prefix length (``"10.0.0.2"``,
    ``"fd00::2"``), ``dst_len`` its prefix length in bits; ``gateway`` the next-hop
    address or None; ``oif`` the output interface index; ``table``, ``protocol``,
    ``type`` (``RTN_*``) and ``family`` (``AF_INET``/``AF_INET6``) as in ``rtmsg``;
    ``priority`` the kernel metric (None when absent); ``onlink`` the RTNH_F_ONLINK flag.
    """

    dst: str
    dst_len: int
    gateway: str | None
    oif: int | None
    table: int
    protocol: int
    type: int
    family: int
    priority: int | None
    onlink: bool

    @property
    def is_host(self) -> bool:
        """True for a host route (/32 IPv4, /128 IPv6)."""
        return _HOST_LEN.get(self.family) == self.dst_len

    @property
    def key(self) -> tuple[int, int, str, int, int]:
        """What identifies the route in the kernel: a newer route with the same key replaces it."""
        return (self.family, self.table, self.dst, self.dst_len, self.priority or 0)


@dataclass(frozen=True)
class RouteFilter:
    """Which routes belong to the mesh routing daemon.

    ``table``: routing table id (254 = main). ``protocol``: rtm_protocol to keep
    (42 = babeld; for olsrd its configured ``RtProto``), or None for any protocol.
    """

    table: int = RT_TABLE_MAIN
    protocol: int | None = RTPROT_BABEL

    def accepts(self, entry: RouteEntry) -> bool:
        """True if ``entry`` is a usable route of the mesh daemon (unicast, table, protocol)."""
        return (entry.type == RTN_UNICAST and entry.table == self.table
                and (self.protocol is None or entry.protocol == self.protocol))


@dataclass(frozen=True, slots=True)
class RouteEvent:
    """A route added/replaced (``op`` = RTM_NEWROUTE) or deleted (RTM_DELROUTE)."""

    op: int
    entry: RouteEntry


def normalize_address(addr: str) -> str:
    """Canonical text form of an IPv4/IPv6 address (zone ``%eth0`` dropped); ValueError if invalid."""
    return str(ipaddress.ip_address(addr.split("%", 1)[0]))


def normalize_roster(roster: Mapping[str, NodeId]) -> dict[str, NodeId]:
    """``roster`` (address -> node) with canonical address keys; ValueError names a bad address."""
    out: dict[str, NodeId] = {}
    for addr, node in roster.items():
        try:
            out[normalize_address(addr)] = node
        except ValueError as exc:
            raise ValueError(f"roster address {addr!r} of node {node!r} is not an IP address") from exc
    return out


def roster_by_address(team: Mapping[NodeId, str | Iterable[str]]) -> dict[str, NodeId]:
    """A team roster (node -> address, or node -> addresses) turned around: canonical address -> node.

    Raises ValueError naming the node for an invalid address, and both nodes for an
    address given to two of them.
    """
    out: dict[str, NodeId] = {}
    for node, addrs in team.items():
        for addr in [addrs] if isinstance(addrs, str) else addrs:
            try:
                canon = normalize_address(addr)
            except ValueError:
                raise ValueError(f"node {node!r}: {addr!r} is not an IP address") from None
            other = out.setdefault(canon, node)
            if other != node:
                raise ValueError(f"address {canon} is given to both {other!r} and {node!r}")
    return out


def _first_hop(entry: RouteEntry, roster: Mapping[str, NodeId]) -> tuple[NodeId, NodeId] | None:
    dest = roster.get(entry.dst)
    if dest is None:
        return None
    if entry.gateway is None or entry.gateway == entry.dst:
        return (dest, dest)
    hop = roster.get(entry.gateway)
    if hop is None:
        return None
    return (dest, hop)


def _rank(entry: RouteEntry) -> tuple[int, int, str]:
    return (entry.priority or 0, 0 if entry.family == AF_INET else 1, entry.dst)


def route_view(entries: Iterable[RouteEntry], roster: Mapping[str, NodeId], flt: RouteFilter,
               *, self_id: NodeId | None = None) -> RouteView:
    """The routing view of ``entries``.

    ``roster`` maps canonical addresses (see :func:`normalize_roster`) to node ids;
    ``flt`` selects the mesh daemon's routes; routes to ``self_id`` are ignored.
    """
    best: dict[NodeId, tuple[tuple[int, int, str], NodeId]] = {}
    for e in entries:
        if not (e.is_host and flt.accepts(e)):
            continue
        pair = _first_hop(e, roster)
        if pair is None or pair[0] == self_id:
            continue
        dest, hop = pair
        rank = _rank(e)
        cur = best.get(dest)
        if cur is None or rank < cur[0]:
            best[dest] = (rank, hop)
    return RouteView({d: h for d, (_, h) in sorted(best.items())})


class RouteTable:
    """Incremental route state: a dump (:meth:`reset` + :meth:`apply`) then events.

    Keeps only the routes that can matter (accepted by ``flt``, host routes to a
    roster address), so its size is bounded by the roster, whatever the kernel
    table holds. :meth:`view` is cached until the next change.
    """

    def __init__(self, roster: Mapping[str, NodeId], flt: RouteFilter,
                 *, self_id: NodeId | None = None) -> None:
        self.roster = normalize_roster(roster)
        self.flt = flt
        self.self_id = self_id
        self._routes: dict[tuple[int, int, str, int, int], RouteEntry] = {}
        self._view: RouteView | None = RouteView()

    def _relevant(self, e: RouteEntry) -> bool:
        return e.is_host and e.table == self.flt.table and e.dst in self.roster

    def reset(self, entries: Iterable[RouteEntry] = ()) -> None:
        """Forget every route (before a full re-dump), then add ``entries``."""
        self._routes.clear()
        self._view = None
        for e in entries:
            self.apply(RouteEvent(RTM_NEWROUTE, e))

    def apply(self, event: RouteEvent) -> bool:
        """Apply one route event; True if the stored state changed."""
        e = event.entry
        if not self._relevant(e):
            return False
        if event.op == RTM_NEWROUTE:
            # A replaced route (same key) may turn unreachable or change protocol:
            # it replaces the old entry; the filter applies when the view is built.
            if self._routes.get(e.key) == e:
                return False
            self._routes[e.key] = e
        elif event.op == RTM_DELROUTE:
            if self._routes.pop(e.key, None) is None:
                return False
        else:
            return False
        self._view = None
        return True

    def entries(self) -> list[RouteEntry]:
        """The stored relevant routes."""
        return list(self._routes.values())

    def view(self) -> RouteView:
        """The current routing view."""
        if self._view is None:
            self._view = route_view(self._routes.values(), self.roster, self.flt, self_id=self.self_id)
        return self._view


# --- pyroute2 messages -------------------------------------------------------------


def _attr(msg: Any, name: str) -> Any:
    get_attr = getattr(msg, "get_attr", None)
    if callable(get_attr):
        return get_attr(name)
    attrs = msg.get("attrs") if isinstance(msg, Mapping) else None
    for item in attrs or ():
        if isinstance(item, list | tuple) and len(item) >= 2 and item[0] == name:
            return item[1]
    return None


def _int(value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"expected an integer in [{lo}, {hi}], got {value!r}")
    return value


def _gateway(msg: Any) -> str | None:
    gw = _attr(msg, "RTA_GATEWAY")
    if gw is None:
        via = _attr(msg, "RTA_VIA")  # IPv4 route via an IPv6 next hop (RFC 5549)
        if via is not None:
            gw = via.get("addr") if isinstance(via, Mapping) else _attr(via, "addr")
    if gw is None:
        multipath = _attr(msg, "RTA_MULTIPATH")
        if multipath:  # mesh daemons do not write these; take the first next hop
            gw = _attr(multipath[0], "RTA_GATEWAY")
    return None if gw is None else normalize_address(str(gw))


def entry_from_netlink(msg: Any) -> RouteEntry | None:
    """A pyroute2 ``rtmsg`` (or a dict shaped like one) -> :class:`RouteEntry`.

    Returns None, and logs at debug, for anything that is not a well-formed
    IPv4/IPv6 route message. Never raises.
    """
    try:
        family = _int(msg["family"], 0, 255)
        if family not in _HOST_LEN:
            return None
        dst_len = _int(msg["dst_len"], 0, _HOST_LEN[family])
        dst_raw = _attr(msg, "RTA_DST")
        if dst_raw is None:
            dst = "0.0.0.0" if family == AF_INET else "::"
        else:
            dst = normalize_address(str(dst_raw))
        if (":" in dst) != (family == AF_INET6):
            raise ValueError(f"destination {dst} does not match family {family}")
        table_attr = _attr(msg, "RTA_TABLE")
        table = _int(table_attr if table_attr is not None else msg["table"], 0, 2**32 - 1)
        oif = _attr(msg, "RTA_OIF")
        prio = _attr(msg, "RTA_PRIORITY")
        flags = msg.get("flags", 0) if isinstance(msg, Mapping) or hasattr(msg, "get") else 0
        return RouteEntry(
            dst=dst, dst_len=dst_len, gateway=_gateway(msg),
            oif=None if oif is None else _int(oif, 0, 2**32 - 1),
            table=table,
            protocol=_int(msg["proto"], 0, 255),
            type=_int(msg["type"], 0, 255),
            family=family,
            priority=None if prio is None else _int(prio, 0, 2**32 - 1),
            onlink=bool(_int(flags or 0, 0, 2**32 - 1) & RTNH_F_ONLINK),
        )
    except Exception as exc:  # hostile or unexpected message shapes: never raise
        log.debug("route message ignored: %s", exc)
        return None


def event_from_netlink(msg: Any) -> RouteEvent | None:
    """A pyroute2 route event (RTM_NEWROUTE / RTM_DELROUTE) -> :class:`RouteEvent`, or None."""
    try:
        header = msg["header"]
        op = header["type"]
    except Exception:
        return None
    if op not in (RTM_NEWROUTE, RTM_DELROUTE):
        return None
    entry = entry_from_netlink(msg)
    return None if entry is None else RouteEvent(op, entry)
