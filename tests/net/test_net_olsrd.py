"""The route shapes and jsoninfo answers of a real olsrd (built by tools/install-sysdeps)
are the fakes' (``manetd.testing.routeshapes.olsrd_route``) and the parser's: three
namespaces a, b, c on a bridge, a and c out of each other's range, each olsrd running
the shipped configs/olsrd.conf (interface and timers templated as the testbed does).
Seen from a: b one hop away, c through b, both ``proto 100 metric 2 onlink`` in table
254; jsoninfo on a's loopback gives b's LQ, NLQ and ETX. Namespaces and processes go
also when the test fails (the mesh's run record). About 10 s."""

from __future__ import annotations

import asyncio
import json
import math
import os
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.mission.routeview import RouteView
from manetd.net.linkviews import parse_olsrd_links
from manetd.net.netlink import NetlinkRouteSource, dump_routes
from manetd.net.routes import RouteFilter, roster_by_address
from manetd.sim.olsrconf import routes_and_jsoninfo, templated
from manetd.sim.routing_timers import RoutingTimers
from manetd.testbed import netns
from manetd.testbed.linkemu import LinkEmulator
from manetd.testbed.netns import MESH_IF, Mesh, existing_namespaces, ns_cmd
from manetd.testbed.olsr import SHIPPED_CONF, olsrd_command, olsrd_path
from manetd.testing.routeshapes import olsrd_route

from .conftest import ip, require_root

TIMERS = RoutingTimers(hello_interval_s=0.2, neighbour_hold_s=0.6, tc_interval_s=0.4, topology_hold_s=1.2)
JSONINFO_GET = (
    "import socket,sys\n"
    "host, port = sys.argv[1].rsplit(':', 1)\n"
    "s = socket.create_connection((host, int(port)), timeout=5)\n"
    "s.sendall(b'GET /links HTTP/1.0\\r\\n\\r\\n')\n"
    "while (d := s.recv(65536)):\n"
    "    sys.stdout.buffer.write(d)\n"
)


def _need_olsrd() -> None:
    try:
        olsrd_path()
    except netns.TestbedError as exc:
        if os.environ.get("CI") == "true":
            pytest.fail(f"{exc}; CI=true forbids skipping")
        pytest.skip(str(exc))


@pytest.fixture
def olsr_mesh(tmp_path: Path) -> Iterator[Mesh]:
    """a, b, c running olsrd on a bridge, a - c cut; torn down by its run record."""
    require_root()
    _need_olsrd()
    mesh = Mesh.create(["a", "b", "c"], state_dir=tmp_path, prefix=f"mols{uuid.uuid4().hex[:4]}")
    procs: list[subprocess.Popen[bytes]] = []
    try:
        emu = LinkEmulator(mesh)
        emu.apply({(x, y): 0.0 if {x, y} == {"a", "c"} else 1.0
                   for x in mesh.nodes for y in mesh.nodes if x != y})
        for n in mesh.nodes:
            conf = tmp_path / f"olsrd-{n}.conf"
            conf.write_text(templated(SHIPPED_CONF.read_text(), MESH_IF, TIMERS))
            log = (tmp_path / f"olsrd-{n}.log").open("wb")
            procs.append(subprocess.Popen(ns_cmd(mesh.ns(n), olsrd_command(conf)), stdin=subprocess.DEVNULL,
                                          stdout=log, stderr=subprocess.STDOUT))
            mesh.add_pid(procs[-1].pid)
        yield mesh
    finally:
        problems = mesh.close()  # SIGTERM, SIGKILL by pid; deletes the namespaces and links
        for p in procs:
            p.wait(timeout=10)
        assert not problems
        assert not any(ns.startswith(mesh.prefix + "-") for ns in existing_namespaces())


@pytest.mark.netns
async def test_real_olsrd_routes_are_the_fakes_and_jsoninfo_parses(olsr_mesh: Mesh) -> None:
    mesh = olsr_mesh
    spec = routes_and_jsoninfo(SHIPPED_CONF.read_text())
    addr = {n: mesh.address(n) for n in mesh.nodes}
    roster = {a: n for n, a in addr.items()}
    src = NetlinkRouteSource(roster, RouteFilter(table=spec.table, protocol=spec.protocol), self_id="a",
                             netns=mesh.ns("a"))
    await src.start()
    try:
        async def until(target: RouteView) -> None:
            async for view in src.routes():
                if view == target:
                    return

        await asyncio.wait_for(until(RouteView({"b": "b", "c": "b"})), 30.0)
    finally:
        await src.close()
    oif = int(json.loads(ip("-n", mesh.ns("a"), "-j", "link", "show", MESH_IF).stdout)[0]["ifindex"])
    real = {e for e in await dump_routes(netns=mesh.ns("a")) if e.protocol == spec.protocol}
    assert real == {olsrd_route(addr["b"], addr["b"], oif), olsrd_route(addr["c"], addr["b"], oif)}
    assert (spec.protocol, spec.table) == (100, 254)
    # jsoninfo on a's own loopback: LQ, NLQ of the link to b and its cost, ~1/(LQ*NLQ)
    answer = subprocess.run(ns_cmd(mesh.ns("a"), [sys.executable, "-c", JSONINFO_GET, spec.jsoninfo]),
                            capture_output=True, timeout=20, check=True).stdout
    view = parse_olsrd_links(answer, roster_by_address({n: a for n, a in addr.items()}))
    assert set(view.links) == {"b"} and not view.skipped, (view, answer[:400])
    b = view.links["b"]
    assert b.lq is not None and b.nlq is not None and b.etx is not None
    assert 0.0 < b.lq <= 1.0 and 0.0 < b.nlq <= 1.0
    assert b.etx == pytest.approx(1.0 / (b.lq * b.nlq), rel=0.03)  # etx_ff's 1/255 steps
    assert math.isfinite(b.etx)
