"""The netlink route source on a real kernel table (a namespace the test makes) and the fake."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections.abc import AsyncIterator, Callable
from pathlib import Path

import pytest

from manetd.mission.routeview import RouteView
from manetd.net.netlink import NetlinkRouteSource
from manetd.net.routes import RouteFilter
from manetd.testing.fake_routes import FakeRouteSource
from manetd.testing.routeshapes import babeld_route, babeld_unreachable, olsrd_route

from .conftest import Netns

ROSTER = {"10.99.0.1": "me", "10.99.0.2": "r1", "10.99.0.3": "r2", "10.99.0.4": "r3", "10.99.0.9": "agent",
          "fd99::2": "r1", "fd99::5": "r5"}
BABEL = RouteFilter(table=254, protocol=42)
TIMEOUT_S = 10.0


async def wait_view(it: AsyncIterator[RouteView], pred: Callable[[RouteView], bool]) -> RouteView:
    """The first view from ``it`` that satisfies ``pred`` (fails after TIMEOUT_S)."""
    async def first() -> RouteView:
        async for view in it:
            if pred(view):
                return view
        raise AssertionError("route source closed")
    return await asyncio.wait_for(first(), TIMEOUT_S)


@pytest.mark.netns
async def test_netlink_dump_then_events_follow_the_kernel_table(netns: Netns) -> None:
    netns.ip("route", "add", "10.99.0.2", "via", "10.99.0.2", "dev", "v0", "proto", "42")
    netns.ip("route", "add", "10.99.0.9", "via", "10.99.0.2", "dev", "v0", "proto", "42")
    netns.ip("route", "add", "unreachable", "10.99.0.4", "proto", "42")
    netns.ip("route", "add", "10.99.0.3", "dev", "v0", "proto", "42")        # onlink, no gateway
    netns.ip("route", "add", "10.99.0.55", "via", "10.99.0.2", "dev", "v0")  # not babeld's
    netns.ip("-6", "route", "add", "fd99::5", "via", "fd99::2", "dev", "v0", "proto", "42")
    changes: list[RouteView] = []
    src = NetlinkRouteSource(ROSTER, BABEL, self_id="me", netns=netns.name, on_change=changes.append)
    try:
        await src.start()
        assert src.view().next_hop == {"r1": "r1", "agent": "r1", "r2": "r2", "r5": "r1"}
        it = src.routes()
        assert (await wait_view(it, lambda v: True)) == src.view()  # current view first

        # babeld switches the agent to r2, r3 becomes reachable, r1's IPv4 route goes
        netns.ip("route", "replace", "10.99.0.9", "via", "10.99.0.3", "dev", "v0", "proto", "42")
        view = await wait_view(it, lambda v: v.first_hop("agent") == "r2")
        netns.ip("route", "replace", "10.99.0.4", "via", "10.99.0.4", "dev", "v0", "proto", "42")
        await wait_view(it, lambda v: v.first_hop("r3") == "r3")
        netns.ip("route", "del", "10.99.0.2", "proto", "42")
        await wait_view(it, lambda v: "r1" not in v.reachable)
        netns.ip("-6", "route", "add", "fd99::2", "via", "fd99::2", "dev", "v0", "proto", "42")
        await wait_view(it, lambda v: v.first_hop("r1") == "r1")  # now over IPv6
        netns.ip("route", "replace", "unreachable", "10.99.0.3", "proto", "42")
        view = await wait_view(it, lambda v: "r2" not in v.reachable)
        assert view.next_hop == {"agent": "r2", "r3": "r3", "r1": "r1", "r5": "r1"}
        assert changes[-1] == view and src.stats.events >= 5 and src.stats.dumps == 1
    finally:
        await src.close()
        await src.close()  # idempotent
    assert src.stats.errors == 0


@pytest.mark.netns
async def test_olsrd_shaped_routes_in_the_kernel(netns: Netns) -> None:
    netns.ip("route", "add", "10.99.0.2", "via", "10.99.0.2", "dev", "v0", "proto", "100", "metric", "2",
             "onlink")
    netns.ip("route", "add", "10.99.0.9", "via", "10.99.0.2", "dev", "v0", "proto", "100", "metric", "2")
    netns.ip("route", "add", "10.99.0.3", "via", "10.99.0.3", "dev", "v0", "proto", "42")
    src = NetlinkRouteSource(ROSTER, RouteFilter(protocol=100), netns=netns.name)
    try:
        await src.start()
        assert src.view().next_hop == {"r1": "r1", "agent": "r1"}
    finally:
        await src.close()


@pytest.mark.netns
async def test_receive_buffer_overflow_triggers_a_full_redump_without_stale_routes(netns: Netns) -> None:
    netns.ip("route", "add", "10.99.0.2", "via", "10.99.0.2", "dev", "v0", "proto", "42")
    netns.ip("route", "add", "10.99.0.3", "via", "10.99.0.3", "dev", "v0", "proto", "42")
    src = NetlinkRouteSource(ROSTER, BABEL, netns=netns.name, rcvbuf_bytes=4096, retry_s=0.01)
    try:
        await src.start()
        it = src.routes()
        await wait_view(it, lambda v: v.reachable == {"r1", "r2"})
        # While the loop is blocked here, thousands of events overflow the small buffer;
        # the deletion of r2's route is among the lost events.
        batch = "".join(f"route add 10.98.{i // 250}.{i % 250 + 1} via 10.99.0.2 dev v0 proto 42\n"
                        for i in range(3000))
        batch += "route del 10.99.0.3 proto 42\nroute add 10.99.0.9 via 10.99.0.2 dev v0 proto 42\n"
        netns.ip("-batch", "-", stdin=batch)
        view = await wait_view(it, lambda v: v.reachable == {"r1", "agent"})
        assert view.next_hop == {"r1": "r1", "agent": "r1"}
        assert src.stats.overflows >= 1 and src.stats.resyncs >= 1 and src.stats.dumps >= 2
        # and it keeps following events on the new socket
        netns.ip("route", "del", "10.99.0.9", "proto", "42")
        await wait_view(it, lambda v: "agent" not in v.reachable)
    finally:
        await src.close()


@pytest.mark.netns
async def test_forced_resync_reconnects_and_redumps(netns: Netns) -> None:
    netns.ip("route", "add", "10.99.0.2", "via", "10.99.0.2", "dev", "v0", "proto", "42")
    src = NetlinkRouteSource(ROSTER, BABEL, netns=netns.name)
    try:
        await src.start()
        it = src.routes()
        await wait_view(it, lambda v: v.reachable == {"r1"})
        await src.resync()
        netns.ip("route", "add", "10.99.0.3", "via", "10.99.0.3", "dev", "v0", "proto", "42")
        await wait_view(it, lambda v: v.reachable == {"r1", "r2"})
        assert src.stats.dumps >= 2
    finally:
        await src.close()


@pytest.mark.netns
def test_manetd_routes_cli(netns: Netns) -> None:
    netns.ip("route", "add", "10.99.0.2", "via", "10.99.0.2", "dev", "v0", "proto", "42")
    netns.ip("route", "add", "10.99.0.9", "via", "10.99.0.2", "dev", "v0", "proto", "42")
    base = [sys.executable, "-m", "manetd.cli", "routes", "--netns", netns.name]
    out = subprocess.run([*base, "--json", "--node", "r1=10.99.0.2", "--node", "agent=10.99.0.9"],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    assert json.loads(out) == {"next_hop": {"agent": "r1", "r1": "r1"}, "neighbours": ["r1"],
                               "reachable": ["agent", "r1"]}
    text = subprocess.run(base, capture_output=True, text=True, timeout=60, check=True).stdout
    rows = [line.split() for line in text.splitlines()[1:]]
    assert rows == [["10.99.0.2", "10.99.0.2", "neighbour"], ["10.99.0.9", "10.99.0.2"]]
    bad = subprocess.run([*base, "--node", "oops"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "NAME=ADDR" in bad.stderr


ROBOT_YAML = """\
node: {id: me, kind: robot}
team:
  base: r1
  agent: agent
  roster: {me: 10.99.0.1, r1: 10.99.0.2, agent: 10.99.0.9}
mesh:
  interface: v0
  routing: {daemon: olsrd, protocol: 100}
"""


@pytest.mark.netns
def test_manetd_routes_cli_with_a_robot_configuration(netns: Netns, tmp_path: Path) -> None:
    netns.ip("route", "add", "10.99.0.2", "via", "10.99.0.2", "dev", "v0", "proto", "100", "metric", "2")
    netns.ip("route", "add", "10.99.0.9", "via", "10.99.0.2", "dev", "v0", "proto", "100", "metric", "2")
    netns.ip("route", "add", "10.99.0.3", "via", "10.99.0.3", "dev", "v0", "proto", "42")
    cfg = tmp_path / "robot.yaml"
    cfg.write_text(ROBOT_YAML)
    base = [sys.executable, "-m", "manetd.cli", "routes", "--netns", netns.name, "--config", str(cfg)]
    out = subprocess.run([*base, "--json"], capture_output=True, text=True, timeout=60, check=True).stdout
    assert json.loads(out)["next_hop"] == {"agent": "r1", "r1": "r1"}
    cfg.write_text(ROBOT_YAML.replace("protocol: 100", "protocol: 3"))
    bad = subprocess.run(base, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "robot.yaml" in bad.stderr and "protocol" in bad.stderr


async def test_fake_source_same_interface_and_shapes() -> None:
    roster = {"10.0.0.1": "base", "10.0.0.2": "r1", "10.0.0.9": "agent"}
    seen: list[RouteView] = []
    src = FakeRouteSource(roster, BABEL, [babeld_route("10.0.0.1", "10.0.0.1")], on_change=seen.append)
    await src.start()
    it = src.routes()
    assert (await wait_view(it, lambda v: True)).next_hop == {"base": "base"}
    src.add(babeld_route("10.0.0.9", "10.0.0.1"))
    assert (await wait_view(it, lambda v: True)).next_hop == {"base": "base", "agent": "base"}
    src.add(babeld_unreachable("10.0.0.9"))
    src.set_routes([olsrd_route("10.0.0.2", "10.0.0.2", rt_proto=42)])
    assert (await wait_view(it, lambda v: True)).next_hop == {"r1": "r1"}  # latest wins
    assert [v.next_hop for v in seen] == [{"base": "base", "agent": "base"}, {"base": "base"}, {"r1": "r1"}]
    await src.close()
    assert [v async for v in it] == []  # iterators end on close
    await src.close()


@pytest.mark.netns
async def test_owner_runs_the_follower_and_close_ends_it(netns: Netns) -> None:
    """The daemon's way: open() dumps, run() in a task the daemon names, close() ends run()."""
    netns.ip("route", "add", "10.99.0.2", "via", "10.99.0.2", "dev", "v0", "proto", "42")
    src = NetlinkRouteSource(ROSTER, BABEL, netns=netns.name)
    await src.open()
    assert src.view().next_hop == {"r1": "r1"}
    task = asyncio.get_running_loop().create_task(src.run(), name="routes")
    try:
        it = src.routes()
        netns.ip("route", "add", "10.99.0.9", "via", "10.99.0.2", "dev", "v0", "proto", "42")
        await wait_view(it, lambda v: v.first_hop("agent") == "r1")
        snap = src.snapshot()
        assert snap["dumps"] == 1 and snap["events"] >= 1 and snap["destinations"] == 2
    finally:
        await src.close()
        await asyncio.wait_for(task, TIMEOUT_S)  # returns by itself once closed
