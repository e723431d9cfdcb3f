"""``manetd check-config`` checks every file and folder a configuration names as
``manetd run`` would use it, and refuses with the error ``run`` gives."""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from manetd.daemon import config_cli
from manetd.testing.daemon_harness import free_udp_port

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _check(path: Path, capsys: pytest.CaptureFixture[str], no_files: bool = False) -> tuple[int, str]:
    rc = config_cli.run(argparse.Namespace(files=[str(path)], no_files=no_files, json=False))
    out = capsys.readouterr()
    return rc, (out.err + out.out).strip()


def _run(path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "manetd.cli", "run", "--config", str(path)],
                          capture_output=True, text=True, timeout=60)


@pytest.fixture
def key(tmp_path: Path) -> Path:
    k = tmp_path / "team.key"
    k.write_bytes(bytes(range(32)))
    k.chmod(0o600)
    return k


def _robot(tmp_path: Path, key: Path, *edits: tuple[str, str]) -> Path:
    text = (CONFIGS / "robot.yaml").read_text().replace("/etc/manetd/team.key", str(key))
    text = text.replace("/run/manetd/status.sock", str(tmp_path / "run" / "status.sock"))
    for old, new in edits:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    return path


EKF = ("localization:\n  mode: odometry", "localization:\n  mode: ekf\n  map: corridor.yaml")


def test_ekf_map_missing_is_refused_with_the_error_run_gives(
        tmp_path: Path, key: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _robot(tmp_path, key, EKF)
    rc, line = _check(path, capsys)
    assert rc == 2
    assert line == (f"REJECTED {path}: {tmp_path / 'corridor.yaml'}: <top>: cannot read file: "
                    "No such file or directory (fix: check the path)")
    run = _run(path)
    assert run.returncode == 2
    assert run.stderr.strip() == "manetd: " + line.removeprefix(f"REJECTED {path}: ")


def test_ekf_map_that_is_not_a_map_is_refused(tmp_path: Path, key: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    path = _robot(tmp_path, key, EKF)
    (tmp_path / "corridor.yaml").write_text("walls: [[0, 0, 1]]\n")
    rc, line = _check(path, capsys)
    assert rc == 2 and "corridor.yaml: walls[0]: expected [x1, y1, x2, y2] in m" in line
    (tmp_path / "corridor.yaml").write_text((CONFIGS / "maps" / "corridor.yaml").read_text())
    assert _check(path, capsys)[0] == 0  # the same file, a map now


def test_known_map_is_checked_and_its_walls_reach_the_brain(tmp_path: Path, key: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    from manetd.daemon.config import load_config
    from manetd.daemon.wiring import brain
    from manetd.worldmap import load_map

    path = _robot(tmp_path, key)
    path.write_text(path.read_text() + "map: corridor.yaml\n")  # relative to the config
    rc, line = _check(path, capsys)
    assert rc == 2 and f"{tmp_path / 'corridor.yaml'}: <top>: cannot read file" in line
    (tmp_path / "corridor.yaml").write_text((CONFIGS / "maps" / "corridor.yaml").read_text())
    assert _check(path, capsys)[0] == 0
    walls = load_map(CONFIGS / "maps" / "corridor.yaml").walls.tolist()
    assert [list(w) for w in brain(load_config(path)).prior.walls] == walls
    # without the key the prior is plain distance, as before
    assert brain(load_config(_robot(tmp_path, key))).prior.walls == ()


def test_status_socket_that_is_a_folder_is_refused_as_run_refuses_it(
        tmp_path: Path, key: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sock = tmp_path / "run" / "status.sock"
    sock.mkdir(parents=True)
    rc, line = _check(_robot(tmp_path, key), capsys)
    problem = f"{sock}: exists and is not a socket; remove it or choose another path"
    assert rc == 2 and line.endswith(f"status.socket: {problem}")
    # manetd run on a configuration without devices: the status server refuses the same
    port = free_udp_port()
    base = (CONFIGS / "base.yaml").read_text().replace("/etc/manetd/team.key", str(key))
    base = base.replace("/etc/manetd/telemetry.key", str(key))  # a key by the same rule
    base = base.replace("/run/manetd/status.sock", str(sock)).replace("port: 7070", f"port: {port}")
    base = base.replace("10.42.0.", "127.0.0.").replace("interface: wlan0", "interface: lo").replace(
        "source: netlink", "source: static\n    static_routes: {agent: agent}")
    path = tmp_path / "base.yaml"
    path.write_text(base)
    assert _check(path, capsys) == (2, f"REJECTED {path}: status.socket: {problem}")
    run = _run(path)
    assert run.returncode == 1 and f"cannot start: StatusError: {problem}" in run.stderr


@pytest.mark.parametrize(("where", "problem"), [
    ("file/status.sock", "file: is not a folder, the socket cannot be made under it"),
    ("file/deeper/status.sock", "file: is not a folder, the socket cannot be made under it"),
    ("x" * 120 + ".sock", "bytes, longer than a Unix socket path may be (107)"),
])
def test_status_socket_paths_the_server_could_not_bind(
        tmp_path: Path, key: Path, capsys: pytest.CaptureFixture[str], where: str, problem: str) -> None:
    (tmp_path / "file").write_text("")
    path = _robot(tmp_path, key, (str(tmp_path / "run" / "status.sock"), str(tmp_path / where)))
    rc, line = _check(path, capsys)
    assert rc == 2 and "status.socket: " in line and problem in line


def test_a_live_socket_and_a_missing_folder_are_fine(tmp_path: Path, key: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert _check(_robot(tmp_path, key), capsys)[0] == 0  # run/ is made by the daemon
    (tmp_path / "run").mkdir()
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(tmp_path / "run" / "status.sock"))
        assert _check(_robot(tmp_path, key), capsys)[0] == 0


def test_serial_devices_must_be_character_devices(tmp_path: Path, key: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "urg").mkdir()
    path = _robot(tmp_path, key, ("url: /dev/urg", f"url: {tmp_path / 'urg'}"))
    rc, line = _check(path, capsys)
    assert rc == 2 and f"hardware.laser.url: {tmp_path / 'urg'}: a folder, not a serial port" in line
    (tmp_path / "tty").write_text("")
    path = _robot(tmp_path, key, ("url: /dev/ttyS1", f"url: {tmp_path / 'tty'}"))
    rc, line = _check(path, capsys)
    assert rc == 2 and "hardware.base.url: " in line and "not a character device" in line
    path = _robot(tmp_path, key, ("url: /dev/ttyS1", "url: /dev/null"),
                  ("url: /dev/urg", f"url: {tmp_path / 'absent'}"),
                  ("interface: wlan0", "interface: nosuch0"))
    rc, line = _check(path, capsys)
    assert rc == 0 and line.endswith(f"(not present now: {tmp_path / 'absent'}, interface nosuch0)")
    path = _robot(tmp_path, key, ("url: /dev/ttyS1", "url: /dev/null"), ("url: /dev/urg", "url: /dev/null"),
                  ("interface: wlan0", "interface: lo"))
    rc, line = _check(path, capsys)
    assert rc == 0 and "not present now" not in line


def test_sim_backend_is_refused_as_run_refuses_it(tmp_path: Path, key: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = _robot(tmp_path, key, ("backend: khepera3", "backend: sim"))
    rc, line = _check(path, capsys)
    # no such backend any more: refused by the configuration itself, naming the choices
    assert rc == 2 and "hardware.base.backend: 'sim' is not one of ['khepera3', 'none']" in line, line


def test_no_files_checks_the_configuration_only(tmp_path: Path, key: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "run" / "status.sock").mkdir(parents=True)
    assert _check(_robot(tmp_path, key, EKF), capsys, no_files=True)[0] == 0
