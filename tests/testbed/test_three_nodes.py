"""Three nodes in a line, base - robot - agent, every process real, under olsrd (from
the shipped configs/olsrd.conf) and under babeld: when the direct base-agent link is
cut, the routing daemon routes via the robot within 8 s and the robot's ``manetd
status`` puts it on the path between the base and the agent; UDP from the agent
reaches the base over the two hops (the relay's kernel forwards); ``manetd links`` on the
agent shows the routing daemon's own figures of its link to the robot (olsrd LQ, NLQ,
ETX; babeld rxcost, txcost, cost) beside the beacon quality and the distance. Each
takes about 10-20 s.

A routing daemon that exits at start fails the run with its binary and log named, an
olsrd missing from PATH fails it naming olsrd and how to build it; either leaves
nothing behind (the ``make_run`` fixture checks namespaces, pids and links)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from manetd.cli import main as cli_main
from manetd.daemon.linktable import ROUTING_FIELDS
from manetd.daemon.status_query import query_status
from manetd.testbed import netns
from manetd.testbed.netns import Mesh, ns_cmd
from manetd.testbed.olsr import SHIPPED_CONF

pytestmark = pytest.mark.netns

RECV = (
    "import socket,sys; s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM); "
    "s.bind((sys.argv[1],47001)); s.settimeout(5); print(s.recvfrom(100)[0].decode())"
)
SEND = (
    "import socket,sys,time\n"
    "s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM)\n"
    "for _ in range(10):\n s.sendto(b'probe',(sys.argv[1],47001)); time.sleep(0.05)"
)


def udp_probe(mesh: Mesh, src: str, dst: str) -> bool:
    """Whether a UDP datagram from ``src`` reaches ``dst`` (in our namespaces only)."""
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


@pytest.mark.parametrize("daemon", ["olsrd", "babeld"])
def test_cut_link_routes_via_robot_and_robot_is_on_path(make_run: Callable[..., Any], daemon: str,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    run = make_run("testbed_three", stop_when_finished=False, daemon=daemon)
    run.start()
    base, robot = run.mesh.address("base"), run.mesh.address("robot")
    # all three in range: the agent reaches the base directly, the robot is not needed
    assert run.run_until(lambda: run.mesh_routes("agent").get(base) == base, 20.0)
    t_cut = time.monotonic()
    run.block("base", "agent")
    assert run.emu.loss_percent("base", "agent") == 100
    assert run.emu.loss_percent("agent", "robot") == 0

    def robot_on_path() -> bool:
        st = run.poller.latest("robot", max_age_s=1.0) or {}
        return bool(st.get("on_path")) and st.get("predecessor") == "base" \
            and st.get("successor") == "agent"

    assert run.run_until(lambda: run.mesh_routes("agent").get(base) == robot, 8.0), \
        f"no route via the robot 8 s after the cut: {run.mesh_routes('agent')}"
    t_route = time.monotonic() - t_cut
    assert run.run_until(robot_on_path, max(0.1, 8.0 - (time.monotonic() - t_cut))), \
        f"robot's status after the cut: {run.poller.latest('robot')}"
    t_path = time.monotonic() - t_cut
    assert udp_probe(run.mesh, "agent", "base"), "no UDP from the agent to the base via the robot"
    # the status socket itself (not only the poller's copy) says so
    st = query_status(run.poller.sockets["robot"])
    assert st["on_path"] and st["path"]["hop_to_base"] == "base" \
        and st["path"]["hop_to_agent"] == "agent"
    # the agent's daemon reads its routing daemon's routes (olsrd: the shipped RtProto)
    agent = query_status(run.poller.sockets["agent"])
    assert agent["path"]["hop_to_base"] == "robot"
    assert agent["parts"]["links"]["source"] == daemon
    def manetd_links(*args: str) -> str:  # the command in-process (a child would cost a second)
        assert cli_main(["links", *args, "--socket", str(run.poller.sockets["agent"]), "--timeout", "5"]) == 0
        return str(capsys.readouterr().out)

    links = json.loads(manetd_links("--json"))
    assert links["routing"]["source"] == daemon and links["routing"]["daemon"] == "ok", links["routing"]
    row = next(r for r in links["links"] if r["id"] == "robot")
    assert row["routing"]["daemon"] == daemon, row
    assert all(row["routing"][f] is not None for f in ROUTING_FIELDS[daemon]), row
    assert row["beacon"]["quality"] is not None and row["beacon"]["quality"] > 0.5, row  # a clean link
    assert 8.0 < row["distance_m"] < 10.0, row  # agent at 19 m (stays near it), robot at 10 m
    text = manetd_links()
    assert text.startswith(f"routing daemon  {daemon}: ok") and "\nrobot " in text, text
    with capsys.disabled():
        print(text)
    print(f"{daemon}: route via the robot after {t_route:.1f} s, robot on the path after {t_path:.1f} s")
    metrics = run.finish()
    assert metrics["routing_daemon"] == daemon
    assert not metrics["crashes"], metrics["crashes"]
    assert all(e["returncode"] == 0 for exits in metrics["process_exits"].values() for e in exits)


def test_olsrd_that_exits_at_start_fails_the_run_naming_it(make_run: Callable[..., Any],
                                                           tmp_path: Path) -> None:
    bad = tmp_path / "olsrd.conf"  # templates fine, olsrd refuses it
    bad.write_text(SHIPPED_CONF.read_text().replace("LinkQualityLevel    2", "LinkQualityLevel    7"))
    run = make_run("testbed_three", daemon="olsrd", olsrd_conf=bad, warmup_timeout_s=20.0)
    t0 = time.monotonic()
    with pytest.raises(netns.TestbedError, match=r"olsrd \(node \w+\) exited with status") as err:
        run.start()
    assert "install-sysdeps" in str(err.value) and time.monotonic() - t0 < 15.0
    assert run.close() == []  # as tools/testbed does on a failure; the fixture checks the rest
    assert run.routing and all(not p.alive for p in run.routing.values())


def test_missing_olsrd_fails_the_run_naming_it_and_how_to_build_it(make_run: Callable[..., Any],
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from manetd.testbed import olsr

    def without_olsrd(dirs: list[str]) -> list[str]:
        return [d for d in dirs if d and not Path(d, "olsrd").exists()]

    monkeypatch.setenv("PATH", ":".join(without_olsrd(os.environ["PATH"].split(":"))))
    monkeypatch.setattr(olsr, "SEARCH_PATH", tuple(without_olsrd(list(olsr.SEARCH_PATH))))
    run = make_run("testbed_three", daemon="olsrd")
    with pytest.raises(netns.TestbedError, match=r"olsrd is not installed \(no olsrd on PATH") as err:
        run.start()
    assert "tools/install-sysdeps" in str(err.value) and "../shared/third_party/olsrd" in str(err.value)
    assert not run.routing  # nothing started; the fixture checks namespaces, pids and links
    assert run.close() == []
