"""The SQLite store: WAL mode, rows in arrival order, restart-safe, failed commits keep
the buffer, errors that say what is wrong."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from manetd.geometry import Pose
from manetd.telemetry.ingest import Ingest
from manetd.telemetry.store import PacketStore, from_sql_id, to_sql_id
from manetd.telemetry.store_errors import StoreError
from manetd.telemetry.wire import TelemetryPacket

from .conftest import CODEC

encode = CODEC.encode

HIGH_RUN = 0xF00D_0000_0000_0001  # above 2**63: stored as a negative integer


def _pkt(seq: int, run: int = HIGH_RUN, pose: Pose | None = None) -> TelemetryPacket:
    return TelemetryPacket(run_id=run, seq=seq, send_time_ns=1_000 + seq, pose=pose, clock_synced=True)


def test_run_id_sign_mapping_round_trips() -> None:
    for v in (0, 1, 2**63 - 1, 2**63, HIGH_RUN, 2**64 - 1):
        assert from_sql_id(to_sql_id(v)) == v
        assert -(2**63) <= to_sql_id(v) < 2**63


def test_wal_mode_and_rows_survive_reopen(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    with PacketStore.open(db) as st:
        st.begin_session(5, "127.0.0.1:1", clock_synced=False)
        for q in (0, 1, 3, 2):
            st.add(_pkt(q, pose=Pose(1.0, 2.0, 0.5) if q == 1 else None), 2_000 + q, "127.0.0.1:9")
        assert st.pending == 4
        assert st.commit() == 4 and st.pending == 0
        st.end_session(99)
    assert sqlite3.connect(db).execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    with PacketStore.open_readonly(db) as ro:
        (info,) = ro.runs()
        assert info.run_id == HIGH_RUN and info.rows == 4
        rows = ro.run_rows(HIGH_RUN)
        assert rows.seq.tolist() == [0, 1, 3, 2]
        assert rows.recv_ns.tolist() == [2000, 2001, 2003, 2002]
        packets = list(ro.iter_packets(HIGH_RUN))
        assert packets[1][6:9] == (1.0, 2.0, 0.5) and packets[0][6] is None
        assert ro.sessions() == [(1, 5, 99, 0, 0)]
    with PacketStore.open(db) as st2:  # a restart appends a session, keeps the rows
        assert st2.begin_session(100, "x", clock_synced=True) == 2
        assert st2.gaps(HIGH_RUN, 100) == (3, 4, [], 1_003)


def test_gaps_for_seeding_a_restarted_logger(tmp_path: Path) -> None:
    with PacketStore.open(tmp_path / "t.db") as st:
        st.begin_session(0, "x", False)
        for q in [0, 1, 5, 6, 7, 20, 6]:
            st.add(_pkt(q), q, "s")
        st.add(_pkt(3, run=7), 0, "s")
        st.commit()
        assert st.gaps(HIGH_RUN, 100) == (20, 6, [(2, 5), (8, 20)], 1_020)
        assert st.gaps(HIGH_RUN, 14) == (20, 6, [(8, 20)], 1_020)  # only the window below the highest
        assert st.gaps(HIGH_RUN, 17) == (20, 6, [(4, 5), (8, 20)], 1_020)
        assert st.gaps(7, 100) == (3, 1, [(0, 3)], 1_003)
        assert st.gaps(12345, 100) == (-1, 0, [], -(2**63))


def test_restarted_ingest_counts_only_the_new_loss(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    with PacketStore.open(db) as st:
        st.begin_session(0, "x", False)
        ing = Ingest(st, CODEC)
        for q in (0, 1, 2, 4):
            ing.datagram(encode(_pkt(q)), q, "s", 0.0)
        st.commit()
    with PacketStore.open(db) as st:
        st.begin_session(1, "x", False)
        ing = Ingest(st, CODEC)
        for q in (3, 4, 9):  # late, duplicate, new after a gap of 5..8
            ing.datagram(encode(_pkt(q)), q, "s", 0.0)
        assert (ing.total.reordered, ing.total.duplicates, ing.lost_total()) == (1, 1, 4)


def test_failed_commit_keeps_the_buffer_and_a_retry_writes_it_once(tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    st = PacketStore.open(db, busy_timeout_s=0.05)
    st.begin_session(0, "x", False)
    for q in range(10):
        st.add(_pkt(q), q, "s")
    st.add_reject("truncated", "s")
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    with pytest.raises(StoreError, match="locked by another writer"):
        st.commit()
    assert st.pending == 10
    holder.execute("ROLLBACK")
    holder.close()
    assert st.commit() == 10
    assert st.run_rows(HIGH_RUN).seq.tolist() == list(range(10))
    assert st.reject_counts() == {"truncated": 1}
    st.close()
    st.close()  # idempotent


def test_reject_counts_accumulate_across_commits(tmp_path: Path) -> None:
    with PacketStore.open(tmp_path / "t.db") as st:
        st.begin_session(0, "x", False)
        for reason in ("truncated", "bad_checksum", "truncated"):
            st.add_reject(reason, "s")
        st.commit()
        st.add_reject("truncated", "s2")
        st.commit()
        assert st.reject_counts() == {"bad_checksum": 1, "truncated": 3}


def test_open_errors_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="no such database file"):
        PacketStore.open_readonly(tmp_path / "missing.db")
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(StoreError, match="not a usable SQLite database"):
        PacketStore.open(junk)
    with pytest.raises(StoreError, match="cannot be opened"):
        PacketStore.open(tmp_path / "no" / "dir" / "t.db")
    with pytest.raises(StoreError, match="synchronous"):
        PacketStore.open(tmp_path / "t.db", synchronous="OFF")


def test_run_rows_of_unknown_run_is_empty(tmp_path: Path) -> None:
    with PacketStore.open(tmp_path / "t.db") as st:
        rows = st.run_rows(1)
        assert rows.seq.shape == (0,) and rows.seq.dtype == np.int64
