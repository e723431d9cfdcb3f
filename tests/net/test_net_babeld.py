"""The routing view on the routes a real babeld writes: a chain a - b - c of namespaces.

Nodes announce a loopback /32 and /128 of their own, so babeld's next hops are the
neighbours' interface addresses (IPv4) and link-local addresses (IPv6): the roster
lists those too. Seen from a: b one hop away, c through b, in both families.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.mission.routeview import RouteView
from manetd.net.netlink import NetlinkRouteSource
from manetd.net.routes import RouteFilter

from .conftest import ip, require_root

NODES = ("a", "b", "c")
LINKS = (("a", "b"), ("b", "c"))


def _need_babeld() -> str:
    path = shutil.which("babeld")
    if path is None:
        reason = "babeld is not installed (apt-get install babeld)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"{reason}; CI=true forbids skipping")
        pytest.skip(reason)
    return path


@pytest.fixture
def chain(tmp_path: Path) -> Iterator[dict[str, str]]:
    """Namespaces a - b - c running babeld (hello 0.5 s); yields node -> namespace name."""
    require_root()
    babeld = _need_babeld()
    tag = uuid.uuid4().hex[:6]
    ns = {n: f"mbab-{tag}-{n}" for n in NODES}
    procs: list[subprocess.Popen[bytes]] = []
    made: list[str] = []
    try:
        for i, n in enumerate(NODES, start=1):
            ip("netns", "add", ns[n])
            made.append(ns[n])
            ip("-n", ns[n], "link", "set", "lo", "up")
            ip("-n", ns[n], "addr", "add", f"10.77.0.{i}/32", "dev", "lo")
            ip("-n", ns[n], "-6", "addr", "add", f"fd77::{i}/128", "dev", "lo")
        for x, y in LINKS:
            ip("link", "add", f"to-{y}", "netns", ns[x], "type", "veth", "peer", "name", f"to-{x}",
               "netns", ns[y])
        for i, n in enumerate(NODES, start=1):
            ifs = [f"to-{m}" for x, y in LINKS for m in (x, y) if n in (x, y) and m != n]
            for dev in ifs:
                ip("-n", ns[n], "link", "set", dev, "up")
                ip("-n", ns[n], "addr", "add", f"10.77.1.{i}/32", "dev", dev)
            conf = tmp_path / f"{n}.conf"
            conf.write_text("redistribute local ip 10.77.0.0/24 ge 32\n"
                            "redistribute local ip fd77::/64 ge 128\n"
                            "redistribute local deny\n")
            procs.append(subprocess.Popen(
                ["ip", "netns", "exec", ns[n], babeld, "-c", str(conf), "-I", str(tmp_path / f"{n}.pid"),
                 "-S", str(tmp_path / f"{n}.state"), "-h", "0.5", "-H", "0.5", *ifs],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield ns
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for name in made:
            ip("netns", "del", name, check=False)
        left = ip("netns", "list").stdout
        assert not any(name in left for name in made), "namespace left behind"


def _link_local(ns: str, dev: str) -> str:
    out = json.loads(ip("-n", ns, "-j", "-6", "addr", "show", "dev", dev, "scope", "link").stdout)
    return str(out[0]["addr_info"][0]["local"])


@pytest.mark.netns
async def test_view_of_real_babeld_routes_in_both_families(chain: dict[str, str]) -> None:
    roster = {
        "10.77.0.1": "a", "10.77.0.2": "b", "10.77.0.3": "c",        # node addresses (announced)
        "10.77.1.1": "a", "10.77.1.2": "b", "10.77.1.3": "c",        # interface addresses (next hops)
        "fd77::1": "a", "fd77::2": "b", "fd77::3": "c",
        _link_local(chain["b"], "to-a"): "b",                        # b's link-local towards a
    }
    want = RouteView({"b": "b", "c": "b"})
    v4 = NetlinkRouteSource({k: v for k, v in roster.items() if ":" not in k}, RouteFilter(),
                            self_id="a", netns=chain["a"])
    v6 = NetlinkRouteSource({k: v for k, v in roster.items() if ":" in k}, RouteFilter(),
                            self_id="a", netns=chain["a"])
    both = NetlinkRouteSource(roster, RouteFilter(), self_id="a", netns=chain["a"])
    try:
        for src in (v4, v6, both):
            await src.start()

        async def until(src: NetlinkRouteSource, target: RouteView) -> RouteView:
            async for view in src.routes():
                if view == target:
                    return view
            raise AssertionError("closed")

        for src in (v4, v6, both):
            assert await asyncio.wait_for(until(src, want), 30.0) == want
        # cut b - c: babeld retracts c (unreachable, then flushed), the view follows
        ip("-n", chain["b"], "link", "set", "to-c", "down")
        for src in (v4, v6, both):
            assert await asyncio.wait_for(until(src, RouteView({"b": "b"})), 30.0)
    finally:
        for src in (v4, v6, both):
            await src.close()
