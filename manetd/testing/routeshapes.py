"""Route entries shaped as babeld and olsrd write them (see :mod:`manetd.net.routes`).

For tests (with :class:`~manetd.testing.fake_routes.FakeRouteSource`): each
function returns what a netlink dump shows for one route of that daemon.
"""

from __future__ import annotations

import ipaddress

from manetd.net.routes import (
    AF_INET,
    AF_INET6,
    RT_TABLE_MAIN,
    RTN_UNICAST,
    RTN_UNREACHABLE,
    RTPROT_BABEL,
    RouteEntry,
)


def _family(addr: str) -> tuple[str, int, int]:
    ip = ipaddress.ip_address(addr)
    return (str(ip), AF_INET if ip.version == 4 else AF_INET6, 32 if ip.version == 4 else 128)


def babeld_route(dst: str, via: str, oif: int = 2, *, table: int = RT_TABLE_MAIN) -> RouteEntry:
    """babeld's route to host ``dst`` through next hop ``via``.

    As babeld 1.12 writes them (seen with ``ip route`` in namespaces): protocol 42,
    ``onlink``, kernel metric 0 for IPv4, 1024 for IPv6. The next hop is the
    neighbour's address on the link: its node address when nodes announce the
    address of their mesh interface (then ``via == dst`` for a one-hop neighbour),
    else its interface address; for IPv6 its link-local address (``fe80::...``).
    """
    d, fam, plen = _family(dst)
    return RouteEntry(dst=d, dst_len=plen, gateway=_family(via)[0], oif=oif, table=table,
                      protocol=RTPROT_BABEL, type=RTN_UNICAST, family=fam,
                      priority=None if fam == AF_INET else 1024, onlink=True)


def babeld_unreachable(dst: str, *, table: int = RT_TABLE_MAIN) -> RouteEntry:
    """babeld's infinite-metric route (``type unreachable``, no gateway): not a route."""
    d, fam, plen = _family(dst)
    return RouteEntry(dst=d, dst_len=plen, gateway=None, oif=1, table=table, protocol=RTPROT_BABEL,
                      type=RTN_UNREACHABLE, family=fam, priority=None if fam == AF_INET else 1024,
                      onlink=False)


def olsrd_route(dst: str, via: str, oif: int = 2, *, rt_proto: int = 100, table: int = RT_TABLE_MAIN,
                metric: int = 2) -> RouteEntry:
    """olsrd's route to host ``dst`` through ``via``.

    As olsrd pre-0.9.9 writes them with ``configs/olsrd.conf`` (seen with ``ip route``
    and netlink in namespaces, ``tests/net/test_net_olsrd.py``): protocol ``RtProto``
    (100; ``RtProto 0`` would be boot, 3), table ``RtTable`` (254), ``FIBMetric
    "flat"`` metric 2 whatever the hop count, ``onlink`` for every route, one hop
    (gateway == destination) or more (gateway = the first hop):
    ``10.77.0.1 via 10.77.0.2 dev mesh0 proto 100 metric 2 onlink``.
    """
    d, fam, plen = _family(dst)
    return RouteEntry(dst=d, dst_len=plen, gateway=_family(via)[0], oif=oif, table=table, protocol=rt_proto,
                      type=RTN_UNICAST, family=fam, priority=metric, onlink=True)


def connected_route(prefix: str, oif: int = 2) -> RouteEntry:
    """The kernel's own subnet route of an interface address (protocol kernel, 2)."""
    net = ipaddress.ip_network(prefix, strict=False)
    fam = AF_INET if net.version == 4 else AF_INET6
    return RouteEntry(dst=str(net.network_address), dst_len=net.prefixlen, gateway=None, oif=oif,
                      table=RT_TABLE_MAIN, protocol=2, type=RTN_UNICAST, family=fam,
                      priority=None if fam == AF_INET else 256, onlink=False)
