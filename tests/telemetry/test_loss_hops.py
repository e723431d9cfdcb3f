"""Loss against the route's hop count, from the IP TTL each datagram arrives with.

A real exchange on loopback: the real logger, the real sender (it sets the TTL of
64: one hop) and signed datagrams sent with other TTLs as relays would have left
them (62: three hops) or as no relay can (100, above what the sender sets: refused,
counted, the packet kept). Then the attribution of lost packets to a hop count, a
TTL of 0, and a database written before hop counts were stored."""

from __future__ import annotations

import asyncio
import contextlib
import csv
import json
import socket
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from manetd.telemetry.analysis import AnalysisError, loss_by_hops
from manetd.telemetry.hops import SENT_TTL, TtlError, hop_count
from manetd.telemetry.ingest import HOPS_REFUSED, Ingest
from manetd.telemetry.report import main as report_main
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import TelemetryPacket, run_id_hex

from .conftest import CODEC, LOOPBACK, Procs, free_udp_port

RELAYED_RUN = 0xBEEF
"""A run whose datagrams leave with the TTL two relays would have left them."""


def _send_with_ttl(port: int, ttl: int, run_id: int, seqs: range) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.setsockopt(socket.IPPROTO_IP, socket.IP_TTL, ttl)
        for q in seqs:
            pkt = TelemetryPacket(run_id=run_id, seq=q, send_time_ns=1_700_000_000 * 10**9 + q * 10**8)
            s.sendto(CODEC.encode(pkt), (LOOPBACK, port))


def _hops_by_run(db: Path) -> dict[int, list[int | None]]:
    with contextlib.closing(sqlite3.connect(db)) as c:
        rows = c.execute("SELECT run_id, hops FROM packets ORDER BY id").fetchall()
    out: dict[int, list[int | None]] = {}
    for rid, h in rows:
        out.setdefault(rid, []).append(h)
    return out


async def test_the_logger_stores_the_hop_count_of_a_real_exchange(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    port = free_udp_port()
    lossd = await procs.lossd(db, port)
    sender = await procs.sender(port, "--rate", "200", "--count", "40")
    assert await sender.wait() == 0
    # two relays on the way took two off the sender's 64; a forged or foreign 100
    await asyncio.to_thread(_send_with_ttl, port, SENT_TTL - 2, RELAYED_RUN, range(30))
    await asyncio.to_thread(_send_with_ttl, port, 100, RELAYED_RUN, range(30, 35))
    await lossd.wait_line(lambda s: "total rx 75" in s)
    assert await lossd.stop() == 0
    stop_line = next(s for s in lossd.lines if "stopped" in s)
    assert "hop count refused for 5 stored packets" in stop_line, stop_line
    assert "received TTL 100: above the 64 the telemetry sender sets" in stop_line
    hops = _hops_by_run(db)
    relayed = hops.pop(RELAYED_RUN)
    (own,) = hops.values()
    assert own == [1] * 40  # the sender's own TTL: the base heard it directly
    assert relayed == [3] * 30 + [None] * 5  # refused, but the packets are kept
    with PacketStore.open_readonly(db) as st:
        assert st.reject_counts() == {HOPS_REFUSED: 5}
        assert len(st.run_rows(RELAYED_RUN).seq) == 35

    out = tmp_path / "r"
    assert report_main(["report", str(db), "--out", str(out), "--run", run_id_hex(RELAYED_RUN)]) == 0
    with (out / f"{run_id_hex(RELAYED_RUN)}-loss_by_hops.csv").open() as f:
        table = list(csv.DictReader(f))
    # the five without a hop count are counted at the last one received before them
    assert [(r["hops"], r["sent"], r["lost"]) for r in table] == [("1", "0", "0"), ("2", "0", "0"),
                                                                  ("3", "35", "0")]
    assert (out / f"{run_id_hex(RELAYED_RUN)}-loss_by_hops.png").stat().st_size > 5000


def test_a_ttl_that_cannot_be_a_hop_count_is_refused_and_the_packet_kept(tmp_path: Path) -> None:
    assert [hop_count(t) for t in (64, 63, 1)] == [1, 2, 64]
    for ttl, why in ((0, "never forwards a TTL of 0"), (65, "above the 64"), (256, "not an IP TTL"),
                     (-3, "never forwards")):
        with pytest.raises(TtlError, match=why):
            hop_count(ttl)
    with PacketStore.open(tmp_path / "t.db") as st:
        st.begin_session(0, "x", False)
        ingest = Ingest(st, CODEC)
        for q, ttl in enumerate((64, 0, None, 200, 61)):
            pkt = TelemetryPacket(run_id=7, seq=q, send_time_ns=q * 10**8)
            assert ingest.datagram(CODEC.encode(pkt), q * 10**8, "10.0.0.9:5", float(q), ttl) is not None
        st.commit()
        assert ingest.hops_refused == 2 and ingest.total.received == 5 and ingest.total.rejected == 0
        assert ingest.last_hops_refusal == ("10.0.0.9:5: received TTL 200: above the 64 the telemetry "
                                            "sender sets (a sender that does not set it, or a forgery); "
                                            "packet kept without a hop count")
        hops = st.run_hops(7)
        assert hops is not None and hops.tolist() == [1, -1, -1, -1, 4]
        assert st.run_rows(7).seq.tolist() == [0, 1, 2, 3, 4]
        assert st.reject_counts() == {HOPS_REFUSED: 2}


def test_a_lost_packet_counts_at_the_hop_count_last_received_before_it() -> None:
    # 0-99 direct; then two hops with every odd one lost up to 199; 200 received
    seq = np.array([*range(100), *range(100, 201, 2)], dtype=np.int64)
    hops = np.where(seq < 100, 1, 2).astype(np.int64)
    b = loss_by_hops(seq, seq * 100_000_000, hops)
    assert b.hops.tolist() == [1, 2]
    assert b.sent.tolist() == [100, 101] and b.lost.tolist() == [0, 50]
    assert b.loss_ratio[0] == 0.0 and b.loss_ratio[1] == pytest.approx(50 / 101)
    # unknown hop counts take the one before (the first one's before any)
    b = loss_by_hops(np.arange(4), np.arange(4) * 10**8, np.array([-1, 3, -1, 1]))
    assert b.received.tolist() == [1, 0, 3] and b.with_hops == 2
    with pytest.raises(AnalysisError, match="no received packet has a hop count"):
        loss_by_hops(np.arange(3), np.arange(3) * 10**8, np.full(3, -1))


_SCHEMA_1 = """
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE sessions(id INTEGER PRIMARY KEY, started_ns INTEGER NOT NULL, stopped_ns INTEGER,
    listen TEXT NOT NULL, host TEXT NOT NULL, clock_synced INTEGER NOT NULL,
    socket_drops INTEGER NOT NULL DEFAULT 0);
CREATE TABLE packets(id INTEGER PRIMARY KEY, session_id INTEGER NOT NULL REFERENCES sessions(id),
    run_id INTEGER NOT NULL, seq INTEGER NOT NULL, send_ns INTEGER NOT NULL, recv_ns INTEGER NOT NULL,
    flags INTEGER NOT NULL, x_m REAL, y_m REAL, theta_rad REAL, size_b INTEGER NOT NULL,
    src TEXT NOT NULL);
CREATE INDEX packets_run_seq ON packets(run_id, seq);
CREATE TABLE rejects(session_id INTEGER NOT NULL REFERENCES sessions(id), reason TEXT NOT NULL,
    count INTEGER NOT NULL, last_src TEXT NOT NULL, PRIMARY KEY(session_id, reason));
INSERT INTO meta VALUES ('schema_version', '1');
INSERT INTO sessions(id, started_ns, listen, host, clock_synced) VALUES (1, 0, 'x', 'h', 0);
"""
"""A database as the logger wrote it before it stored hop counts."""


def _old_database(path: Path) -> None:
    with contextlib.closing(sqlite3.connect(path)) as c:
        c.executescript(_SCHEMA_1)
        c.executemany("INSERT INTO packets(session_id, run_id, seq, send_ns, recv_ns, flags, x_m, y_m,"
                      " theta_rad, size_b, src) VALUES (1, 9, ?, ?, ?, 1, ?, 0, 0, 72, 's')",
                      [(q, q * 10**8, q * 10**8 + 1, float(q)) for q in (0, 1, 3, 4)])
        c.commit()


def test_a_database_of_the_old_schema_reports_hop_count_unknown(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "old.db"
    _old_database(db)
    out = tmp_path / "r"
    assert report_main(["report", str(db), "--out", str(out), "--distance-bin", "1"]) == 0
    printed = capsys.readouterr()
    assert "lost 1" in printed.out
    assert "loss by hop count: hop count unknown: the database was written before" in printed.out
    stem = run_id_hex(9)
    s = json.loads((out / f"{stem}-summary.json").read_text())
    assert s["lost"] == 1 and s["distance_problem"] is None
    assert s["hops_problem"].startswith("hop count unknown")
    assert (out / f"{stem}-loss_by_distance.csv").exists()
    assert not (out / f"{stem}-loss_by_hops.csv").exists()
    with (out / f"{stem}-packets.csv").open() as f:
        assert [r["hops"] for r in csv.DictReader(f)] == ["", "", "", ""]
    # the logger takes the old file up: its rows keep no hop count, new ones have one
    with PacketStore.open(db) as st:
        assert st.has_hops
        st.begin_session(1, "x", False)
        st.add(TelemetryPacket(run_id=9, seq=5, send_time_ns=5 * 10**8), 5 * 10**8, "s", hops=2)
        st.commit()
        hops = st.run_hops(9)
        assert hops is not None and hops.tolist() == [-1, -1, -1, -1, 2]
    with contextlib.closing(sqlite3.connect(db)) as c:
        assert c.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone() == ("2",)
