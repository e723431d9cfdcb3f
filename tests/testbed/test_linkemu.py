"""The link emulator on a real bridge: frames from a to b at broadcast delivery ratio
q are dropped as the simulator's traffic loses them: broadcasts and datagrams to the
beacon port once (1 - q), other unicast (the telemetry) after the MAC's retries
((1 - q)^(1 + retries)); b to a is left alone. About 5 s (root)."""

from __future__ import annotations

import json
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.daemon.config_sections import DEFAULT_BEACON_PORT
from manetd.testbed.linkemu import LinkEmulator
from manetd.testbed.netns import SUBNET_PREFIX, Mesh, existing_namespaces, ns_cmd

from .conftest import require_root_and_babeld

pytestmark = pytest.mark.netns

OTHER_PORT = 47011
BCAST_PORT = 47012
FRAMES = 1500
Q = 0.5
RETRIES = 3

RECV = f"""
import json, select, socket
socks = {{}}
for port in ({DEFAULT_BEACON_PORT}, {OTHER_PORT}, {BCAST_PORT}):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    s.bind(("", port))
    socks[s] = port
n = dict.fromkeys(socks.values(), 0)
print("ready", flush=True)
while True:
    ready, _, _ = select.select(list(socks), [], [], 2.0)
    if not ready:
        break
    for s in ready:
        s.recv(100)
        n[socks[s]] += 1
print(json.dumps(n), flush=True)
"""

SEND = f"""
import socket, sys, time
dest = sys.argv[1]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
for i in range({FRAMES}):
    s.sendto(b"b", (dest, {DEFAULT_BEACON_PORT}))
    s.sendto(b"u", (dest, {OTHER_PORT}))
    s.sendto(b"x", ("{SUBNET_PREFIX}255", {BCAST_PORT}))
    time.sleep(0.001)
"""


@pytest.fixture
def mesh(tmp_path: Path) -> Iterator[Mesh]:
    require_root_and_babeld()
    m = Mesh.create(["a", "b"], state_dir=tmp_path, prefix=f"mle{uuid.uuid4().hex[:4]}")
    try:
        yield m
    finally:
        assert not m.close()
        assert not any(ns.startswith(m.prefix + "-") for ns in existing_namespaces())


def received(mesh: Mesh, src: str, dst: str) -> dict[int, int]:
    """Datagrams ``dst`` got of the FRAMES per port that ``src`` sent it."""
    mac = Path(f"/sys/class/net/{'mesh0'}/address")
    lladdr = subprocess.run(ns_cmd(mesh.ns(dst), ["cat", str(mac)]), capture_output=True,
                            text=True, check=True).stdout.strip()
    # a static neighbour: no ARP exchange (itself subject to loss) before the first frames
    subprocess.run(ns_cmd(mesh.ns(src), ["ip", "neigh", "replace", mesh.address(dst), "lladdr",
                                         lladdr, "dev", "mesh0"]), check=True)
    recv = subprocess.Popen(ns_cmd(mesh.ns(dst), [sys.executable, "-c", RECV]),
                            stdout=subprocess.PIPE, text=True)
    mesh.add_pid(recv.pid)
    assert recv.stdout is not None and recv.stdout.readline().strip() == "ready"
    subprocess.run(ns_cmd(mesh.ns(src), [sys.executable, "-c", SEND, mesh.address(dst)]),
                   check=True, timeout=60)
    out, _ = recv.communicate(timeout=30)
    return {int(k): v for k, v in json.loads(out).items()}


def test_unicast_is_retried_broadcast_and_beacons_are_not(mesh: Mesh) -> None:
    emu = LinkEmulator(mesh, mac_retries=RETRIES)
    assert emu.apply({("a", "b"): Q, ("b", "a"): 1.0})
    assert emu.loss_percent("a", "b") == 50 and emu.loss_percent("a", "b", "retried") == 6
    got = received(mesh, "a", "b")
    sd = (Q * (1 - Q) / FRAMES) ** 0.5  # binomial: 1.3 points
    assert abs(got[DEFAULT_BEACON_PORT] / FRAMES - Q) < 5 * sd, got
    assert abs(got[BCAST_PORT] / FRAMES - Q) < 5 * sd, got
    assert abs(got[OTHER_PORT] / FRAMES - (1 - (1 - Q) ** (1 + RETRIES))) < 0.03, got
    back = received(mesh, "b", "a")  # the other direction: every frame
    assert back == dict.fromkeys((DEFAULT_BEACON_PORT, OTHER_PORT, BCAST_PORT), FRAMES)
