"""Fixtures of the hardware tests: leak checks, fake or real devices.

Every test here fails if it leaves a thread or a file descriptor behind (ptys,
ports, pipes). The device fixtures give a fake on a pty, or the real device when
MANETD_TEST_URG / MANETD_TEST_KHEPERA name its port (skipped otherwise).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator

import pytest


def _fds() -> set[int]:
    return {int(n) for n in os.listdir("/proc/self/fd")}


@pytest.fixture(autouse=True)
def no_leaks() -> Iterator[None]:
    threads = set(threading.enumerate())
    fds = _fds()
    yield
    extra_t = [t for t in threading.enumerate() if t not in threads]
    for t in extra_t:
        t.join(timeout=2.0)  # a thread that is already stopping gets its time
    alive = [t.name for t in extra_t if t.is_alive()]
    extra_f = {fd: os.readlink(f"/proc/self/fd/{fd}") for fd in _fds() - fds
               if os.path.exists(f"/proc/self/fd/{fd}")}
    if alive or extra_f:
        pytest.fail(f"test leaked threads {alive} / fds {extra_f}")


@pytest.fixture
def real_urg_port() -> str:
    port = os.environ.get("MANETD_TEST_URG")
    if not port:
        pytest.skip("MANETD_TEST_URG does not name a URG port (e.g. /dev/ttyACM0)")
    return port


@pytest.fixture
def real_khepera_port() -> str:
    port = os.environ.get("MANETD_TEST_KHEPERA")
    if not port:
        pytest.skip("MANETD_TEST_KHEPERA does not name a Khepera III port")
    return port
