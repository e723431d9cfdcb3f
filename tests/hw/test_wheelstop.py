"""``manetd stop-wheels``: zero speed on the wire of a Khepera III whose daemon is gone
(the unit's ``ExecStopPost=``, the testbed after a kill)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import serial
import yaml

from manetd.hw.fake_khepera import FakeKhepera
from manetd.hw.khepera_codec import set_speed_command
from manetd.hw.wheelstop import STOP_LINE


def test_stop_line_is_the_codecs_zero_speed() -> None:
    assert set_speed_command(0, 0) == STOP_LINE


def test_stop_wheels_puts_zero_speed_on_the_wire_of_a_robot_left_turning(tmp_path: Path) -> None:
    with FakeKhepera() as fake:
        # a daemon's last command before it died: the robot turns on
        with serial.serial_for_url(fake.port, timeout=0.5) as port:
            port.write(b"D,l3000,l-3000\n")
            assert port.read_until(b"\n").strip() == b"d"
        t_dead = time.monotonic()
        assert fake.wheel_speeds_mps[0] > 0.0
        cfg = tmp_path / "robot.yaml"
        cfg.write_text(yaml.safe_dump({"node": {"id": "r1"},
                                       "hardware": {"base": {"backend": "khepera3",
                                                             "url": fake.port}}}))
        p = subprocess.run([sys.executable, "-m", "manetd.cli", "stop-wheels", "--config", str(cfg)],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stderr
        assert "wheels stopped" in p.stdout
        wire = [c for c in fake.speed_commands() if c.time_s > t_dead]
        assert fake.wheel_speeds_mps == (0.0, 0.0)
    assert [(c.left_units, c.right_units) for c in wire] == [(0, 0)]


def test_stop_wheels_exit_status_says_what_happened(tmp_path: Path) -> None:
    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "manetd.cli", "stop-wheels", *args],
                              capture_output=True, text=True, timeout=60)

    base = tmp_path / "base.yaml"
    base.write_text("hardware: {base: {backend: none}}\n")
    assert run("--config", str(base)).returncode == 0  # no wheels: nothing to stop
    other = tmp_path / "other.yaml"
    other.write_text("hardware: {base: {backend: sim}}\n")
    unknown = run("--config", str(other))  # not in the backend table: named, with the choices
    assert unknown.returncode == 2 and "unknown backend 'sim'" in unknown.stderr
    gone = run(str(tmp_path / "ttyS9"), "--tries", "1")
    assert gone.returncode == 1 and "cannot open" in gone.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("hardware: {base: {url: 5}}\n")
    wrong = run("--config", str(bad))
    assert wrong.returncode == 2 and "hardware.base.url: is not a str" in wrong.stderr
    assert run().returncode == 2
    with FakeKhepera() as fake:
        fake.reject("D")  # a robot that never takes the stop
        refused = run(fake.port, "--tries", "2", "--timeout", "0.1")
    assert refused.returncode == 1 and "not acknowledged after 2 tries" in refused.stderr
