"""The links view (``manetd links``, the status's ``links`` key): per neighbour the
routing daemon's own figures beside the beacon quality and the distance; a daemon
whose figures do not come is said so; odd status answers never crash the command.
(With real olsrd and babeld: tests/testbed/test_three_nodes.py.)"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from manetd.daemon.links_cli import render
from manetd.daemon.linktable import neighbour_links, routing_state
from manetd.daemon.status import StatusServer
from manetd.net.linkreader import LinkReader
from manetd.net.routes import roster_by_address

BRAIN = {
    "neighbours": [
        {"id": "r1", "x_m": 4.0, "y_m": 3.0, "rx": 0.9, "tx": 0.8, "quality": 0.72, "etx": 1.3888},
        {"id": "r2", "x_m": -6.0, "y_m": 0.0, "rx": None, "tx": None, "quality": None, "etx": None},
    ],
    "link_obs": {
        "r1": {"lq": 0.9, "nlq": 0.85, "etx": 1.307, "rxcost": None, "txcost": None, "cost": None,
               "signal_dbm": -61.0},
        "base": {"lq": 0.2, "nlq": 0.3, "etx": None, "rxcost": None, "txcost": None, "cost": None,
                 "signal_dbm": None},  # olsrd still lists it, no beacon of it is fresh; broken (inf)
    },
}
POSE = {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}


def test_rows_join_beacons_routing_figures_and_distance() -> None:
    rows = {r["id"]: r for r in neighbour_links(POSE, BRAIN, "olsrd")}
    assert list(rows) == ["base", "r1", "r2"]
    assert rows["r1"] == {"id": "r1", "distance_m": pytest.approx(5.0),
                          "beacon": {"rx": 0.9, "tx": 0.8, "quality": 0.72, "etx": 1.3888},
                          "routing": {"daemon": "olsrd", "lq": 0.9, "nlq": 0.85, "etx": 1.307},
                          "signal_dbm": -61.0}
    assert rows["r2"]["distance_m"] == pytest.approx(6.0) and rows["r2"]["routing"] is None
    assert rows["r2"]["beacon"] == {"rx": None, "tx": None, "quality": None, "etx": None}  # unmeasured yet
    assert rows["base"]["distance_m"] is None and rows["base"]["beacon"] is None
    assert rows["base"]["routing"] == {"daemon": "olsrd", "lq": 0.2, "nlq": 0.3, "etx": None}
    # under babeld, its costs are the routing figures
    babel = {"neighbours": BRAIN["neighbours"][:1],
             "link_obs": {"r1": {"rxcost": 256, "txcost": 279, "cost": 279}}}
    (row,) = neighbour_links(POSE, babel, "babeld")
    assert row["routing"] == {"daemon": "babeld", "rxcost": 256, "txcost": 279, "cost": 279}


@pytest.mark.parametrize("brain", [
    {}, {"error": "ValueError: boom"}, {"neighbours": "x", "link_obs": [1]},
    {"neighbours": [None, {"id": 5}, {"id": "r1", "x_m": "far", "rx": float("nan")}], "link_obs": {"r1": 3}},
])
def test_odd_snapshots_give_rows_or_none_never_raise(brain: dict[str, Any]) -> None:
    rows = neighbour_links({"x_m": None}, brain, "olsrd")
    assert all(r["distance_m"] is None and r["routing"] is None for r in rows)
    render(rows, routing_state(None), "olsrd")


def test_a_daemon_whose_figures_do_not_come_is_said_so() -> None:
    assert routing_state({"source": "olsrd", "daemon": "ok", "errors": {}}) == "olsrd: ok"
    line = routing_state({"source": "olsrd", "daemon": "unreachable: ConnectionRefusedError",
                          "errors": {"daemon_unreachable": 4}})
    assert line == ("olsrd: unreachable: ConnectionRefusedError (control goes on with the beacon-measured "
                    "quality); failed polls: daemon_unreachable 4")
    assert "source: none" in routing_state({"source": "none"}) and "source: none" in routing_state(None)


async def test_link_reader_says_whether_its_daemon_answers(short_tmp: Path) -> None:
    r = LinkReader("olsrd", roster_by_address({"r1": "10.0.0.1"}), endpoint="127.0.0.1:1")
    assert r.snapshot()["daemon"] == "starting"
    await r.poll(0.0)
    assert str(r.snapshot()["daemon"]).startswith("unreachable: ")
    assert LinkReader("none", {}).snapshot()["daemon"] == "none"


def manetd_links(socket: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """``manetd links`` as a child (blocking: run it off the loop that serves the socket)."""
    return subprocess.run([sys.executable, "-m", "manetd.cli", "links", "--socket", str(socket), *args],
                          capture_output=True, text=True, timeout=30, check=False)


async def test_manetd_links_command_text_and_json(short_tmp: Path) -> None:
    status: dict[str, Any] = {"pose": POSE, "links": neighbour_links(POSE, BRAIN, "olsrd"),
                              "parts": {"links": {"source": "olsrd", "daemon": "ok", "errors": {}}}}
    srv = StatusServer(short_tmp / "s.sock", lambda: status)
    await srv.start()
    try:
        text = (await asyncio.to_thread(manetd_links, srv.path)).stdout.splitlines()
        assert text[0] == "routing daemon  olsrd: ok"
        assert text[1].split() == ["neighbour", "dist_m", "rx", "tx", "quality", "etx", "olsrd_lq",
                                   "olsrd_nlq", "olsrd_etx", "dBm"]
        assert text[2].split() == ["base", "-", "-", "-", "-", "-", "0.200", "0.300", "-", "-"]
        assert text[3].split() == ["r1", "5.0", "0.90", "0.80", "0.72", "1.39",
                                   "0.900", "0.850", "1.31", "-61"]
        doc = json.loads((await asyncio.to_thread(manetd_links, srv.path, "--json")).stdout)
        assert doc["links"] == json.loads(json.dumps(status["links"]))
        assert doc["routing"]["summary"] == "olsrd: ok"
    finally:
        await srv.close()
    gone = await asyncio.to_thread(manetd_links, srv.path)
    assert gone.returncode == 1 and "manetd links:" in gone.stderr
