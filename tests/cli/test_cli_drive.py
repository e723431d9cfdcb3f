"""``manetd drive`` says when it scales a speed down, and Ctrl-C stops the wheels and says so."""

from __future__ import annotations

import time

import pytest

from manetd.cli import main
from manetd.hw import cli_drive
from manetd.hw.fake_khepera import FakeKhepera
from manetd.hw.khepera_config import KheperaConfig


def test_drive_says_when_it_clamps_a_speed(capsys: pytest.CaptureFixture[str]) -> None:
    top = KheperaConfig().max_wheel_speed_mps
    with FakeKhepera() as f:
        assert main(["drive", f.port, "--speed", f"{2 * top:g},{top:g}", "--seconds", "0.1",
                     "--json", "--rate", "10"]) == 0
    err = capsys.readouterr().err
    assert f"is above the robot's max_wheel_speed_mps {top:g}" in err
    assert f"driving at {top:.4g},{top / 2:.4g} m/s" in err


def test_drive_within_the_limit_says_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    with FakeKhepera() as f:
        assert main(["drive", f.port, "--speed", "0.1,-0.1", "--seconds", "0.1", "--json"]) == 0
    assert capsys.readouterr().err == ""


def test_ctrl_c_stops_the_wheels_and_says_so(monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    class SecondSleepInterrupts:  # the command's clock; the fake's threads keep the real one
        monotonic = staticmethod(time.monotonic)
        calls = 0

        def sleep(self, s: float) -> None:
            self.calls += 1
            if self.calls == 2:
                raise KeyboardInterrupt
            time.sleep(s)

    monkeypatch.setattr(cli_drive, "time", SecondSleepInterrupts())
    with FakeKhepera() as f:
        assert main(["drive", f.port, "--speed", "0.1,0.1", "--seconds", "30", "--json"]) == 130
        cmds = f.speed_commands()
    assert any(c.left_units != 0 for c in cmds) and cmds[-1].is_stop
    assert "interrupted: wheels stopped" in capsys.readouterr().err
