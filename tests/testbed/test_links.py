"""Real babeld over the emulated links: routes follow the per-pair delivery ratios."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from manetd.testbed.babel import BABEL_PROTO, Babeld
from manetd.testbed.linkemu import LinkEmulator
from manetd.testbed.netns import Mesh, existing_namespaces, ns_cmd

pytestmark = pytest.mark.netns


def babel_routes(mesh: Mesh, node: str) -> dict[str, str]:
    """dst -> gateway of ``node``'s babeld host routes."""
    out = mesh.exec(node, ["ip", "-json", "-4", "route", "show", "proto", str(BABEL_PROTO)])
    routes = {}
    for r in json.loads(out or "[]"):
        if r.get("type", "unicast") == "unicast" and "gateway" in r:
            routes[r["dst"]] = r["gateway"]
    return routes


RECV = (
    "import socket,sys; s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM); "
    "s.bind((sys.argv[1],47001)); s.settimeout(5); print(s.recvfrom(100)[0].decode())"
)
SEND = (
    "import socket,sys,time\n"
    "s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM)\n"
    "for _ in range(20):\n s.sendto(b'probe',(sys.argv[1],47001)); time.sleep(0.05)"
)


def udp_probe(mesh: Mesh, src: str, dst: str) -> bool:
    """Whether a UDP datagram from ``src`` reaches ``dst`` (loopback-free, in our namespaces)."""
    recv = subprocess.Popen(ns_cmd(mesh.ns(dst), [sys.executable, "-c", RECV, mesh.address(dst)]),
                            stdout=subprocess.PIPE, text=True)
    try:
        time.sleep(0.3)  # the receiver must be bound before the burst; no event to await across netns
        mesh.exec(src, [sys.executable, "-c", SEND, mesh.address(dst)])
        out, _ = recv.communicate(timeout=10)
    finally:
        if recv.poll() is None:
            recv.kill()
            recv.wait()
    return out.strip() == "probe"


def wait_for(pred, timeout_s: float, step_s: float = 0.1) -> float | None:  # type: ignore[no-untyped-def]
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if pred():
            return time.monotonic() - t0
        time.sleep(step_s)
    return None


def test_cut_link_reroutes_via_relay(testbed_env: Path) -> None:
    mesh = Mesh.create(["base", "robot", "agent"], state_dir=testbed_env)
    daemons = []
    try:
        emu = LinkEmulator(mesh)
        full = {(a, b): 1.0 for a in mesh.nodes for b in mesh.nodes if a != b}
        emu.apply(full)
        for n in mesh.nodes:
            d = Babeld(mesh, n, testbed_env, hello_s=0.5)
            d.start()
            daemons.append(d)
        base, robot = mesh.address("base"), mesh.address("robot")
        # With every link up, the agent reaches the base directly.
        assert wait_for(lambda: babel_routes(mesh, "agent").get(base) == base, 30.0) is not None
        cut = dict(full)
        cut[("base", "agent")] = cut[("agent", "base")] = 0.0
        assert emu.apply(cut)
        t = wait_for(lambda: babel_routes(mesh, "agent").get(base) == robot, 15.0)
        assert t is not None and t <= 8.0, f"route via the relay after {t} s"
        # And traffic really goes through: UDP from agent to base over two hops.
        assert udp_probe(mesh, "agent", "base")
        print(f"route via relay after {t:.1f} s")
    finally:
        for d in daemons:
            d.stop()
        problems = mesh.close()
    assert not problems
    assert not any(ns.startswith(mesh.prefix) for ns in existing_namespaces())
    assert all(not d.alive for d in daemons)
