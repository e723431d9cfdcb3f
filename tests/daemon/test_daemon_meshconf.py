"""``configs/babeld.conf`` is accepted by Debian's babeld and announces the node's own /32 only."""

from __future__ import annotations

import os
import selectors
import shutil
import signal
import subprocess
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from .conftest import require

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)


@pytest.fixture
def wlan_netns() -> Iterator[str]:
    require(os.geteuid() == 0, "root", "network namespace tests run as root: ip netns add")
    require(shutil.which("babeld") is not None, "babeld", "tools/install-sysdeps installs it, as root")
    name = f"mndconf-{uuid.uuid4().hex[:8]}"
    assert _ip("netns", "add", name).returncode == 0
    try:
        for args in (["link", "add", "wlan0", "type", "veth", "peer", "name", "peer0"],
                     ["link", "set", "lo", "up"], ["link", "set", "wlan0", "up"],
                     ["link", "set", "peer0", "up"], ["addr", "add", "10.42.0.11/32", "dev", "wlan0"],
                     ["addr", "add", "10.42.1.5/24", "dev", "peer0"]):
            res = _ip("-n", name, *args)
            assert res.returncode == 0, res.stderr
        yield name
    finally:
        _ip("netns", "del", name)
        assert name not in _ip("netns", "list").stdout


@pytest.mark.netns
def test_babeld_accepts_the_shipped_configuration(wlan_netns: str, tmp_path: Path) -> None:
    cmd = ["ip", "netns", "exec", wlan_netns, "babeld", "-c", str(CONFIGS / "babeld.conf"),
           "-I", str(tmp_path / "babeld.pid"), "-S", str(tmp_path / "babeld.state"), "-d", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        lines: list[str] = []
        deadline = time.monotonic() + 15.0
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            while time.monotonic() < deadline and sel.select(deadline - time.monotonic()):
                line = proc.stdout.readline()  # babeld prints its table after each update
                lines.append(line)
                if not line or "(exported)" in line:
                    break
        assert proc.poll() is None, "".join(lines)  # a bad configuration makes it exit
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGTERM)
        proc.communicate(timeout=10)
    exported = [ln for ln in lines if "(exported)" in ln]
    assert exported and exported[0].startswith("10.42.0.11/32 "), "".join(lines)
    # the /24 on the other interface is not redistributed
    assert not [ln for ln in lines if ln.startswith("10.42.1.")]
