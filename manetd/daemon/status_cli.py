"""``manetd status [--json] [--socket PATH]``: a running daemon's state.

Asks the daemon's status socket (default from ``--config`` or
``/run/manetd/status.sock``) and prints a summary: role, pose, neighbours, path,
loop statistics, rejected packets. ``--json`` prints the daemon's answer as is.
Exit status 0, or 1 when the daemon cannot be reached.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping
from typing import Any

from manetd.daemon.status import DEFAULT_STATUS_SOCKET, StatusError
from manetd.daemon.status_query import query_status


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the raw JSON answer")
    add_socket_arguments(parser)


def add_socket_arguments(parser: argparse.ArgumentParser) -> None:
    """``--socket`` or ``--config`` (one of them: argparse refuses both, exit 2) and
    ``--timeout``: where and how long to ask (also ``manetd links``)."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--socket", metavar="PATH",
                       help=f"status socket (default {DEFAULT_STATUS_SOCKET}; not with --config)")
    where.add_argument("--config", "-c", metavar="FILE",
                       help="take the socket path from this configuration (not with --socket)")
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the answer")


def _ms(v: Any) -> str:
    return f"{v * 1e3:.2f} ms" if isinstance(v, int | float) else "-"


def render(st: Mapping[str, Any]) -> str:
    """Human summary of a status answer."""
    if "error" in st and "node" not in st:
        return f"error: {st['error']}"
    pose = st.get("pose") or {}
    path = st.get("path") or {}
    loop = st.get("loop") or {}
    nominal = 1.0 / loop["period_s"] if loop.get("period_s") else 0.0
    lines = [
        f"node        {st.get('node')} ({st.get('kind')}), role {st.get('role')}, "
        f"{'healthy' if st.get('healthy') else 'UNHEALTHY'}, up {st.get('uptime_s', 0):.0f} s",
        f"pose        x {pose.get('x_m', 0):.3f} m  y {pose.get('y_m', 0):.3f} m  "
        f"theta {pose.get('theta_rad', 0):.3f} rad",
        f"neighbours  {', '.join(st.get('neighbours') or []) or '-'}",
        f"path        {'on path' if path.get('on_path') else 'off path'}: predecessor "
        f"{path.get('predecessor') or '-'}, successor {path.get('successor') or '-'}; first hop to base "
        f"{path.get('hop_to_base') or '-'}, to agent {path.get('hop_to_agent') or '-'}",
        f"laser       {st.get('laser')}, {st.get('driving')} (blind policy {st.get('blind_policy')})",
        f"loop        {loop.get('rate_hz', 0):.2f} Hz of {nominal:g},"
        f" period error p50 {_ms(loop.get('period_error_p50_s'))} p99 {_ms(loop.get('period_error_p99_s'))},"
        f" overruns {loop.get('overruns', 0)}, skipped {loop.get('skipped', 0)}",
    ]
    lines += _device_lines(st.get("parts") or {})
    rejected = st.get("rejected") or {}
    lines.append("rejected    " + (", ".join(f"{k} {v}" for k, v in sorted(rejected.items())) or "none"))
    errors = st.get("errors") or {}
    if errors or st.get("task_failures"):
        lines.append("errors      " + ", ".join(f"{k} {v}" for k, v in sorted(errors.items())))
        for name, why in (st.get("task_failures") or {}).items():
            lines.append(f"failed task {name}: {why}")
    return "\n".join(lines)


def _device_lines(parts: Mapping[str, Any]) -> list[str]:
    """The battery and the serial links' figures of the wheels' and laser's parts."""
    out = []
    w = parts.get("wheels")
    if isinstance(w, dict) and "commands" in w:
        b = w.get("battery")
        bat = (f"battery {b['voltage_v']:.2f} V {b['percent']:.0f} %" if isinstance(b, dict)
               else "battery unknown")
        out.append(f"wheels      {bat}; serial: commands {w['commands']}, timeouts {w.get('timeouts', 0)},"
                   f" protocol errors {w.get('protocol_errors', 0)}, failures {w.get('failures', 0)}")
    la = parts.get("laser")
    if isinstance(la, dict) and "scans" in la:
        out.append(f"laser link  {la.get('state')}, {la.get('scan_rate_hz', 0.0):.1f} scans/s;"
                   f" serial: scans {la['scans']}, checksum errors {la.get('checksum_errors', 0)},"
                   f" stalls {la.get('stalls', 0)}, disconnects {la.get('disconnects', 0)}")
    return out


def ask(args: argparse.Namespace, command: str) -> dict[str, Any] | int:
    """The daemon's answer for the socket that ``args`` name, or the exit status after
    printing why there is none (2: bad configuration, 1: no answer)."""
    path = args.socket
    if path is None and args.config:
        from manetd.daemon.config import load_config
        from manetd.yamlconf import ConfigError

        try:
            path = load_config(args.config).status.socket
        except ConfigError as exc:
            print(f"manetd {command}: {exc}", file=sys.stderr)
            return 2
    try:
        return query_status(path or DEFAULT_STATUS_SOCKET, args.timeout)
    except StatusError as exc:
        print(f"manetd {command}: {exc}", file=sys.stderr)
        return 1


def run(args: argparse.Namespace) -> int:
    st = ask(args, "status")
    if isinstance(st, int):
        return st
    print(json.dumps(st, indent=2, sort_keys=True) if args.json else render(st))
    return 0
