"""Zero wheel speed on a Khepera III whose daemon is gone (:func:`stop_wheels`, the
base backend ``khepera3``'s wheel stop; ``manetd stop-wheels`` is
:mod:`manetd.daemon.stop_wheels_cli`).

The motor watchdog that stops the wheels 0.5 s after the last command is a thread
of the daemon (:class:`manetd.hw.khepera.KheperaDriver`): it dies with the process
(SIGKILL, a crash, the systemd watchdog's SIGABRT), and the robot goes on with its
last command. systemd runs the command after the daemon ends, however it ended
(``ExecStopPost=`` in ``systemd/manetd@.service``), and so does the testbed after a
kill: it opens the base's port and sends :data:`STOP_LINE` until the robot answers
``d`` (``--tries`` times, ``--timeout`` s each). It imports neither numpy nor the
driver, to start fast while the wheels turn.
"""

from __future__ import annotations

import time

import serial

from manetd.hw.porterror import open_port

STOP_LINE = b"D,l0,l0\n"
"""Zero speed on both wheels (``manetd.hw.khepera_codec.set_speed_command(0, 0)``)."""
DEFAULT_BASE_URL = "/dev/ttyS1"
"""The Khepera III's port when ``hardware.base.url`` is not given."""
DEFAULT_BAUDRATE = 115200
"""The Khepera III's serial rate (``hardware.base.khepera.baudrate``)."""


class WheelStopError(Exception):
    """The robot did not take the stop; ``str()`` says why."""


def stop_wheels(url: str, baudrate: int = DEFAULT_BAUDRATE, timeout_s: float = 0.3,
                tries: int = 3) -> int:
    """Send :data:`STOP_LINE` on ``url`` until the robot answers ``d``; returns the try
    that was answered (1 ..). Raises :class:`WheelStopError`."""
    port = open_port(url, baudrate, timeout_s, timeout_s, WheelStopError)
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
