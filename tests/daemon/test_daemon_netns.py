"""The daemon on the kernel's routing table: routes added and removed in a network
namespace the test made show up as neighbours and first hops."""

from __future__ import annotations

import os
import subprocess
import uuid
from collections.abc import Iterator

import pytest

from manetd.testing.daemon_harness import DaemonRehearsal

from .conftest import require


def _ip(*args: str) -> None:
    res = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    assert res.returncode == 0, f"ip {' '.join(args)}: {res.stderr}"


@pytest.fixture
def mesh_netns() -> Iterator[str]:
    require(os.geteuid() == 0, "root", "network namespace tests run as root: ip netns add")
    name = f"mndd-{uuid.uuid4().hex[:8]}"
    _ip("netns", "add", name)
    try:
        _ip("-n", name, "link", "add", "mesh0", "type", "veth", "peer", "name", "mesh1")
        for dev in ("lo", "mesh0", "mesh1"):
            _ip("-n", name, "link", "set", dev, "up")
        _ip("-n", name, "addr", "add", "10.99.0.1/24", "dev", "mesh0")
        yield name
    finally:
        subprocess.run(["ip", "netns", "del", name], capture_output=True, timeout=30)
        listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=30).stdout
        assert name not in listed, f"namespace {name} left behind"


@pytest.mark.netns
def test_daemon_follows_the_kernel_routes(mesh_netns: str) -> None:
    ns = mesh_netns
    roster = {"r1": "10.99.0.1", "base": "10.99.0.2", "agent": "10.99.0.3", "r2": "10.99.0.4"}
    # olsrd-shaped routes (protocol 100, flat metric 2): base one hop; agent via base
    _ip("-n", ns, "route", "add", "10.99.0.2", "via", "10.99.0.2", "dev", "mesh0", "proto", "100",
        "metric", "2")
    _ip("-n", ns, "route", "add", "10.99.0.3", "via", "10.99.0.2", "dev", "mesh0", "proto", "100",
        "metric", "2")
    # not olsrd's (boot protocol): ignored
    _ip("-n", ns, "route", "add", "10.99.0.4", "via", "10.99.0.4", "dev", "mesh0", "proto", "3")
    overrides = {"team": {"base": "base", "agent": "agent", "roster": roster},
                 "mesh": {"interface": "mesh0", "routing": {"source": "netlink", "daemon": "olsrd",
                                                             "table": 254, "protocol": 100}}}
    with DaemonRehearsal(overrides=overrides, netns=ns) as r:
        assert r.notify is not None
        r.start()
        st = r.status()
        assert st["routes"] == {"base": "base", "agent": "base"}
        assert st["neighbours"] == ["base"]
        assert st["path"]["hop_to_base"] == "base" and st["path"]["hop_to_agent"] == "base"
        # the agent moves next to r1: its route changes to one hop; base goes away
        _ip("-n", ns, "route", "replace", "10.99.0.3", "via", "10.99.0.3", "dev", "mesh0", "proto", "100",
            "metric", "2")
        _ip("-n", ns, "route", "del", "10.99.0.2", "dev", "mesh0", "proto", "100", "metric", "2")
        # STATUS= lines (to systemd) name the neighbours: wait for the change
        r.notify.wait_until(lambda f: f.get("STATUS", "").endswith("neighbours agent")
                            or "neighbours agent," in f.get("STATUS", ""), 0.0, 10.0)
        st = r.status()
        assert st["routes"] == {"agent": "agent"} and st["neighbours"] == ["agent"]
        assert st["path"]["hop_to_base"] is None
        assert st["parts"]["routes"]["dumps"] >= 1
        assert r.terminate() == 0
