"""``manetd run --config FILE``: the robot daemon in the foreground (systemd runs it).

Exit status: 0 after SIGTERM/SIGINT (wheels stopped, everything closed); 2 for a
configuration or team-key error (the message names file, key and fix); 1 when a
port or socket would not open.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import logging
import os
import signal
import sys

from manetd.daemon.config import DaemonConfig, load_config
from manetd.yamlconf import ConfigError

log = logging.getLogger("manetd")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", "-c", required=True, metavar="FILE", help="robot configuration (YAML)")
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"],
                        help="log level of manetd's own messages (default: info: role, path, "
                             "neighbour, route and help changes, the laser and drive connecting)")
    parser.add_argument("--log-libs", action="store_true",
                        help="give the libraries' loggers (pyroute2, asyncio, ...) --log-level "
                             "too; without it they log warnings and errors only")


def setup_logging(level: str, libs: bool = False) -> None:
    """Log to stderr: the ``manetd`` loggers at ``level``, every other logger (the
    libraries') at WARNING or above unless ``libs``."""
    # under systemd (JOURNAL_STREAM set) the journal adds the time stamps
    fmt = "%(levelname)s %(name)s: %(message)s" if os.environ.get("JOURNAL_STREAM") else \
        "%(asctime)s %(levelname)s %(name)s: %(message)s"
    own = getattr(logging, level.upper())
    logging.basicConfig(format=fmt, stream=sys.stderr)
    logging.getLogger().setLevel(own if libs else max(own, logging.WARNING))
    logging.getLogger("manetd").setLevel(own)


async def serve(cfg: DaemonConfig) -> int:
    """Run the daemon for ``cfg`` until SIGTERM/SIGINT; the process exit status."""
    from manetd.daemon.core import Daemon, DaemonError
    from manetd.daemon.sdnotify import Notifier
    from manetd.daemon.wiring import build_parts
    from manetd.net.beacons import TeamKeyError

    try:
        parts = build_parts(cfg)
    except (TeamKeyError, ValueError) as exc:
        print(f"manetd: {exc}", file=sys.stderr)
        return 2
    # The laser reader and the serial worker are threads: make one that holds the
    # GIL hand it over within 0.5 ms (default 5 ms) when the control tick is due.
    sys.setswitchinterval(cfg.control.gil_switch_interval_s)
    daemon = Daemon(cfg, parts, Notifier())
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    try:
        try:
            await daemon.start()
        except DaemonError as exc:
            log.error("%s", exc)
            return 1
        # everything allocated at start-up (modules, drivers, numpy) lives as long as
        # the process: keep it out of the collector's full passes (shorter GC pauses)
        gc.freeze()
        stopped = asyncio.ensure_future(stop.wait())
        closed = asyncio.ensure_future(daemon.wait_closed())
        await asyncio.wait({stopped, closed}, return_when=asyncio.FIRST_COMPLETED)
        stopped.cancel()
        closed.cancel()
        log.info("stopping")
        await daemon.close()
        return 0
    finally:
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.remove_signal_handler(sig)


def run(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, args.log_libs)
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"manetd: {exc}", file=sys.stderr)
        return 2
    return asyncio.run(serve(cfg))
