"""``manetd check-config FILE...``: validate robot configurations without running.

Checks each file as ``manetd run`` would read it (every key, range and cross-field
rule; errors name the file, the key and the fix) and, unless ``--no-files``, every
file and folder it names as ``run`` would use them, with the error ``run`` would
give: the team key, the parts ``run`` builds before opening anything
(:func:`manetd.daemon_wiring.build_parts`: the EKF's map, the device backends), the
status socket's path (:func:`manetd.status.socket_path_problem`) and the serial
devices (a path that is there must be a character device; one that is not there
now is noted on the ``ok`` line, since a device may be plugged in later). Prints
one line per file; exit status 0 when every file is accepted, 2 otherwise.

A team key is a shared secret of at least 16 random bytes under the key-file rule
(:mod:`manetd.keys`: root:manetd, mode 0640, no symbolic link, no weak key); make one
per team with::

    install -d -m 750 -g manetd /etc/manetd && manetd keygen /etc/manetd/team.key

and copy the same file to every node. Never commit a real key.
"""

from __future__ import annotations

import argparse
import os
import stat
import sys
from pathlib import Path

from manetd.config import DaemonConfig, load_config
from manetd.yamlconf import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="robot configuration (YAML)")
    parser.add_argument("--no-files", action="store_true",
                        help="check the configuration only, not the key files and devices it names")


def summary(cfg: DaemonConfig) -> str:
    """One line: who this node is and what it drives."""
    hw = cfg.hardware
    dev = []
    if hw.base.backend != "none":
        dev.append(f"wheels {hw.base.backend} at {hw.base.url}")
    if hw.laser.backend != "none":
        dev.append(f"laser {hw.laser.backend} at {hw.laser.url}")
    r = cfg.mesh.routing
    routes = (f"routes table {r.table} proto {r.protocol} ({r.daemon})" if r.source == "netlink"
              else "static routes")
    return (f"{cfg.node.id} ({cfg.node.kind}), {len(cfg.team.roster)} nodes, {routes}, "
            f"control {cfg.control.rate_hz:g} Hz, " + (", ".join(dev) or "no devices"))


def check_key(cfg: DaemonConfig) -> str | None:
    """The problem of the team key or of the telemetry key (when named), or None when
    both are usable: the one key-file rule (:mod:`manetd.keys`)."""
    from manetd.keys import KeyFileError, load_key

    for key, path, what in (("beacons.key_file", cfg.beacons.key_file, "team key"),
                            ("telemetry.key_file", cfg.telemetry.key_file, "telemetry key")):
        if not path:
            continue
        try:
            load_key(path, what)
        except KeyFileError as exc:
            return f"{key}: {exc}"
    return None


def check_files(cfg: DaemonConfig) -> tuple[str | None, list[str]]:
    """The first problem ``run`` would have with the files and folders ``cfg`` names
    (None: none), and the serial devices not present now."""
    from manetd.daemon_wiring import build_parts
    from manetd.net.beacons import TeamKeyError
    from manetd.status import socket_path_problem

    problem = check_key(cfg)
    if problem is not None:
        return problem, []
    try:
        build_parts(cfg)
    except (TeamKeyError, ValueError) as exc:
        return str(exc), []
    problem = socket_path_problem(Path(cfg.status.socket))
    if problem is not None:
        return f"status.socket: {problem}", []
    missing = []
    hw = cfg.hardware
    for key, part, url in (("hardware.base.url", hw.base.backend, hw.base.url),
                           ("hardware.laser.url", hw.laser.backend, hw.laser.url)):
        if part not in ("khepera3", "urg") or "://" in url:
            continue  # no device, or a pyserial URL handler (socket://, spy://)
        try:
            mode = os.stat(url).st_mode
        except FileNotFoundError:
            missing.append(url)
            continue
        except OSError as exc:
            return f"{key}: {url}: {exc.strerror}", []
        if not stat.S_ISCHR(mode):
            what = "a folder" if stat.S_ISDIR(mode) else "not a character device"
            return f"{key}: {url}: {what}, not a serial port (fix: name the device or a pty)", []
    return None, missing


def run(args: argparse.Namespace) -> int:
    bad = 0
    for path in args.files:
        try:
            cfg = load_config(path)
        except ConfigError as exc:
            print(f"REJECTED {exc}", file=sys.stderr)
            bad += 1
            continue
        missing: list[str] = []
        if not args.no_files:
            problem, missing = check_files(cfg)
            if problem is not None:
                print(f"REJECTED {path}: {problem}", file=sys.stderr)
                bad += 1
                continue
        note = f" (not present now: {', '.join(missing)})" if missing else ""
        print(f"ok {path}: {summary(cfg)}{note}")
    return 2 if bad else 0
