"""``manetd routes [--json]``: the routing view read from the kernel table, once.

With ``--config FILE`` the roster, table and protocol come from the robot
configuration; otherwise from ``--table``, ``--protocol`` and ``--node NAME=ADDR``
options, and without any roster every host route's address names its node.
Exit status: 0; 1 if the table cannot be read, the configuration is wrong or ``--netns``
names no existing namespace (it is never created); 2 bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
from collections.abc import Mapping

from manetd.mission.messages import NodeId
from manetd.mission.routeview import RouteView
from manetd.net.netlink import dump_routes
from manetd.net.routes import RouteFilter, RouteTable

NETNS_RUN_DIR = "/run/netns"  # where `ip netns add` puts a named namespace
ANY_PROTOCOL = -1  # --protocol any: keep routes of every protocol


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--config", metavar="FILE", help="robot configuration (roster, table, protocol)")
    parser.add_argument("--table", type=int, default=None, help="kernel routing table (default 254)")
    parser.add_argument("--protocol", type=_protocol, default=None,
                        help="route protocol number to keep (babeld 42, olsrd its RtProto) or 'any' "
                             "(default 42)")
    parser.add_argument("--node", action="append", default=[], metavar="NAME=ADDR",
                        help="a roster entry (repeatable)")
    parser.add_argument("--netns", default=None,
                        help="read the table of this network namespace (one `ip netns list` shows)")


def _protocol(text: str) -> int:
    """``--protocol``: a route protocol number 0-255, or ``any`` (:data:`ANY_PROTOCOL`)."""
    if text == "any":
        return ANY_PROTOCOL
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a protocol number (0-255) or 'any'") from None
    if not 0 <= value <= 255:
        raise argparse.ArgumentTypeError(f"{text!r}: a route protocol number is 0-255")
    return value


def check_netns(name: str) -> None:
    """Raise ValueError unless ``name`` is an existing named namespace (``ip netns``: a file in
    /run/netns); pyroute2 would create a missing one."""
    if not name or "/" in name or name in (".", ".."):
        raise ValueError(f"--netns {name!r}: not a namespace name")
    if not os.path.exists(os.path.join(NETNS_RUN_DIR, name)):
        raise ValueError(f"--netns {name!r}: no such network namespace (see `ip netns list`)")


def _settings(args: argparse.Namespace) -> tuple[dict[str, NodeId] | None, RouteFilter, NodeId | None]:
    roster: dict[str, NodeId] | None = None
    table, protocol, self_id = 254, 42, None
    if args.config:
        from manetd.daemon.config import load_config

        cfg = load_config(args.config)
        roster = {addr: node for node, addr in cfg.team.roster.items()}
        table, protocol, self_id = cfg.mesh.routing.table, cfg.mesh.routing.protocol, cfg.node.id
    for item in args.node:
        name, sep, addr = item.partition("=")
        if not sep or not name or not addr:
            raise ValueError(f"--node {item!r}: expected NAME=ADDR")
        roster = roster or {}
        roster[addr] = name
    if args.table is not None:
        table = args.table
    proto: int | None = protocol
    if args.protocol is not None:
        proto = None if args.protocol == ANY_PROTOCOL else args.protocol
    return roster, RouteFilter(table=table, protocol=proto), self_id


async def read_view(roster: Mapping[str, NodeId] | None, flt: RouteFilter, self_id: NodeId | None,
                    netns: str | None = None) -> RouteView:
    """One dump of the kernel table -> view. Without ``roster``, addresses name the nodes."""
    entries = await dump_routes(netns=netns)
    if roster is None:
        roster = {a: a for e in entries if e.is_host and flt.accepts(e)
                  for a in (e.dst, e.gateway) if a is not None}
    table = RouteTable(roster, flt, self_id=self_id)
    table.reset(entries)
    return table.view()


def format_view(view: RouteView) -> str:
    """A table: destination, first hop, and whether it is a one-hop neighbour."""
    if not view.next_hop:
        return "no routes"
    rows = [("destination", "first hop", "")]
    rows += [(d, h, "neighbour" if d == h else "") for d, h in sorted(view.next_hop.items())]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    return "\n".join(f"{a.ljust(w0)}  {b.ljust(w1)}  {c}".rstrip() for a, b, c in rows)


def view_json(view: RouteView) -> str:
    return json.dumps({"next_hop": dict(sorted(view.next_hop.items())),
                       "neighbours": sorted(view.neighbours),
                       "reachable": sorted(view.reachable)}, indent=2)


def run(args: argparse.Namespace) -> int:
    try:
        roster, flt, self_id = _settings(args)
        if args.netns is not None:
            check_netns(args.netns)
    except ValueError as exc:  # ConfigError is a ValueError and names file, key and fix
        print(f"manetd routes: {exc}", file=sys.stderr)
        return 1
    try:
        view = asyncio.run(read_view(roster, flt, self_id, args.netns))
    except OSError as exc:
        print(f"manetd routes: cannot read the kernel routing table: {exc}", file=sys.stderr)
        return 1
    print(view_json(view) if args.json else format_view(view))
    return 0
