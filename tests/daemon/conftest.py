"""Fixtures for the daemon tests: a captured NOTIFY_SOCKET and small configurations."""

from __future__ import annotations

import os
import socket
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from manetd.config import DaemonConfig
from manetd.yamlconf import build


class NotifyCapture:
    """A Unix datagram socket standing in for systemd's NOTIFY_SOCKET.

    A thread receives each datagram and stamps it with ``time.monotonic()`` as it
    arrives (so gaps are visible even while the daemon's event loop is blocked).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.05)
        self.messages: list[tuple[float, dict[str, str]]] = []
        self._cond = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._recv, name="notify-capture", daemon=True)
        self._thread.start()

    def _recv(self) -> None:
        while not self._stop:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            t = time.monotonic()
            fields = dict(line.split("=", 1) for line in data.decode().splitlines() if "=" in line)
            with self._cond:
                self.messages.append((t, fields))
                self._cond.notify_all()

    def environ(self, watchdog_usec: int | None = None) -> dict[str, str]:
        env = {"NOTIFY_SOCKET": str(self.path)}
        if watchdog_usec is not None:
            env["WATCHDOG_USEC"] = str(watchdog_usec)
            env["WATCHDOG_PID"] = str(os.getpid())
        return env

    def times(self, key: str) -> list[float]:
        with self._cond:
            return [t for t, f in self.messages if key in f]

    def wait_for(self, key: str, timeout_s: float = 10.0, count: int = 1) -> dict[str, str]:
        """Block (in a thread-safe way) until ``count`` datagrams with ``key`` arrived."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                hits = [f for _, f in self.messages if key in f]
                if len(hits) >= count:
                    return hits[count - 1]
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no {key} datagram within {timeout_s} s: {self.messages}")
                self._cond.wait(left)

    def close(self) -> None:
        self._stop = True
        self._thread.join(2.0)
        self.sock.close()


@pytest.fixture
def short_tmp() -> Iterator[Path]:
    """A short temporary folder (Unix socket paths are limited to 107 bytes)."""
    with tempfile.TemporaryDirectory(prefix="mnd-") as d:
        yield Path(d)


@pytest.fixture
def notify(short_tmp: Path) -> Iterator[NotifyCapture]:
    cap = NotifyCapture(short_tmp / "notify.sock")
    try:
        yield cap
    finally:
        cap.close()


def config_data(tmp: Path, **over: Any) -> dict[str, Any]:
    """A robot configuration (plain data) with its sockets under ``tmp``."""
    data: dict[str, Any] = {
        "node": {"id": "r1", "kind": "robot"},
        "team": {"base": "base", "agent": "agent",
                 "roster": {"base": "127.0.0.1", "agent": "127.0.0.2", "r1": "127.0.0.3"}},
        "mesh": {"routing": {"source": "static", "static_routes": {"base": "base", "agent": "base"}}},
        "control": {"rate_hz": 50.0},
        "status": {"socket": str(tmp / "status.sock"), "request_timeout_s": 0.2},
    }
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(data.get(k), dict):
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    return data


def make_config(tmp: Path, **over: Any) -> DaemonConfig:
    return build(DaemonConfig, config_data(tmp, **over), "test.yaml")
