"""``manetd routes [--json]``: the routing view read from the kernel table, once.

With ``--config FILE`` the roster, table and protocol come from the robot
configuration; otherwise from ``--table``, ``--protocol`` and ``--node NAME=ADDR``
options, and without any roster every host route's address names its node.
Exit status: 0, or 1 if the table cannot be read or the configuration is wrong.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from collections.abc import Mapping

from manetd.mission.messages import NodeId
from manetd.net.netlink import dump_routes
from manetd.net.routes import RouteFilter, RouteTable
from manetd.net.routeview import RouteView


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--config", metavar="FILE", help="robot configuration (roster, table, protocol)")
    parser.add_argument("--table", type=int, default=None, help="kernel routing table (default 254)")
    parser.add_argument("--protocol", default=None,
                        help="route protocol number to keep (babeld 42, olsrd its RtProto) or 'any' "
                             "(default 42)")
    parser.add_argument("--node", action="append", default=[], metavar="NAME=ADDR",
                        help="a roster entry (repeatable)")
    parser.add_argument("--netns", default=None, help="read the table of this network namespace")


def _settings(args: argparse.Namespace) -> tuple[dict[str, NodeId] | None, RouteFilter, NodeId | None]:
    roster: dict[str, NodeId] | None = None
    table, protocol, self_id = 254, 42, None
    if args.config:
        from manetd.config import load_config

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
        proto = None if args.protocol == "any" else int(args.protocol)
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
