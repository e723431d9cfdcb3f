"""A testbed run whose report fails (any exception, here an ImportError as when the code
under a long run changed) keeps what the report is made from: the metrics, every log,
the daemons' recordings and the logger's database, beside the report directory; the
run's work directory still goes. The mission itself is stood in for (no namespaces)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from manetd.testbed import cli
from manetd.testbed import run as testbed_run

SCENARIO = Path(__file__).resolve().parents[2] / "configs" / "scenarios" / "testbed_short.yaml"


@pytest.mark.skipif(os.geteuid() != 0, reason="the testbed's command needs root")
def test_a_report_that_fails_keeps_the_runs_data(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    works: list[Path] = []

    def start(self: testbed_run.TestbedRun) -> None:  # what a mission leaves in the work directory
        works.append(self.work)
        (self.work / "recordings" / "agent").mkdir(parents=True)
        (self.work / "recordings" / "agent" / "agent-1.mcap").write_bytes(b"mcap")
        self.db.write_bytes(b"sqlite")
        (self.logs / "manetd-agent.log").write_text("ran\n")

    def finish(self: testbed_run.TestbedRun) -> dict[str, Any]:
        return {"max_agent_distance_m": 55.9, "crashes": []}

    def write_report(self: testbed_run.TestbedRun, metrics: dict[str, Any], out: Path,
                     plots: bool = True) -> Path:
        raise ImportError("cannot import name 'inlined' from 'manetd.sim.jit'")

    monkeypatch.setattr(testbed_run.TestbedRun, "start", start)
    monkeypatch.setattr(testbed_run.TestbedRun, "run_mission", lambda self: None)
    monkeypatch.setattr(testbed_run.TestbedRun, "finish", finish)
    monkeypatch.setattr(testbed_run.TestbedRun, "write_report", write_report)
    out = tmp_path / "report"
    rc = cli.main([str(SCENARIO), "--out", str(out), "--state-dir", str(tmp_path / "state"), "--quiet"])
    assert rc == 1
    kept = tmp_path / "report.failed-logs"
    assert (kept / "recordings" / "agent" / "agent-1.mcap").read_bytes() == b"mcap"
    assert (kept / "loss.sqlite").read_bytes() == b"sqlite"
    assert (kept / "manetd-agent.log").read_text() == "ran\n"
    assert json.loads((kept / "metrics.json").read_text())["max_agent_distance_m"] == 55.9
    assert not out.exists() and works and not works[0].exists()
