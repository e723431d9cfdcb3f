"""Crash test: kill -9 of the logger mid-run, restart.

Every packet committed before the kill is still there, nothing is counted twice,
and the packets missed while the logger was down are counted as lost, by the report
and by the restarted logger's live counts."""

from __future__ import annotations

import re
import signal
from pathlib import Path

import numpy as np

from manetd.telemetry.analysis import missing_seqs
from manetd.telemetry.report import report
from manetd.telemetry.store import PacketStore

from .conftest import Procs, free_udp_port

COUNT = 3000  # at 1000 Hz: 3 s


def _rows(db: Path) -> tuple[int, np.ndarray, list[int]]:
    with PacketStore.open_readonly(db) as store:
        runs = store.runs()
        assert len(runs) == 1
        rows = store.run_rows(runs[0].run_id)
        sessions = [s[0] for s in store.sessions()]
        return runs[0].run_id, rows.seq, sessions


async def test_kill_9_mid_run_loses_nothing_committed_and_counts_downtime_as_lost(
        procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "crash.db"
    port = free_udp_port()
    lossd = await procs.lossd(db, port)
    sender = await procs.sender(port, "--rate", "1000", "--count", str(COUNT))
    await lossd.wait_line(lambda s: "committed" in s and lossd.committed() >= 600)
    acknowledged = lossd.committed()
    lossd.signal(signal.SIGKILL)
    assert await lossd.wait() == -signal.SIGKILL

    _, seq_at_kill, _ = _rows(db)
    assert len(seq_at_kill) >= acknowledged  # every acknowledged commit survived
    assert np.array_equal(seq_at_kill, np.arange(len(seq_at_kill)))  # in order, no hole, no copy
    assert sender.proc.returncode is None, "the sender must still be running for the test to mean anything"

    lossd2 = await procs.lossd(db, port)
    assert await sender.wait() == 0
    assert await lossd2.stop() == 0

    run_id, seq, sessions = _rows(db)
    assert len(sessions) == 2
    # everything stored at the kill is still there, first, unchanged
    assert np.array_equal(seq[:len(seq_at_kill)], seq_at_kill)
    # nothing twice
    assert len(np.unique(seq)) == len(seq)
    # the hole: from the first packet not committed before the kill to the first
    # packet the restarted logger received
    after = seq[len(seq_at_kill):]
    assert len(after) > 0 and seq[-1] == COUNT - 1
    hole = list(range(len(seq_at_kill), int(after[0])))
    assert len(hole) > 0
    assert missing_seqs(seq).tolist() == hole
    assert np.array_equal(after, np.arange(int(after[0]), COUNT))

    (s,) = report(str(db), tmp_path / "r", plot=False)
    assert s.run_id == run_id
    assert (s.sent, s.received, s.lost, s.duplicates, s.reordered) == (
        COUNT, COUNT - len(hole), len(hole), 0, 0)

    # the restarted logger seeded the run from the database: its live total shows the hole
    totals = [int(m.group(1)) for line in lossd2.lines if (m := re.search(r"total rx \d+ lost (\d+)", line))]
    assert totals and totals[-1] == len(hole)
