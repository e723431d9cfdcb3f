"""systemd's notify protocol (sd_notify(3)) without a dependency.

systemd passes ``NOTIFY_SOCKET`` (a Unix datagram socket path, or ``@name`` for the
abstract namespace) and, with ``WatchdogSec=``, ``WATCHDOG_USEC`` (and
``WATCHDOG_PID``). The service sends newline-separated ``KEY=VALUE`` assignments in
one datagram: ``READY=1`` once it serves, ``WATCHDOG=1`` as a keep-alive,
``STATUS=...`` as a free-form line, ``STOPPING=1`` on the way out.

:class:`Notifier` never blocks (non-blocking socket) and never raises on a send: a
failed send is counted in :attr:`Notifier.send_errors`. Without ``NOTIFY_SOCKET``
every method is a no-op, so the daemon runs the same outside systemd.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


def watchdog_interval_s(environ: Mapping[str, str], pid: int) -> float | None:
    """The watchdog timeout (s) systemd asks for, or None without one (or when
    ``WATCHDOG_PID`` names another process, or the value is not a positive integer)."""
    usec = environ.get("WATCHDOG_USEC", "")
    wpid = environ.get("WATCHDOG_PID", "")
    if not usec:
        return None
    if wpid:
        try:
            if int(wpid) != pid:
                return None
        except ValueError:
            return None
    try:
        value = int(usec)
    except ValueError:
        return None
    return value / 1e6 if value > 0 else None


def _address(raw: str) -> str | bytes | None:
    if not raw:
        return None
    if raw.startswith("@"):
        return b"\0" + raw[1:].encode()
    if raw.startswith("/"):
        return raw
    return None  # vsock and other forms: not for us


class Notifier:
    """Sender of sd_notify datagrams to ``NOTIFY_SOCKET`` (read from ``environ``)."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        self._address = _address(env.get("NOTIFY_SOCKET", ""))
        self.watchdog_s = watchdog_interval_s(env, os.getpid())
        self._sock: socket.socket | None = None
        self.sent = 0
        self.send_errors = 0
        if self._address is not None:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.setblocking(False)

    @property
    def enabled(self) -> bool:
        """True when a ``NOTIFY_SOCKET`` is configured."""
        return self._sock is not None

    def notify(self, **assignments: str) -> bool:
        """Send ``KEY=VALUE`` lines (keys upper-cased); True when the datagram went out."""
        if self._sock is None or self._address is None:
            return False
        text = "\n".join(f"{k.upper()}={_one_line(v)}" for k, v in assignments.items())
        try:
            self._sock.sendto(text.encode("utf-8", "replace"), self._address)
        except OSError:
            self.send_errors += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str = "") -> bool:
        """``READY=1`` (with ``STATUS=`` when given)."""
        return self.notify(READY="1", STATUS=status) if status else self.notify(READY="1")

    def watchdog(self) -> bool:
        """``WATCHDOG=1``: the keep-alive."""
        return self.notify(WATCHDOG="1")

    def status(self, text: str) -> bool:
        """``STATUS=text`` (one line)."""
        return self.notify(STATUS=text)

    def stopping(self, status: str = "") -> bool:
        """``STOPPING=1``."""
        return self.notify(STOPPING="1", STATUS=status) if status else self.notify(STOPPING="1")

    def close(self) -> None:
        """Close the socket; idempotent."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def _one_line(value: str) -> str:
    return value.replace("\n", " ").replace("\r", " ")
