"""pyroute2 for the daemon without the package's ``__init__`` (``manetd.net.pyroute2_parts``)
and without its IPRoute API (``manetd.net.rtnl_socket``): each case in a fresh
interpreter, since what matters is what a process has imported."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from manetd.net.rtnl_socket import RouteSocket

from .conftest import Netns

UNUSED = ["pyroute2.ndb", "pyroute2.ipdb", "pyroute2.conntrack", "pyroute2.ethtool", "sqlite3",
          "pyroute2.iproute", "pyroute2.netlink.rtnl.ifinfmsg", "pyroute2.netlink.rtnl.tcmsg",
          "unittest"]
"""What pyroute2's ``__init__`` and its IPRoute API load and the daemon never uses."""


def _run(code: str) -> dict[str, object]:
    """Run ``code`` in a fresh interpreter; it prints one JSON line, returned parsed."""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    out: dict[str, object] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def test_the_route_dump_and_the_radio_read_load_none_of_the_unused_apis() -> None:
    out = _run(f"""
import asyncio, json, sys
from manetd.net.linkreader import LinkReader
from manetd.net.netlink import dump_routes
routes = asyncio.run(dump_routes())            # this process's own table (read only)
reader = LinkReader("none", {{}}, interface="lo")
try:
    reader._read_radio()
    radio = "read"
except LookupError as exc:                      # lo is no wireless interface
    radio = f"lookup: {{exc}}"
print(json.dumps({{"routes": len(routes), "radio": radio,
                  "loaded": [m for m in {UNUSED!r} if m in sys.modules]}}))
""")
    assert isinstance(out["routes"], int) and out["routes"] >= 1  # at least loopback's local route
    assert str(out["radio"]).startswith("lookup: nl80211")
    assert out["loaded"] == []


def test_a_name_of_the_package_init_loads_the_whole_package_with_the_same_classes() -> None:
    out = _run("""
import json, sys
from manetd.net.pyroute2_parts import pyroute2_module
lean = pyroute2_module("iproute.linux").IPRoute
before = "pyroute2.ndb" in sys.modules
import pyroute2.netlink.rtnl.rtmsg             # a submodule import keeps it lean
from pyroute2 import netns                     # so does a submodule by from-import
still = "pyroute2.ndb" in sys.modules
from pyroute2 import NDB, IPRoute              # a name only __init__ defines
import pyroute2
print(json.dumps({"before": before, "still": still, "after": "pyroute2.ndb" in sys.modules,
                  "same": IPRoute is lean, "version": pyroute2.__version__,
                  "missing": hasattr(pyroute2, "no_such_name")}))
""")
    assert out == {"before": False, "still": False, "after": True, "same": True,
                   "version": out["version"], "missing": False}
    assert out["version"] not in ("", "unknown")


def test_with_the_whole_package_imported_first_the_parts_are_its_own() -> None:
    out = _run("""
import json
import pyroute2
from manetd.net.pyroute2_parts import pyroute2_module
print(json.dumps({"same": pyroute2_module("iproute.linux").AsyncIPRoute is pyroute2.AsyncIPRoute,
                  "iw": pyroute2_module("iwutil").IW is pyroute2.IW}))
""")
    assert out == {"same": True, "iw": True}


@pytest.mark.netns
def test_the_neighbour_table_of_one_interface_is_what_ip_neigh_shows(netns: Netns) -> None:
    netns.ip("neigh", "add", "10.99.0.2", "lladdr", "02:00:00:00:00:02", "dev", "v0", "nud", "permanent")
    netns.ip("-6", "neigh", "add", "fd99::5", "lladdr", "02:00:00:00:00:05", "dev", "v0", "nud", "permanent")
    netns.ip("neigh", "add", "10.98.0.7", "lladdr", "02:00:00:00:00:07", "dev", "v1", "nud", "permanent")
    sock = RouteSocket(netns=netns.name)
    try:
        v0 = int(json.loads(netns.ip("-j", "link", "show", "v0").stdout)[0]["ifindex"])
        got = {(str(n.get_attr("NDA_DST")), str(n.get_attr("NDA_LLADDR"))) for n in sock.neighbours(v0)
               if n.get_attr("NDA_LLADDR")}
    finally:
        sock.close()
    assert ("10.99.0.2", "02:00:00:00:00:02") in got and ("fd99::5", "02:00:00:00:00:05") in got
    assert all(dst != "10.98.0.7" for dst, _ in got)  # v1's entry is not v0's
