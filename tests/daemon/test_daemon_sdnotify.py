"""sd_notify without a dependency: addresses, watchdog interval, never raising."""

from __future__ import annotations

import os
import socket
import uuid
from pathlib import Path

from manetd.daemon.sdnotify import Notifier, watchdog_interval_s


def test_watchdog_interval_from_the_environment() -> None:
    pid = os.getpid()
    assert watchdog_interval_s({"WATCHDOG_USEC": "2000000"}, pid) == 2.0
    assert watchdog_interval_s({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(pid)}, pid) == 0.5
    assert watchdog_interval_s({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(pid + 1)}, pid) is None
    for bad in ("", "0", "-5", "2s", "1e6"):
        assert watchdog_interval_s({"WATCHDOG_USEC": bad}, pid) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "100", "WATCHDOG_PID": "x"}, pid) is None
    assert watchdog_interval_s({}, pid) is None


def test_datagrams_reach_a_path_socket(short_tmp: Path) -> None:
    path = short_tmp / "n.sock"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as rx:
        rx.bind(str(path))
        rx.settimeout(2.0)
        n = Notifier({"NOTIFY_SOCKET": str(path)})
        assert n.enabled
        assert n.ready("up\nand running")
        assert rx.recv(4096) == b"READY=1\nSTATUS=up and running"
        assert n.watchdog() and rx.recv(4096) == b"WATCHDOG=1"
        assert n.stopping() and rx.recv(4096) == b"STOPPING=1"
        n.close()
        n.close()
        assert not n.watchdog()  # closed: a no-op
    assert n.sent == 3 and n.send_errors == 0


def test_datagrams_reach_an_abstract_socket() -> None:
    name = f"manetd-test-{uuid.uuid4().hex}"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as rx:
        rx.bind(b"\0" + name.encode())
        rx.settimeout(2.0)
        n = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert n.status("ticking")
        assert rx.recv(4096) == b"STATUS=ticking"
        n.close()


def test_without_systemd_or_with_a_dead_socket_nothing_raises(short_tmp: Path) -> None:
    n = Notifier({})
    assert not n.enabled and not n.ready() and n.watchdog_s is None
    gone = Notifier({"NOTIFY_SOCKET": str(short_tmp / "nobody.sock")})
    assert not gone.ready() and not gone.watchdog()
    assert gone.send_errors == 2 and gone.sent == 0
    gone.close()
    assert not Notifier({"NOTIFY_SOCKET": "vsock:2:1234"}).enabled
