"""The ``manetd`` command: one subcommand per module that owns it.

Each subcommand lives in the module named in :data:`SUBCOMMANDS`, which provides
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported lazily, so
that a subcommand's dependencies load only when it is chosen.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from manetd.cli_common import add_version

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("manetd.sim.cli", "run a mission scenario in the in-process simulator"),
    "run": ("manetd.daemon.run_cli", "run the robot daemon (--config FILE)"),
    "report": ("manetd.telemetry.mission_report_cli",
               "metrics and plots of a real mission from the nodes' recordings"),
    "view": ("manetd.daemon.view_server", "the base's live team view: a page drawing every node's state"),
    "status": ("manetd.daemon.status_cli", "show a running daemon's state"),
    "check-config": ("manetd.daemon.config_cli", "validate a robot configuration file"),
    "keygen": ("manetd.daemon.keys_cli", "make a team or telemetry key file (root:manetd, mode 640)"),
    "routes": ("manetd.daemon.routes_cli", "print the routing view from the kernel table"),
    "links": ("manetd.daemon.links_cli",
              "per neighbour: routing daemon's link figures, beacon quality, distance"),
    "laser": ("manetd.hw.cli_laser", "bring-up: print a URG laser's VV/PP and scans"),
    "drive": ("manetd.hw.cli_drive", "bring-up: drive a Khepera III's wheels and print sensors"),
    "stop-wheels": ("manetd.daemon.stop_wheels_cli", "zero wheel speed on a robot whose daemon is gone"),
}


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    parser = argparse.ArgumentParser(
        prog="manetd", description="manetd: keep a moving agent connected to a base station "
                                   "through a mesh of robot relays (daemon, simulator and tools).",
        epilog="Run 'manetd COMMAND --help' for a command's options. A robot runs "
               "'manetd run --config FILE'; 'manetd sim "
               "configs/scenarios/corridor.yaml --out report' simulates a whole mission.")
    add_version(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    subs = {name: sub.add_parser(name, help=helptext, description=helptext)
            for name, (_, helptext) in SUBCOMMANDS.items()}
    return parser, subs


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser, subs = build_parser()
    if not args_list or args_list[0] not in SUBCOMMANDS:
        parser.parse_args(args_list)  # prints help / error for unknown commands
        parser.print_help()
        return 2
    name = args_list[0]
    if name == "run":  # before the daemon's imports (its memory: manetd.daemon.keepout)
        from manetd.daemon.keepout import keep_out

        keep_out()
    module = importlib.import_module(SUBCOMMANDS[name][0])
    module.add_arguments(subs[name])
    args = parser.parse_args(args_list)
    try:
        return int(module.run(args))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
