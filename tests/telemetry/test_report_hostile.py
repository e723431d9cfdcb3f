"""``manet-loss report`` on what a database can hold: forged datagrams (CRC-valid,
in the wire's ranges) and rows no logger writes. A bad run is reported as bad,
with the reason, and every other run's files, ``summary.csv`` and
``rejects.json`` are still written; the analysis raises only its own error."""

from __future__ import annotations

import csv
import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from manetd.telemetry.analysis import MAX_SERIES_S, AnalysisError, loss_series, summarise
from manetd.telemetry.loss_plots import MAX_PLOT_BARS
from manetd.telemetry.report import main
from manetd.telemetry.seqtrack import RunTracker
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import MAX_SEQ, TelemetryPacket, run_id_hex

GOOD, FALLING, HUGE, NEGATIVE, TEXT = 0xA1, 0xB2, 0xC3, 0xD4, 0xE5
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


@pytest.fixture
def forged_db(tmp_path: Path) -> Path:
    """A good run between hostile ones; the last two only a hand-edited file holds."""
    path = tmp_path / "t.db"
    with PacketStore.open(path) as st:
        st.begin_session(0, "x", False)

        def add(run: int, seq: int, send_ns: int) -> None:
            st.add(TelemetryPacket(run_id=run, seq=seq, send_time_ns=send_ns), 0, "s")

        add(FALLING, 5, 2 * 10**9)  # seqs 5 and 6 with decreasing send times
        add(FALLING, 6, 1 * 10**9)
        for q in (0, 1, 2, 4):
            add(GOOD, q, q * 10**8)
        add(HUGE, MAX_SEQ, INT64_MAX)  # the largest seq, sent at the end of time
        add(NEGATIVE, 3, 0)
        add(TEXT, 0, 0)
        st.add_reject("bad_checksum", "10.0.0.9")
        st.commit()
    with sqlite3.connect(path) as conn:  # what no logger writes: a hand-edited file
        conn.execute("UPDATE packets SET seq = -7 WHERE run_id = ?", (NEGATIVE,))
        conn.execute("UPDATE packets SET send_ns = 'soon' WHERE run_id = ?", (TEXT,))
    return path


def test_bad_runs_are_reported_and_the_others_written(
        forged_db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r"
    assert main(["report", str(forged_db), "--out", str(out)]) == 0
    err = capsys.readouterr().err

    good = json.loads((out / f"{run_id_hex(GOOD)}-summary.json").read_text())
    assert (good["sent"], good["lost"], good["problem"]) == (5, 1, None)
    assert (out / f"{run_id_hex(GOOD)}-loss.png").stat().st_size > 1000

    falling = json.loads((out / f"{run_id_hex(FALLING)}-summary.json").read_text())
    assert (falling["sent"], falling["received"], falling["lost"]) == (7, 2, 5)
    assert falling["duration_s"] >= 0.0 and falling["longest_outage_s"] >= 0.0
    series = (out / f"{run_id_hex(FALLING)}-loss_per_second.csv").read_text().splitlines()
    assert series == ["t_s,sent,received,lost", "0,7,2,5"]  # sent at one clock reading

    huge = json.loads((out / f"{run_id_hex(HUGE)}-summary.json").read_text())
    assert huge["sent"] == 2**62 and "implausible" not in (huge["problem"] or "")
    assert (out / f"{run_id_hex(HUGE)}-loss_per_second.csv").exists()

    for run, why in ((NEGATIVE, "sequence number -7 is outside [0, 2**62)"),
                     (TEXT, "is not a 64-bit integer")):
        bad = json.loads((out / f"{run_id_hex(run)}-summary.json").read_text())
        assert bad["problem"].startswith("bad run, no summary: ") and why in bad["problem"]
        assert bad["rows"] == 1
        assert f"run {run_id_hex(run)}: bad run, no summary: " in err and why in err
        assert (out / f"{run_id_hex(run)}-packets.csv").read_text().count("\n") == 2

    with (out / "summary.csv").open() as f:
        table = {r["run_id"]: r for r in csv.DictReader(f)}
    assert set(table) == {run_id_hex(r) for r in (GOOD, FALLING, HUGE, NEGATIVE, TEXT)}
    assert table[run_id_hex(GOOD)]["problem"] == "" and table[run_id_hex(GOOD)]["sent"] == "5"
    assert table[run_id_hex(NEGATIVE)]["sent"] == "" and "-7" in table[run_id_hex(NEGATIVE)]["problem"]
    assert json.loads((out / "rejects.json").read_text()) == {"bad_checksum": 1}


def test_an_implausible_time_axis_is_named_in_the_files(tmp_path: Path) -> None:
    path = tmp_path / "t.db"
    with PacketStore.open(path) as st:
        st.begin_session(0, "x", False)
        st.add(TelemetryPacket(run_id=GOOD, seq=0, send_time_ns=INT64_MIN), 0, "s")
        st.add(TelemetryPacket(run_id=GOOD, seq=1, send_time_ns=INT64_MAX), 0, "s")
        st.commit()
    out = tmp_path / "r"
    assert main(["report", str(path), "--out", str(out), "--no-plots"]) == 0
    s = json.loads((out / f"{run_id_hex(GOOD)}-summary.json").read_text())
    assert s["sent"] == 2 and "implausible send times" in s["problem"]
    assert "implausible" in (out / "summary.csv").read_text()


def test_a_long_forged_run_is_drawn_in_bins(tmp_path: Path) -> None:
    """Two datagrams 4 days apart: the PNG gets at most MAX_PLOT_BARS bars (a bar per
    second took matplotlib minutes), the CSV every second."""
    path = tmp_path / "t.db"
    span_s = 4 * 86_400
    with PacketStore.open(path) as st:
        st.begin_session(0, "x", False)
        st.add(TelemetryPacket(run_id=GOOD, seq=0, send_time_ns=0), 0, "s")
        st.add(TelemetryPacket(run_id=GOOD, seq=10 * span_s, send_time_ns=span_s * 10**9), 0, "s")
        st.commit()
    out = tmp_path / "r"
    assert main(["report", str(path), "--out", str(out)]) == 0
    lines = (out / f"{run_id_hex(GOOD)}-loss_per_second.csv").read_text().splitlines()
    assert len(lines) == span_s + 2
    assert sum(int(x.split(",")[1]) for x in lines[1:]) == 10 * span_s + 1
    assert (out / f"{run_id_hex(GOOD)}-loss.png").stat().st_size > 1000
    assert span_s > MAX_PLOT_BARS


# -- properties: the analysis raises only AnalysisError, and stays consistent -------

int64 = st.integers(INT64_MIN, INT64_MAX)
seqs = st.integers(0, 12) | st.sampled_from([MAX_SEQ, MAX_SEQ - 1, 2**31, -1, INT64_MIN]) | int64
times = st.integers(0, 5 * 10**9) | st.sampled_from([INT64_MIN, INT64_MAX, 0]) | int64
rows = st.lists(st.tuples(seqs, times, times), min_size=0, max_size=8)


@seed(12_7)
@settings(max_examples=600, deadline=None)
@given(rows)
def test_fuzz_analysis_raises_only_its_error(data: list[tuple[int, int, int]]) -> None:
    seq = np.array([r[0] for r in data], dtype=np.int64)
    send = np.array([r[1] for r in data], dtype=np.int64)
    recv = np.array([r[2] for r in data], dtype=np.int64)
    flags = np.full(len(data), 0xFF, dtype=np.int64)
    try:
        s = summarise(1, seq, send, recv, flags, logger_synced=True)
    except AnalysisError:
        assert not data or int(seq.min()) < 0 or int(seq.max()) > MAX_SEQ
        return
    assert 0 <= s.lost < s.sent <= 2**62 and s.received + s.lost == s.sent
    assert s.duration_s >= 0.0 and s.longest_outage_s >= 0.0 and s.period_s >= 0.0
    try:
        ser = loss_series(seq, send)
    except AnalysisError as exc:
        assert "implausible" in str(exc)
        return
    assert 1 <= len(ser.t_s) <= MAX_SERIES_S
    assert int(ser.sent.min()) >= 0 and int(ser.lost.min()) >= 0
    assert int(ser.sent.sum()) == s.sent and int(ser.received.sum()) == s.received


@seed(12_7)
@settings(max_examples=300, deadline=None)
@given(st.lists(st.integers(0, 12) | st.sampled_from([MAX_SEQ, MAX_SEQ - 1, 2**40]) |
                st.integers(0, MAX_SEQ), min_size=1, max_size=12))
def test_fuzz_tracker_agrees_with_the_report_on_hostile_seqs(arrivals: list[int]) -> None:
    """Of what a member's sender might send, the tracker takes some (the others are
    refused, not stored); the report of what was stored agrees with its counts."""
    t = RunTracker()
    taken = []
    for i, q in enumerate(arrivals):
        now_s = 1e16 * i  # time enough for any jump: only what fell behind the window is refused
        if t.refusal(q, now_s) is None:
            t.add(q, now_s)
            taken.append(q)
    seq = np.array(taken, dtype=np.int64)
    s = summarise(1, seq, np.zeros(len(seq), dtype=np.int64), seq * 0, seq * 0, logger_synced=False)
    assert (t.max_seq + 1, t.received, t.lost, t.duplicates, t.reordered) == (
        s.sent, s.received, s.lost, s.duplicates, s.reordered)
    assert RunTracker.seeded(t.max_seq, t.received, t.missing()).lost == t.lost


def test_intervals_and_latency_keep_nanoseconds_near_2_to_the_60() -> None:
    """Times of today (~1.7e18 ns) lose 256 ns in float64: differences stay exact."""
    seq = np.arange(4, dtype=np.int64)
    send = 1_700_000_000_000_000_001 + seq * 100_000_001
    s = summarise(1, seq, send, send + 123, np.zeros(4, dtype=np.int64), False, clocks=True)
    assert s.period_s == 0.100000001 and s.latency_max_s == 123e-9
    forged = summarise(1, seq[:2], np.array([INT64_MIN, 0]), np.array([INT64_MAX, 0]),
                       np.zeros(2, dtype=np.int64), False, clocks=True)
    assert forged.latency_max_s == pytest.approx(2.0**64 / 1e9)  # no wrap-around to negative
