"""``--json`` on ``manetd check-config`` and ``manet-loss runs``: one JSON document on stdout
with what the text lines say."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from manetd import cli
from manetd.telemetry import report
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import TelemetryPacket, run_id_hex

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_check_config_json_gives_each_files_verdict(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text((CONFIGS / "robot.yaml").read_text().replace("rate_hz: 20", "rate_hz: -1", 1))
    good = CONFIGS / "base.yaml"
    assert cli.main(["check-config", "--no-files", "--json", str(good), str(bad)]) == 2
    captured = capsys.readouterr()
    files = json.loads(captured.out)["files"]
    assert [f["path"] for f in files] == [str(good), str(bad)]
    assert files[0]["ok"] is True and files[0]["problem"] is None and files[0]["kind"] == "base"
    assert files[1]["ok"] is False and "control.rate_hz" in files[1]["problem"]
    assert captured.err == ""


def test_manet_loss_runs_json_lists_every_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "t.db"
    with PacketStore.open(path) as st:
        st.begin_session(0, "x", False)
        for run, seqs in ((0xAA, [0, 1, 2, 5]), (0xBB, [0, 2])):
            for q in seqs:
                st.add(TelemetryPacket(run_id=run, seq=q, send_time_ns=q * 10**8), q * 10**8, "s")
        st.commit()
    assert report.main(["runs", str(path), "--json"]) == 0
    runs = json.loads(capsys.readouterr().out)
    assert runs == [{"run": run_id_hex(0xAA), "rows": 4, "span_s": pytest.approx(0.5)},
                    {"run": run_id_hex(0xBB), "rows": 2, "span_s": pytest.approx(0.2)}]
