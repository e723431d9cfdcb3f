"""``manetd links [--json] [--socket PATH | --config FILE]``: per neighbour, the
routing daemon's own link figures (olsrd LQ, NLQ, ETX from jsoninfo; babeld rxcost,
txcost, cost from its local interface) beside the beacon-measured quality and the
distance, from a running daemon's status (its ``links`` key,
:mod:`manetd.daemon.linktable`).

The text form has one line on the routing daemon's figures (whether they come in),
then one row per neighbour; ``--json`` prints ``{"routing": {...}, "links": [...]}``
(``routing``: the status's ``parts.links`` with a ``summary`` line).
Exit status 0, 1 when the daemon cannot be reached, 2 on a bad configuration.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from typing import Any

from manetd.daemon.linktable import ROUTING_FIELDS, routing_state
from manetd.daemon.status_cli import add_socket_arguments, ask


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    add_socket_arguments(parser)


def _fmt(v: Any, spec: str) -> str:
    """A number as ``spec`` says (``-`` for anything else: absent, null, not a number)."""
    return format(float(v), spec) if type(v) in (int, float) else "-"


def _map(v: Any) -> Mapping[str, Any]:
    return v if isinstance(v, Mapping) else {}


def render(rows: Sequence[Mapping[str, Any]], state: str, daemon: str) -> str:
    """The table: neighbour, distance, beacon rx/tx/quality/ETX, the figures of the
    routing daemon ``daemon``, signal; ``state``: the line on the daemon's figures."""
    fields = ROUTING_FIELDS.get(daemon, ())
    head = ["neighbour", "dist_m", "rx", "tx", "quality", "etx"] + [f"{daemon}_{f}" for f in fields] + ["dBm"]
    table = [head]
    for r in rows:
        b, o = _map(r.get("beacon")), _map(r.get("routing"))
        table.append([str(r["id"]), _fmt(r.get("distance_m"), ".1f"), _fmt(b.get("rx"), ".2f"),
                      _fmt(b.get("tx"), ".2f"), _fmt(b.get("quality"), ".2f"), _fmt(b.get("etx"), ".2f")]
                     + [_fmt(o.get(f), ".3f" if f in ("lq", "nlq") else ".2f" if f == "etx" else ".0f")
                        for f in fields]
                     + [_fmt(r.get("signal_dbm"), ".0f")])
    widths = [max(len(row[i]) for row in table) for i in range(len(head))]
    lines = [f"routing daemon  {state}"]
    if len(table) == 1:
        return "\n".join([*lines, "no neighbours"])
    for row in table:
        cells = zip(row, widths, strict=True)
        lines.append("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(cells)))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    st = ask(args, "links")
    if isinstance(st, int):
        return st
    rows = st.get("links")
    rows = [r for r in rows if isinstance(r, Mapping) and "id" in r] if isinstance(rows, list) else []
    parts = st.get("parts")
    links_part = parts.get("links") if isinstance(parts, Mapping) else None
    links_part = links_part if isinstance(links_part, Mapping) else {}
    state = routing_state(links_part)
    if args.json:
        doc = {"routing": {**links_part, "summary": state}, "links": rows}
        print(json.dumps(doc, indent=2, sort_keys=True))
    else:
        print(render(rows, state, str(links_part.get("source", ""))))
    return 0
