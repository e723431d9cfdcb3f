"""Opening a serial port (:func:`open_port`), with one message when it would not
open (:func:`open_error`), naming the port once.

pyserial's ``SerialException`` repeats the path (``could not open port /dev/urg:
[Errno 2] No such file or directory: '/dev/urg'``); prefixed with the driver's own
``cannot open /dev/urg:`` a log line named it three times. Imports nothing heavy:
``manetd stop-wheels`` uses it too.
"""

from __future__ import annotations

import os
from typing import Any

import serial


def open_port(url: str, baudrate: int, timeout_s: float, write_timeout_s: float,
              error: type[Exception]) -> Any:
    """The pyserial port ``url`` (anything :func:`serial.serial_for_url` opens) at
    ``baudrate``, read and write timeouts in s; ``error`` (the driver's exception)
    with :func:`open_error`'s message when it will not open."""
    try:
        return serial.serial_for_url(url, baudrate=baudrate, timeout=timeout_s,
                                     write_timeout=write_timeout_s)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise error(open_error(url, exc)) from exc


def open_error(url: str, exc: BaseException) -> str:
    """``cannot open URL: reason``: the OS's text for the error number when there is
    one (``No such file or directory (errno 2)``), else the exception's text without
    pyserial's ``could not open port URL:`` prefix."""
    errno = getattr(exc, "errno", None)
    if isinstance(errno, int) and errno > 0:
        return f"cannot open {url}: {os.strerror(errno)} (errno {errno})"
    text = str(exc)
    prefix = f"could not open port {url}: "
    if text.lower().startswith(prefix.lower()):
        text = text[len(prefix):]
    return f"cannot open {url}: {text}"
