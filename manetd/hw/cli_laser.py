"""``manetd laser PORT [--scans N] [--json]``: bring-up of a Hokuyo URG.

Prints the sensor's VV and PP fields, then N scans. With ``--json`` every output
is one JSON object per line: first ``{"vv": {...}, "pp": {...}}``, then per scan
``{"seq", "timestamp_ms", "sensor_time_s", "host_time_s", "ranges_m", "error_codes"}``
where ``ranges_m`` has ``null`` at error codes and ``error_codes`` maps the value's
index to the sensor's code. ``--fake`` runs a fake sensor in-process instead of PORT.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from manetd.hw.cli_port import run_on_port
from manetd.hw.scip import RANGE_ERROR_CODES
from manetd.hw.urg import UrgDriver, UrgError
from manetd.hw.urg_records import Scan


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("port", nargs="?", help="serial port or pyserial URL (/dev/ttyACM0)")
    parser.add_argument("--scans", type=int, default=1, metavar="N", help="scans to print (1)")
    parser.add_argument("--json", action="store_true", help="JSON lines")
    parser.add_argument("--fake", action="store_true", help="use an in-process fake sensor")
    parser.add_argument("--timeout", type=float, default=5.0, metavar="S",
                        help="give up when no scan came for S seconds (5)")


def scan_json(s: Scan) -> dict[str, object]:
    codes = {str(i): int(c) for i, c in enumerate(s.error_codes.tolist()) if c >= 0}
    return {"seq": s.seq, "timestamp_ms": s.timestamp_ms,
            "sensor_time_s": round(s.sensor_time_s, 3), "host_time_s": round(s.host_time_s, 6),
            "ranges_m": [None if math.isnan(r) else r for r in s.ranges_m.tolist()],
            "error_codes": codes}


def scan_text(s: Scan) -> str:
    valid = s.valid
    codes, counts = np.unique(s.error_codes[~valid], return_counts=True)
    errs = ", ".join(f"{c} ({RANGE_ERROR_CODES.get(int(c), 'others')}) x{n}"
                     for c, n in zip(codes.tolist(), counts.tolist(), strict=True)) or "none"
    if valid.any():
        i = int(np.nanargmin(s.ranges_m))
        near = f"nearest {s.ranges_m[i]:.3f} m at {math.degrees(s.angles_rad[i]):+.1f} deg"
    else:
        near = "no valid return"
    return (f"scan {s.seq}: t={s.timestamp_ms} ms, {s.ranges_m.size} values, "
            f"{int(valid.sum())} valid, {near}; error codes: {errs}")


def run(args: argparse.Namespace) -> int:
    if args.scans < 0:
        print("manetd laser: --scans must be >= 0", file=sys.stderr)
        return 2
    from manetd.hw.fake_urg import FakeUrg

    return run_on_port(args.port, args.fake, FakeUrg, UrgDriver, lambda d: _print_scans(d, args),
                       "manetd laser")


def _print_scans(d: UrgDriver, args: argparse.Namespace) -> int:
    """Print the sensor's fields, then ``args.scans`` scans; the exit status."""
    try:
        info = d.connect()
        if args.json:
            print(json.dumps({"vv": info.version, "pp": info.raw_params}), flush=True)
        else:
            for k, v in info.version.items():
                print(f"VV {k}: {v}")
            for k, v in info.raw_params.items():
                print(f"PP {k}: {v}")
            p = info.params
            print(f"steps {p.amin}..{p.amax} ({p.steps}), front {p.afrt}, "
                  f"{p.angle_rad(p.amin):+.3f}..{p.angle_rad(p.amax):+.3f} rad, "
                  f"range {p.dmin_m}..{p.dmax_m} m, {p.scan_rpm} rpm", flush=True)
        if args.scans:
            d.start_streaming()
        got = 0
        last = time.monotonic()
        while got < args.scans:
            scans = d.poll()
            if scans:
                last = time.monotonic()
            elif time.monotonic() - last > args.timeout:
                print(f"manetd laser: no scan for {args.timeout} s", file=sys.stderr)
                return 1
            for s in scans[: args.scans - got]:
                print(json.dumps(scan_json(s)) if args.json else scan_text(s), flush=True)
                got += 1
        if d.stats.checksum_errors or d.stats.garbage_replies or d.stats.bad_scans:
            print(f"manetd laser: dropped replies: {d.stats}", file=sys.stderr)
        return 0
    except UrgError as exc:
        print(f"manetd laser: {exc}", file=sys.stderr)
        return 1
