"""``manetd drive PORT --speed LEFT,RIGHT --seconds S [--json]``: bring-up of a
Khepera III.

Drives the wheels at LEFT and RIGHT m/s for S seconds (commands refreshed at
``--rate`` Hz, so the motor watchdog does not stop them), printing odometry, IR,
ultrasound and battery at each step; stops the wheels at the end, on Ctrl-C (and says
so; exit 130) and on error. Speeds above the robot's ``max_wheel_speed_mps`` are scaled
down together, and stderr says to what. ``--json``: one JSON object per line.
``--fake`` runs a fake robot in-process.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from manetd.fixedrate import FixedRate
from manetd.hw.cli_port import run_on_port
from manetd.hw.khepera import KheperaDriver, saturate
from manetd.hw.khepera_codec import KheperaError


def _speeds(text: str) -> tuple[float, float]:
    try:
        left, right = (float(x) for x in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not LEFT,RIGHT in m/s (e.g. 0.05,0.05)") from exc
    if not (math.isfinite(left) and math.isfinite(right)):
        raise argparse.ArgumentTypeError("speeds must be finite numbers (m/s)")
    return left, right


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("port", nargs="?", help="serial port or pyserial URL")
    parser.add_argument("--speed", type=_speeds, default=(0.0, 0.0), metavar="LEFT,RIGHT",
                        help="wheel speeds in m/s (0,0)")
    parser.add_argument("--seconds", type=float, default=1.0, metavar="S", help="duration (1 s)")
    parser.add_argument("--rate", type=float, default=5.0, metavar="HZ",
                        help="command and print rate (5 Hz)")
    parser.add_argument("--json", action="store_true", help="JSON lines")
    parser.add_argument("--fake", action="store_true", help="use an in-process fake robot")


def _sample(d: KheperaDriver, t: float) -> dict[str, object]:
    pose = d.update_odometry()
    ir = d.read_ir()
    us = d.read_ultrasound(3)
    bat = d.read_battery()
    return {"t_s": round(t, 3),
            "odometry": {"x_m": round(pose.x_m, 5), "y_m": round(pose.y_m, 5),
                         "theta_rad": round(pose.theta_rad, 5)},
            "ir": ir.by_name(),
            "ultrasound_front_m": None if math.isinf(us.nearest_m) else us.nearest_m,
            "battery": {"voltage_v": bat.voltage_v, "current_a": bat.current_a,
                        "percent": bat.percent, "temperature_c": bat.temperature_c}}


def _text(s: dict[str, object]) -> str:
    o = s["odometry"]
    b = s["battery"]
    assert isinstance(o, dict) and isinstance(b, dict) and isinstance(s["ir"], dict)
    ir = " ".join(f"{v}" for v in s["ir"].values())
    us = s["ultrasound_front_m"]
    return (f"t={s['t_s']:.2f} s  x={o['x_m']:+.4f} m y={o['y_m']:+.4f} m "
            f"th={o['theta_rad']:+.4f} rad  IR [{ir}]  US front "
            f"{'-' if us is None else f'{us:.2f} m'}  battery {b['voltage_v']:.2f} V "
            f"{b['percent']:.0f}%")


def run(args: argparse.Namespace) -> int:
    if args.seconds < 0 or args.rate <= 0:
        print("manetd drive: --seconds must be >= 0 and --rate > 0", file=sys.stderr)
        return 2
    from manetd.hw.fake_khepera import FakeKhepera

    status = run_on_port(args.port, args.fake, FakeKhepera, KheperaDriver,
                         lambda d: _drive(d, args), "manetd drive")
    if status == _INTERRUPTED:  # said once the driver has closed (zero speed first)
        print("manetd drive: interrupted: wheels stopped (speed 0 sent), port closed",
              file=sys.stderr, flush=True)
    return status


_INTERRUPTED = 130
"""Exit status on Ctrl-C."""


def _drive(d: KheperaDriver, args: argparse.Namespace) -> int:
    """Drive ``args.speed`` for ``args.seconds``, printing samples; the exit status."""
    try:
        fw = d.connect()
        if not args.json:
            print(f"Khepera III firmware {fw[0]}.{fw[1]}: {d.speed_units_per_mps:.0f} speed units "
                  f"per m/s, {d.m_per_count * 1000:.5f} mm per count", flush=True)
        left, right = args.speed
        _say_clamp(left, right, d.config.max_wheel_speed_mps)
        t0 = time.monotonic()
        samples = FixedRate(1.0 / args.rate, t0)
        while True:
            now = time.monotonic()
            done = now - t0 >= args.seconds
            if done:
                d.stop()
            else:
                d.set_speeds(left, right)
            s = _sample(d, now - t0)
            print(json.dumps(s) if args.json else _text(s), flush=True)
            if done:
                break
            nxt = samples.next_after()
            time.sleep(max(0.0, min(nxt, t0 + args.seconds) - time.monotonic()))
        return 0
    except KheperaError as exc:
        print(f"manetd drive: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return _INTERRUPTED


def _say_clamp(left_mps: float, right_mps: float, max_mps: float) -> None:
    """On stderr, when the driver will scale ``--speed`` down to ``max_mps`` (m/s)."""
    sent = saturate(left_mps, right_mps, max_mps)
    if sent != (left_mps, right_mps):
        print(f"manetd drive: --speed {left_mps:g},{right_mps:g} m/s is above the robot's "
              f"max_wheel_speed_mps {max_mps:g}: driving at {sent[0]:.4g},{sent[1]:.4g} m/s "
              "(both scaled together)", file=sys.stderr, flush=True)
