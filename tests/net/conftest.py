"""Fixtures for the networking tests: a throw-away network namespace with a veth pair."""

from __future__ import annotations

import asyncio
import itertools
import os
import subprocess
import uuid
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass

import pytest


def ip(*args: str, check: bool = True, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``ip ARGS`` (the iproute2 tool); raise with its stderr on failure."""
    res = subprocess.run(["ip", *args], input=stdin, capture_output=True, text=True, timeout=30)
    if check and res.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {res.stderr.strip()}")
    return res


def require_root() -> None:
    """Skip (or fail under CI=true) when network namespaces cannot be made."""
    if os.geteuid() == 0:
        return
    reason = "network namespace tests need root (ip netns add)"
    if os.environ.get("CI") == "true":
        pytest.fail(f"{reason}; CI=true forbids skipping")
    pytest.skip(reason)


@dataclass(frozen=True)
class Netns:
    """A namespace ``name`` with veth ``v0`` (10.99.0.1/24, fd99::1/64) peered with ``v1``, both up."""

    name: str

    def ip(self, *args: str, check: bool = True,
           stdin: str | None = None) -> subprocess.CompletedProcess[str]:
        return ip("-n", self.name, *args, check=check, stdin=stdin)


_serial = itertools.count()


@pytest.fixture
def netns() -> Iterator[Netns]:
    require_root()
    name = f"mnet-{os.getpid()}-{next(_serial)}-{uuid.uuid4().hex[:4]}"
    ip("netns", "add", name)
    try:
        ns = Netns(name)
        ns.ip("link", "set", "lo", "up")
        ns.ip("link", "add", "v0", "type", "veth", "peer", "name", "v1")
        ns.ip("link", "set", "v0", "up")
        ns.ip("link", "set", "v1", "up")
        ns.ip("addr", "add", "10.99.0.1/24", "dev", "v0")
        ns.ip("-6", "addr", "add", "fd99::1/64", "dev", "v0", "nodad")
        yield ns
    finally:
        ip("netns", "del", name, check=False)
        assert name not in ip("netns", "list").stdout, f"namespace {name} left behind"


@pytest.fixture(autouse=True)
async def no_leaked_tasks() -> AsyncIterator[None]:
    """Fail a test that leaves asyncio tasks running (route followers, notifiers, ...)."""
    before = asyncio.all_tasks()
    yield
    await asyncio.sleep(0)  # let tasks that were told to end run their last step
    left = [t for t in asyncio.all_tasks() - before if not t.done() and t is not asyncio.current_task()]
    for t in left:
        t.cancel()
    assert not left, f"tasks left running: {[t.get_name() for t in left]}"
