"""``manetd check-config FILE...``: validate robot configurations without running.

Checks each file as ``manetd run`` would read it (every key, range and cross-field
rule; errors name the file, the key and the fix) and, unless ``--no-files``, every
file and folder it names as ``run`` would use them, with the error ``run`` would
give: the team key, the parts ``run`` builds before opening anything
(:func:`manetd.daemon.wiring.build_parts`: the EKF's map, the device backends), the
status socket's path (:func:`manetd.daemon.status.socket_path_problem`) and the serial
devices (a path that is there must be a character device; one that is not there
now is noted on the ``ok`` line, since a device may be plugged in later), and
``mesh.interface``, which ``run`` binds the beacon socket to (noted when absent now). Prints
one line per file; exit status 0 when every file is accepted, 2 otherwise.

A team key is a shared secret of at least 16 random bytes under the key-file rule
(:mod:`manetd.keys`: root:manetd, mode 0640, no symbolic link, no weak key); make one
per team with::

    install -d -m 750 -g manetd /etc/manetd && manetd keygen /etc/manetd/team.key

and copy the same file to every node. Never commit a real key.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import stat
import sys
from pathlib import Path
from typing import Any

from manetd.daemon.backends import NO_DEVICE
from manetd.daemon.config import DaemonConfig, load_config
from manetd.yamlconf import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="robot configuration (YAML)")
    parser.add_argument("--no-files", action="store_true",
                        help="check the configuration only, not the key files and devices it names")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON document instead: per file its path, ok, the problem "
                             "(null when accepted), node, kind and the devices not present now")


def summary(cfg: DaemonConfig) -> str:
    """One line: who this node is and what it drives."""
    hw = cfg.hardware
    dev = []
    if hw.base.backend != NO_DEVICE:
        dev.append(f"wheels {hw.base.backend} at {hw.base.url}")
    if hw.laser.backend != NO_DEVICE:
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
    from manetd.daemon.status import socket_path_problem
    from manetd.daemon.wiring import build_parts
    from manetd.net.beacons import TeamKeyError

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
        if part == NO_DEVICE or "://" in url:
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
    try:
        socket.if_nametoindex(cfg.mesh.interface)  # run binds the beacon socket to it
    except OSError:
        missing.append(f"interface {cfg.mesh.interface}")
    return None, missing


def check(path: str, with_files: bool) -> dict[str, Any]:
    """One file's verdict: ``path``, ``ok``, ``problem`` (the REJECTED text, None when
    accepted), ``node``, ``kind``, ``summary`` and ``missing`` (devices not present now)."""
    out: dict[str, Any] = {"path": path, "ok": False, "problem": None, "node": None, "kind": None,
                           "summary": None, "missing": []}
    try:
        cfg = load_config(path)
    except ConfigError as exc:
        out["problem"] = str(exc)
        return out
    out.update(node=cfg.node.id, kind=cfg.node.kind, summary=summary(cfg))
    if with_files:
        problem, out["missing"] = check_files(cfg)
        if problem is not None:
            out["problem"] = f"{path}: {problem}"
            return out
    out["ok"] = True
    return out


def run(args: argparse.Namespace) -> int:
    results = [check(path, not args.no_files) for path in args.files]
    if args.json:
        print(json.dumps({"files": results}, indent=2))
    for r in results if not args.json else []:
        if not r["ok"]:
            print(f"REJECTED {r['problem']}", file=sys.stderr)
            continue
        note = f" (not present now: {', '.join(r['missing'])})" if r["missing"] else ""
        print(f"ok {r['path']}: {r['summary']}{note}")
    return 0 if all(r["ok"] for r in results) else 2
