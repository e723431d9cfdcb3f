"""Without the plot extra (matplotlib missing) ``manetd sim`` names the extra to install and
still writes the report's data files."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from manetd.cli import main

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


@pytest.fixture
def no_matplotlib(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every ``import matplotlib...`` raises ImportError, as in ``pip install manetd``."""
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, "matplotlib", None)


def test_sim_without_matplotlib_names_the_extra_and_writes_metrics(
        no_matplotlib: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "report"
    assert main(["sim", str(SCENARIOS / "agent_alone.yaml"), "--out", str(out), "--duration", "2",
                 "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "matplotlib is not installed" in captured.err
    assert "pip install 'manetd[plot]'" in captured.err
    assert {p.name for p in out.iterdir()} == {"metrics.json", "trace.npz", "telemetry.npz"}
    assert json.loads((out / "metrics.json").read_text())["sim_time_s"] == pytest.approx(2.0)
    assert "plots" not in captured.out.splitlines()[-1]
