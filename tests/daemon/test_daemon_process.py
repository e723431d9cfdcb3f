"""``manetd run`` as a child process on fake devices (real ptys), static routes and
fake peers over loopback UDP: readiness, status, rate, watchdog, SIGTERM."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from manetd.daemon.status import StatusError
from manetd.daemon.status_query import query_status
from manetd.geometry import Pose, wrap_angle
from manetd.testing.daemon_harness import DAEMON_ADDRESS, DaemonRehearsal, FakePeers

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.fixture
def rehearsal() -> Iterator[DaemonRehearsal]:
    r = DaemonRehearsal(watchdog_usec=400_000)
    try:
        yield r
    finally:
        r.close()


def test_daemon_process_ready_status_rate_and_sigterm_stops_wheels(rehearsal: DaemonRehearsal) -> None:
    r = rehearsal
    assert r.khepera is not None and r.notify is not None
    ready = r.start()
    assert ready["READY"] == "1"
    first = r.status()  # READY is sent only once the status socket serves
    assert first["node"] == "r1" and first["kind"] == "robot"
    assert set(first["pose"]) == {"x_m", "y_m", "theta_rad"}

    with r.peers(["base", "agent"]):
        # base at (0, 0) and agent at (10, 0) beacon; off the path, r1 (at x = 2 m)
        # heads for equal distance from its first hops: the wheels turn
        moving = r.khepera.wait_for_command(lambda c: not c.is_stop, 0.0, 15.0)
        assert moving is not None, r.log()
        # one more second of control ticks, measured on the fake robot's wire
        later = r.khepera.wait_for_command(lambda c: True, moving.time_s + 1.0, 5.0)
        assert later is not None
        cmds = [c for c in r.khepera.speed_commands() if moving.time_s <= c.time_s <= later.time_s]
        # forged datagram: counted, nothing else changes
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.11", 0))  # the agent's address, wrong key
            s.sendto(b"\x9e" + bytes(60), (DAEMON_ADDRESS, r.port))
        # the datagram is read and the status answer rebuilt by later ticks: on a busy
        # host that can take a few of them
        deadline = time.monotonic() + 5.0
        st = r.status()
        while st["rejected"].get("bad_mac", 0) < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
            st = r.status()
        human = subprocess.run([sys.executable, "-m", "manetd.cli", "status", "--socket", str(r.status_path)],
                               capture_output=True, text=True, timeout=30)
        raw = subprocess.run([sys.executable, "-m", "manetd.cli", "status", "--json", "--config",
                              str(r.config_path)], capture_output=True, text=True, timeout=30)
    assert human.returncode == 0, human.stderr
    assert "role off_path" in human.stdout and "neighbours  agent, base" in human.stdout
    assert "period error p50" in human.stdout
    assert raw.returncode == 0 and json.loads(raw.stdout)["node"] == "r1"
    # 20 Hz control: one wheel command per tick (the serial worker sends only the
    # latest when an exchange outlasts a period, so a loaded host may see fewer)
    assert 14 <= len(cmds) - 1 <= 23
    assert st["role"] == "off_path"
    assert st["neighbours"] == ["agent", "base"]
    assert st["path"]["hop_to_base"] == "base" and st["path"]["hop_to_agent"] == "agent"
    assert st["laser"] == "fresh" and st["driving"] == "driving"
    assert st["loop"]["rate_hz"] == pytest.approx(20.0, rel=0.15)
    assert st["loop"]["period_s"] == 0.05 and st["loop"]["ticks"] >= 20
    assert st["rejected"].get("bad_mac", 0) == 1
    assert st["healthy"] is True and not st["task_failures"]
    assert st["pose"]["x_m"] != first["pose"]["x_m"]  # odometry follows the wheels
    # WATCHDOG=1 pings from the control loop (every 0.1 s for WATCHDOG_USEC 0.4 s)
    assert len(r.notify.times("WATCHDOG")) >= 5

    sent_before = len(r.khepera.speed_commands())
    assert r.terminate() == 0
    after = r.khepera.speed_commands()[sent_before - 1:]
    stops = [i for i, c in enumerate(after) if c.is_stop]
    assert stops, "no stop command after SIGTERM"
    assert after[-1].is_stop and all(c.is_stop for c in after[stops[0]:])
    assert r.khepera.wheel_speeds_mps == (0.0, 0.0)
    assert r.notify.times("STOPPING")
    assert not r.status_path.exists()
    with pytest.raises(StatusError):
        query_status(r.status_path, 0.5)
    gone = subprocess.run([sys.executable, "-m", "manetd.cli", "status", "--socket", str(r.status_path)],
                          capture_output=True, text=True, timeout=30)
    assert gone.returncode == 1 and "is manetd running?" in gone.stderr


def test_stalled_wheels_stop_the_watchdog_pings_until_they_answer(rehearsal: DaemonRehearsal) -> None:
    r = rehearsal
    assert r.khepera is not None and r.notify is not None
    r.start()
    with r.peers(["base", "agent"]):
        assert r.khepera.wait_for_command(lambda c: not c.is_stop, 0.0, 15.0) is not None
        r.notify.wait_until(lambda f: "WATCHDOG" in f)
        r.khepera.stall()  # the robot's serial link stops answering
        t_stall = time.monotonic()
        t_bad, _ = r.notify.wait_until(lambda f: "UNHEALTHY" in f.get("STATUS", ""), t_stall, 10.0)
        st = r.status()  # the loop itself runs: the status socket answers
        t_resume = time.monotonic()
        r.khepera.resume()
        t_back, _ = r.notify.wait_until(lambda f: "WATCHDOG" in f, t_resume, 10.0)
    assert st["healthy"] is False and st["parts"]["wheels"]["failures"] >= 1
    pings = r.notify.times("WATCHDOG")
    last_before = max(p for p in pings if p < t_resume)
    # silent from (at most) the wheels' staleness limit after the stall until resumed
    assert last_before < t_stall + 0.8
    assert not [p for p in pings if t_bad <= p < t_resume]
    assert t_back - last_before >= t_resume - t_stall - 0.8
    assert r.terminate() == 0
    assert r.khepera.speed_commands()[-1].is_stop


def _pose_off(st: dict[str, Any], truth: Pose) -> tuple[float, float]:
    """Distance (m) and heading difference (deg) of a status pose from ``truth``."""
    p = st["pose"]
    return (math.hypot(p["x_m"] - truth.x_m, p["y_m"] - truth.y_m),
            abs(math.degrees(wrap_angle(p["theta_rad"] - truth.theta_rad))))


def test_kill_9_while_turning_then_restart_knows_where_the_robot_is() -> None:
    # r1 starts facing away from where the Brain sends it (between base and agent):
    # it turns. Killed mid-turn, its motor watchdog dies with it and the robot turns
    # on; `manetd stop-wheels` (the unit's ExecStopPost=) stops it; the daemon,
    # started again with the same configuration, takes up its pose from the state
    # file and the encoders.
    with DaemonRehearsal(overrides={"initial_pose": {"x_m": 2.0, "y_m": 0.5, "theta_rad": 2.8}},
                         watchdog_usec=None) as r:
        assert r.khepera is not None
        r.start()
        with r.peers(["base", "agent"]):
            first = r.khepera.wait_for_command(lambda c: not c.is_stop, 0.0, 15.0)
            assert first is not None, r.log()
            # killed while its latest command still turns it (on a busy machine a
            # turning command found in the history may be long past: the turn done)
            deadline = time.monotonic() + 10.0
            while True:
                cmds = r.khepera.speed_commands()
                last = cmds[-1] if cmds else None
                if (last is not None and last.time_s > first.time_s + 0.6 and (
                        last.left_units * last.right_units < 0
                        or abs(last.left_units - last.right_units) > 4000)):
                    break
                assert time.monotonic() < deadline, cmds[-5:]
                time.sleep(0.01)
            assert r.kill() == -signal.SIGKILL
            t_kill = time.monotonic()
        time.sleep(0.8)
        # nobody stops the wheels: the driver's watchdog was a thread of the process
        assert r.khepera.wheel_speeds_mps != (0.0, 0.0)
        stop = subprocess.run([sys.executable, "-m", "manetd.cli", "stop-wheels", "--config",
                               str(r.config_path)], capture_output=True, text=True, timeout=60)
        assert stop.returncode == 0, stop.stderr
        after_kill = [c for c in r.khepera.speed_commands() if c.time_s > t_kill]
        assert [(c.left_units, c.right_units) for c in after_kill] == [(0, 0)]
        truth = r.khepera.pose
        # the robot is now where a daemon starting from initial_pose would be wrong by
        # more than twice the tolerances asserted below (3 cm, 2 degrees): the test
        # tells resuming from the state file from starting afresh (how far it turned
        # before the stop depends on the machine's load)
        moved_m = math.hypot(truth.x_m - 2.0, truth.y_m - 0.5)
        turned_deg = abs(math.degrees(wrap_angle(truth.theta_rad - 2.8)))
        assert moved_m > 0.06 or turned_deg > 4.0, truth

        r.start()  # the same configuration: initial_pose still says (2.0, 0.5, 2.8)
        st = r.status()
        dist, heading = _pose_off(st, r.khepera.pose)
        resume = st["parts"]["wheels"]["resume"]
        assert r.terminate() == 0
    assert resume["resumed"] is True and resume["down_s"] >= 0.8, resume
    assert dist < 0.03 and heading < 2.0, (st["pose"], truth)


def test_run_rejects_a_broken_configuration(tmp_path: Path) -> None:
    bad = tmp_path / "robot.yaml"
    bad.write_text("node: {id: r1, kind: robot}\n"
                   "team: {base: base, agent: agent, roster: {base: 10.0.0.1}}\n")
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "run", "--config", str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert f"{bad}: team.agent: 'agent' is not in the roster" in p.stderr
    assert "fix:" in p.stderr


def test_run_refuses_a_missing_team_key(tmp_path: Path) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text((Path(__file__).parents[2] / "configs" / "robot.yaml").read_text().replace(
        "/etc/manetd/team.key", str(tmp_path / "none.key")))
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "run", "--config", str(cfg)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "none.key: team key file not found" in p.stderr
    assert f"manetd keygen {tmp_path / 'none.key'}" in p.stderr


def test_base_runs_without_devices_and_beacons_to_its_neighbours(tmp_path: Path) -> None:
    from manetd.testing.daemon_harness import FakePeers, NotifyListener, free_udp_port

    key = tmp_path / "team.key"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o600)
    port = free_udp_port("127.0.0.20")
    roster = {"base": "127.0.0.20", "agent": "127.0.0.21", "r1": "127.0.0.22"}
    cfg = (CONFIGS / "base.yaml").read_text()
    cfg = cfg.replace("10.42.0.1\n", "127.0.0.20\n").replace("10.42.0.2\n", "127.0.0.21\n")
    cfg = cfg.replace("10.42.0.11", "127.0.0.22").replace("10.42.0.12", "127.0.0.23")
    cfg = cfg.replace("10.42.0.13", "127.0.0.24").replace("10.42.0.14", "127.0.0.25")
    cfg = cfg.replace("/etc/manetd/team.key", str(key)).replace("port: 7070", f"port: {port}")
    cfg = cfg.replace("/run/manetd/status.sock", str(tmp_path / "s.sock"))
    cfg = cfg.replace("interface: wlan0", "interface: lo")  # the beacon socket binds to it
    cfg = cfg.replace("delivery: broadcast", "delivery: unicast")  # loopback has no broadcast
    cfg = cfg.replace("    source: netlink\n", "    source: static\n    static_routes: {r1: r1, agent: r1}\n")
    path = tmp_path / "base.yaml"
    path.write_text(cfg)
    notify = NotifyListener(tmp_path / "n.sock")
    env = {**os.environ, "NOTIFY_SOCKET": str(notify.path)}
    proc = subprocess.Popen([sys.executable, "-m", "manetd.cli", "run", "--config", str(path)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        notify.wait_for("READY")
        with FakePeers(key.read_bytes(), {"r1": (roster["r1"], (5.0, 0.0))}, (roster["base"], port),
                       daemon="base") as peer:
            assert peer.wait_received(5)  # the base's beacons reach its one-hop neighbour
            st = query_status(tmp_path / "s.sock")
        assert st["role"] == "base" and st["neighbours"] == ["r1"] and st["laser"] == "none"
        assert st["healthy"] is True and st["parts"]["link"]["accepted"] >= 1
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGINT)  # Ctrl-C stops it as SIGTERM does
        out = proc.communicate(timeout=15)[0]
        notify.close()
    assert proc.returncode == 0, out
    assert notify.times("STOPPING") and not (tmp_path / "s.sock").exists()


def test_run_refuses_simulated_devices(tmp_path: Path) -> None:
    key = tmp_path / "team.key"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o640)
    cfg = tmp_path / "robot.yaml"
    cfg.write_text((CONFIGS / "robot.yaml").read_text().replace("/etc/manetd/team.key", str(key))
                   .replace("    backend: urg\n", "    backend: sim\n"))
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "run", "--config", str(cfg)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    # refused as any unknown backend, naming the key and what it may be
    assert "hardware.laser.backend: 'sim' is not one of ['urg', 'none']" in p.stderr, p.stderr


def test_fake_peers_whose_address_cannot_be_bound_say_so() -> None:
    # 10.255.255.7 is no address of this host: the bind's OSError reaches the caller
    # (it was masked by an AttributeError from close(), which ran before the thread existed)
    with pytest.raises(OSError, match="assign requested address"):
        FakePeers(os.urandom(32), {"base": ("10.255.255.7", (0.0, 0.0))}, ("127.0.0.1", 9))
