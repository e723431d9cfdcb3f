"""Every node's latest ``manetd status`` answer during a testbed run, polled on a thread
(:class:`StatusPoller`), and what the run reads of it (:func:`help_requests_made`).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from manetd.daemon.status import StatusError
from manetd.daemon.status_query import query_status


def help_requests_made(status: dict[str, Any]) -> int:
    """Help requests a node has made, from its ``manetd status`` (the Brain's
    requester counter, which the simulator's ``help_requests`` sums too)."""
    requester = ((status.get("brain") or {}).get("help") or {}).get("requester") or {}
    return int(requester.get("requests_sent", 0) or 0)


class StatusPoller:
    """Latest ``manetd status`` answer of every node, polled on a thread."""

    def __init__(self, sockets: Mapping[str, Path], interval_s: float) -> None:
        self.sockets = dict(sockets)
        self.interval_s = interval_s
        self._latest: dict[str, dict[str, Any]] = {}
        self._when: dict[str, float] = {}
        self.failures: dict[str, int] = dict.fromkeys(self.sockets, 0)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="status-poller", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            t0 = time.monotonic()
            for node, path in self.sockets.items():
                self.poll_one(node, path)
            self._stop.wait(max(0.0, self.interval_s - (time.monotonic() - t0)))

    def poll_one(self, node: str, path: Path) -> dict[str, Any] | None:
        try:
            st = query_status(path, timeout_s=0.5)
        except (StatusError, OSError, ValueError):
            with self._lock:
                self.failures[node] += 1
            return None
        with self._lock:
            self._latest[node] = st
            self._when[node] = time.monotonic()
        return st

    def latest(self, node: str, max_age_s: float = math.inf) -> dict[str, Any] | None:
        with self._lock:
            if node not in self._latest or time.monotonic() - self._when[node] > max_age_s:
                return None
            return self._latest[node]

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
