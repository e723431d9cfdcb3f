"""``manetd laser`` / ``manetd drive`` against the fakes, as the README shows them,
and the fakes runner."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from manetd.cli import main
from manetd.hw.fake_khepera import FakeKhepera
from manetd.hw.fake_urg import FakeUrg
from manetd.hw.urg import UrgDriver


def test_laser_json_lines(capsys: pytest.CaptureFixture[str]) -> None:
    vals = [1500] * 682
    vals[5] = 0
    with FakeUrg(lambda: __import__("numpy").array(vals), scan_period_s=0.02) as f:
        assert main(["laser", f.port, "--scans", "3", "--json"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) == 4
    assert lines[0]["pp"]["AMIN"] == "44" and lines[0]["vv"]["PROT"] == "SCIP 2.0"
    for s in lines[1:]:
        assert len(s["ranges_m"]) == 682 and s["ranges_m"][5] is None
        assert s["ranges_m"][6] == 1.5 and s["error_codes"] == {"5": 0}
    assert lines[1]["timestamp_ms"] < lines[2]["timestamp_ms"]


def test_laser_text_and_bad_port(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["laser", "--fake", "--scans", "1"]) == 0
    out = capsys.readouterr().out
    assert "PP AMIN: 44" in out and "steps 44..725 (682)" in out and "scan 1:" in out
    assert main(["laser", "/nonexistent/ttyACM9"]) == 1
    assert "cannot open /nonexistent/ttyACM9" in capsys.readouterr().err


def test_drive_prints_sensors_and_stops(capsys: pytest.CaptureFixture[str]) -> None:
    with FakeKhepera() as f:
        assert main(["drive", f.port, "--speed", "0.1,0.1", "--seconds", "0.4", "--json",
                     "--rate", "10"]) == 0
        cmds = f.speed_commands()
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) >= 3
    last = lines[-1]
    assert last["odometry"]["x_m"] == pytest.approx(0.04, abs=0.015)
    assert len(last["ir"]) == 11 and last["battery"]["voltage_v"] == pytest.approx(7.4)
    assert any(c.left_units == 21872 for c in cmds)
    assert cmds[-1].is_stop


def test_drive_rejects_bad_speed(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["drive", "--fake", "--speed", "fast"])
    assert "LEFT,RIGHT" in capsys.readouterr().err


def test_drive_ctrl_c_stops_the_wheels_then_says_so(capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import manetd.hw.cli_drive as cli_drive

    calls = []
    real_sample = cli_drive._sample

    def sample_then_ctrl_c(d: object, t: float) -> dict[str, object]:
        calls.append(t)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_sample(d, t)  # type: ignore[arg-type]

    monkeypatch.setattr(cli_drive, "_sample", sample_then_ctrl_c)
    with FakeKhepera() as f:
        assert main(["drive", f.port, "--speed", "0.1,0.1", "--seconds", "5", "--rate", "20"]) == 130
        cmds = f.speed_commands()
    assert any(c.left_units == 21872 for c in cmds) and cmds[-1].is_stop
    assert "interrupted: wheels stopped (speed 0 sent), port closed" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["drive", "laser"])
def test_no_port_and_no_fake_is_a_usage_error(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command]) == 2
    assert f"manetd {command}: give a PORT (or --fake)" in capsys.readouterr().err


def test_laser_closes_its_fake_when_the_scans_raise(monkeypatch: pytest.MonkeyPatch) -> None:
    import manetd.hw.cli_laser as cli_laser
    import manetd.hw.fake_urg as fake_urg

    made: list[FakeUrg] = []

    class Recorded(FakeUrg):
        def __init__(self) -> None:
            super().__init__()
            made.append(self)

    def ctrl_c(d: UrgDriver, args: object) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(fake_urg, "FakeUrg", Recorded)
    monkeypatch.setattr(cli_laser, "_print_scans", ctrl_c)
    assert main(["laser", "--fake"]) == 130
    assert len(made) == 1 and not Path(made[0].port).exists()


def test_fakes_runner_serves_a_port(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "manetd.hw.fakes", "urg", "--link-dir",
                             str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        port = proc.stdout.readline().strip()
        assert port == str(tmp_path / "urg0")
        d = UrgDriver(port)
        try:
            assert d.connect().params.steps == 682
        finally:
            d.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()
    assert proc.returncode == 0
    assert not (tmp_path / "urg0").exists()


def test_configs_load_through_yamlconf() -> None:
    from manetd.hw.khepera_config import KheperaConfig
    from manetd.hw.urg_config import UrgConfig
    from manetd.yamlconf import ConfigError, build

    k = build(KheperaConfig, {"axle_m": 0.0886, "watchdog_timeout_s": 0.3}, "robot.yaml", "base")
    assert k.axle_m == 0.0886 and k.watchdog_timeout_s == 0.3
    u = build(UrgConfig, {"start_step": 100, "end_step": 600}, "robot.yaml", "laser")
    assert (u.start_step, u.end_step) == (100, 600)
    with pytest.raises(ConfigError, match=r"base\.axle_m: must be in \[0\.04425, 0\.177\] m, got -1\.0"):
        build(KheperaConfig, {"axle_m": -1.0}, "robot.yaml", "base")


def test_urg_over_spy_url(tmp_path: Path) -> None:
    """pyserial URLs work unchanged: spy:// logs the traffic of the same driver."""
    log = tmp_path / "spy.txt"
    with FakeUrg(scan_period_s=0.02) as f:
        d = UrgDriver(f"spy://{f.port}?file={log}")
        try:
            d.connect()
            d.start_streaming()
            deadline = time.monotonic() + 5.0
            while not d.poll():
                assert time.monotonic() < deadline, "no scan over spy://"
        finally:
            d.close()
    text = log.read_text()
    assert "QT" in text and "MD0044072501000" in text
