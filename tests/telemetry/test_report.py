"""``manet-loss``: run selection, listing, errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from manetd.telemetry.report import main
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import TelemetryPacket, run_id_hex


@pytest.fixture
def db(tmp_path: Path) -> Path:
    path = tmp_path / "t.db"
    with PacketStore.open(path) as st:
        st.begin_session(0, "x", False)
        for run, seqs in ((0xAA, [0, 1, 2, 5]), (0xBB, [0, 2, 1, 1])):
            for q in seqs:
                st.add(TelemetryPacket(run_id=run, seq=q, send_time_ns=q * 10**8), q * 10**8, "s")
        st.commit()
    return path


def test_one_run_by_id(db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r"
    assert main(["report", str(db), "--out", str(out), "--run", run_id_hex(0xBB), "--no-plots"]) == 0
    s = json.loads((out / f"{run_id_hex(0xBB)}-summary.json").read_text())
    assert (s["sent"], s["lost"], s["duplicates"], s["reordered"]) == (3, 0, 1, 1)
    assert not (out / f"{run_id_hex(0xAA)}-summary.json").exists()
    text = capsys.readouterr().out
    assert "sent 3  received 3  lost 0" in text and "not quoted" in text


def test_all_runs_and_listing(db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r"
    assert main(["report", str(db), "--out", str(out)]) == 0
    a = json.loads((out / f"{run_id_hex(0xAA)}-summary.json").read_text())
    assert (a["sent"], a["lost"], a["longest_outage_s"]) == (6, 2, pytest.approx(0.3))
    assert (out / f"{run_id_hex(0xAA)}-loss.png").stat().st_size > 1000
    assert len((out / "summary.csv").read_text().splitlines()) == 3
    capsys.readouterr()
    assert main(["runs", str(db)]) == 0
    assert capsys.readouterr().out.split()[0::5] == [run_id_hex(0xAA), run_id_hex(0xBB)]


def test_errors(db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(db), "--out", str(tmp_path / "r"), "--run", "cc"]) == 1
    assert "no run 00000000000000cc" in capsys.readouterr().err
    assert main(["report", str(db), "--out", str(tmp_path / "r"), "--run", "xyz"]) == 1
    assert "not hexadecimal" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "none.db"), "--out", str(tmp_path / "r")]) == 1
    assert "no such database file" in capsys.readouterr().err


def test_forged_rows_still_give_a_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A CRC-valid but hostile packet (huge seq, send time 146 years ahead) must not
    crash the report or exhaust memory: summary written, the time axis refused."""
    path = tmp_path / "t.db"
    with PacketStore.open(path) as st:
        st.begin_session(0, "x", False)
        st.add(TelemetryPacket(run_id=0xCC, seq=0, send_time_ns=0), 0, "s")
        st.add(TelemetryPacket(run_id=0xCC, seq=2**62 - 1, send_time_ns=2**62), 1, "s")
        st.commit()
    out = tmp_path / "r"
    assert main(["report", str(path), "--out", str(out)]) == 0
    s = json.loads((out / f"{run_id_hex(0xCC)}-summary.json").read_text())
    assert s["sent"] == 2**62 and s["received"] == 2
    assert not (out / f"{run_id_hex(0xCC)}-loss.png").exists()
    assert "implausible" in capsys.readouterr().err
