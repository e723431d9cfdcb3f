"""``manetd stop-wheels (--config FILE | PORT)``: zero wheel speed on a Khepera III whose
daemon is gone.

The motor watchdog that stops the wheels 0.5 s after the last command is a thread
of the daemon (:class:`manetd.hw.khepera.KheperaDriver`): it dies with the process
(SIGKILL, a crash, the systemd watchdog's SIGABRT), and the robot goes on with its
last command. systemd runs this command after the daemon ends, however it ended
(``ExecStopPost=`` in ``systemd/manetd@.service``), and so does the testbed after a
kill: it opens the base's port and sends :data:`STOP_LINE` until the robot answers
``d`` (``--tries`` times, ``--timeout`` s each).

It starts fast on purpose, as the wheels turn meanwhile: it reads only
``hardware.base`` of the configuration (:func:`base_port`, the same strict YAML
reader as ``manetd run``) and imports neither numpy nor the driver.

Exit status: 0 the robot answered the stop (or the node has no wheels: ``backend``
``none``/``sim``), 1 it did not (port missing, no answer), 2 bad arguments or
configuration.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import serial

from manetd.hw.porterror import open_error
from manetd.yamlconf import ConfigError, read_yaml

STOP_LINE = b"D,l0,l0\n"
"""Zero speed on both wheels (``manetd.hw.khepera_codec.set_speed_command(0, 0)``)."""
DEFAULT_BASE_URL = "/dev/ttyS1"
"""The Khepera III's port when ``hardware.base.url`` is not given."""
DEFAULT_BAUDRATE = 115200
"""The Khepera III's serial rate (``hardware.base.khepera.baudrate``)."""


class WheelStopError(Exception):
    """The robot did not take the stop; ``str()`` says why."""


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
    backend = base.get("backend", "khepera3")
    url = base.get("url", DEFAULT_BASE_URL)
    baud = section(base.get("khepera"), "hardware.base.khepera").get("baudrate", DEFAULT_BAUDRATE)
    for key, value, kind in (("backend", backend, str), ("url", url, str), ("khepera.baudrate", baud, int)):
        if isinstance(value, bool) or not isinstance(value, kind):
            raise ConfigError(src, f"hardware.base.{key}", f"is not a {kind.__name__}",
                              "see configs/robot.yaml")
    if baud <= 0:
        raise ConfigError(src, "hardware.base.khepera.baudrate", f"must be > 0, got {baud}")
    return backend, url, baud


def stop_wheels(url: str, baudrate: int = DEFAULT_BAUDRATE, timeout_s: float = 0.3,
                tries: int = 3) -> int:
    """Send :data:`STOP_LINE` on ``url`` until the robot answers ``d``; returns the try
    that was answered (1 ..). Raises :class:`WheelStopError`."""
    try:
        port = serial.serial_for_url(url, baudrate=baudrate, timeout=timeout_s,
                                     write_timeout=timeout_s)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise WheelStopError(open_error(url, exc)) from exc
    why = "no answer"
    try:
        for attempt in range(1, tries + 1):
            try:
                port.reset_input_buffer()
                port.write(STOP_LINE)
                deadline = time.monotonic() + timeout_s
                while time.monotonic() < deadline:
                    line = port.read_until(b"\n", 512).rstrip(b"\r\n")
                    if line == b"d":
                        return attempt
                    if line == b"$":
                        why = "the robot answered $ (unknown command)"
            except (serial.SerialException, OSError) as exc:
                why = f"port error: {exc}"
    finally:
        port.close()
    raise WheelStopError(f"{url}: the wheel stop was not acknowledged after {tries} tries ({why})")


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
    url, baud = args.port, DEFAULT_BAUDRATE
    if args.config is not None:
        try:
            backend, url, baud = base_port(args.config)
        except ConfigError as exc:
            print(f"manetd stop-wheels: {exc}", file=sys.stderr)
            return 2
        if backend != "khepera3":
            print(f"manetd stop-wheels: hardware.base.backend is {backend}: no wheels to stop")
            return 0
    t0 = time.monotonic()
    try:
        attempt = stop_wheels(url, baud, args.timeout, args.tries)
    except WheelStopError as exc:
        print(f"manetd stop-wheels: {exc}", file=sys.stderr)
        return 1
    print(f"manetd stop-wheels: {url}: wheels stopped (try {attempt}, "
          f"{1000.0 * (time.monotonic() - t0):.0f} ms)")
    return 0
