"""``manetd stop-wheels (--config FILE | PORT)``: zero wheel speed on a robot whose
daemon is gone, by the wheel stop its base backend registers
(:data:`manetd.daemon.backends.WHEEL_STOPS`; the Khepera III's:
:func:`manetd.hw.wheelstop.stop_wheels`).

It starts fast on purpose, as the wheels turn meanwhile: it reads only
``hardware.base`` of the configuration (:func:`base_port`, the same strict YAML
reader as ``manetd run``) and imports neither numpy nor the driver. A PORT is a
Khepera III's (``khepera3``).

Exit status: 0 the robot answered the stop (or the node has no wheels: ``backend``
``none``), 1 it did not (port missing, no answer), 2 bad arguments or configuration
(a backend the table does not list, with the choices).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from manetd.daemon.backends import NO_DEVICE, BackendError, load_wheel_stop
from manetd.hw.wheelstop import DEFAULT_BASE_URL, DEFAULT_BAUDRATE, WheelStopError
from manetd.yamlconf import ConfigError, read_yaml

DEFAULT_BACKEND = "khepera3"
"""``hardware.base.backend`` when the configuration does not say (and for a PORT)."""


def base_port(config_path: str | Path) -> tuple[str, str, int]:
    """(backend, url, baudrate) of ``hardware.base`` in a robot configuration, with
    the defaults of :class:`manetd.daemon.config_sections.BaseSection`; :class:`ConfigError` names
    the key when one is of the wrong type."""
    src = str(config_path)
    data = read_yaml(config_path)

    def section(value: Any, key: str) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise ConfigError(src, key, "is not a mapping", "indent its keys under it")
        return value

    base = section(section(section(data, "").get("hardware"), "hardware").get("base"),
                   "hardware.base")
    backend = base.get("backend", DEFAULT_BACKEND)
    url = base.get("url", DEFAULT_BASE_URL)
    baud = section(base.get("khepera"), "hardware.base.khepera").get("baudrate", DEFAULT_BAUDRATE)
    for key, value, kind in (("backend", backend, str), ("url", url, str), ("khepera.baudrate", baud, int)):
        if isinstance(value, bool) or not isinstance(value, kind):
            raise ConfigError(src, f"hardware.base.{key}", f"is not a {kind.__name__}",
                              "see configs/robot.yaml")
    if baud <= 0:
        raise ConfigError(src, "hardware.base.khepera.baudrate", f"must be > 0, got {baud}")
    return backend, url, baud


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("port", nargs="?", help="serial port or pyserial URL (or --config)")
    parser.add_argument("--config", "-c", metavar="FILE",
                        help="robot configuration: the port of hardware.base")
    parser.add_argument("--timeout", type=float, default=0.3, metavar="S",
                        help="wait for each answer (0.3 s)")
    parser.add_argument("--tries", type=int, default=3, help="stop commands sent at most (3)")


def run(args: argparse.Namespace) -> int:
    if (args.port is None) == (args.config is None):
        print("manetd stop-wheels: give a PORT or --config FILE (one of them)", file=sys.stderr)
        return 2
    if not 0.0 < args.timeout <= 10.0 or not 1 <= args.tries <= 100:
        print("manetd stop-wheels: --timeout must be in (0, 10] s and --tries in 1..100",
              file=sys.stderr)
        return 2
    backend, url, baud = DEFAULT_BACKEND, args.port, DEFAULT_BAUDRATE
    if args.config is not None:
        try:
            backend, url, baud = base_port(args.config)
        except ConfigError as exc:
            print(f"manetd stop-wheels: {exc}", file=sys.stderr)
            return 2
    if backend == NO_DEVICE:
        print(f"manetd stop-wheels: hardware.base.backend is {backend}: no wheels to stop")
        return 0
    try:
        stop = load_wheel_stop(backend)
    except BackendError as exc:
        print(f"manetd stop-wheels: {exc}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    try:
        attempt = stop(url, baud, args.timeout, args.tries)
    except WheelStopError as exc:
        print(f"manetd stop-wheels: {exc}", file=sys.stderr)
        return 1
    print(f"manetd stop-wheels: {url}: wheels stopped (try {attempt}, "
          f"{1000.0 * (time.monotonic() - t0):.0f} ms)")
    return 0
