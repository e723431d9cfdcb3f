"""``manet-loss report``: loss against the agent's distance from the base.

End to end: the real sender takes a pose from a status socket that moves the agent
away from the base, a proxy drops every other datagram whose pose is 15 m or more
from it, the real logger stores the rest; the report must find no loss nearer and
half beyond. Then the placing of lost packets and hostile poses, on rows."""

from __future__ import annotations

import asyncio
import contextlib
import csv
import json
import struct
from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest

from manetd.telemetry.analysis import AnalysisError, loss_by_distance
from manetd.telemetry.report import main as report_main
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import FLAG_POSE, TelemetryPacket, header_seq, run_id_hex

from .conftest import Procs, free_udp_port, start_proxy

FAR_M = 15.0
STEP_M = 0.5  # the agent moves this far between two answers of its status socket
COUNT = 1200


@contextlib.asynccontextmanager
async def walking_agent(path: Path) -> AsyncIterator[list[float]]:
    """A status socket whose k-th answer puts the agent at (0.5 k, 0) m."""
    xs: list[float] = []

    async def handle(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        await r.readline()
        x = STEP_M * len(xs)
        xs.append(x)
        w.write(json.dumps({"pose": {"x_m": x, "y_m": 0.0, "theta_rad": 0.0}}).encode() + b"\n")
        await w.drain()
        w.close()

    server = await asyncio.start_unix_server(handle, path=str(path))
    try:
        yield xs
    finally:
        server.close()
        await server.wait_closed()


def _x_m(datagram: bytes) -> float:
    return float(struct.unpack_from("!d", datagram, 32)[0])


def _far_and_odd(datagram: bytes) -> bool:
    """Every other datagram 15 m or more from the base (not the last: a loss after
    the last packet received is one the logger cannot see)."""
    seq = header_seq(datagram)
    return seq is not None and seq % 2 == 1 and seq < COUNT - 1 and _x_m(datagram) >= FAR_M


async def test_loss_against_distance_from_a_real_logger(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    lport = free_udp_port()
    lossd = await procs.lossd(db, lport)
    proxy, pport = await start_proxy(lport, drop_if=_far_and_odd)
    count = COUNT
    proxy.expect = count
    async with walking_agent(tmp_path / "status.sock") as xs:
        sender = await procs.start("manetd.telemetry.sender", f"127.0.0.1:{pport}", "--rate", "200",
                                   "--count", str(count), "--pose-interval", "0.03",
                                   "--status-socket", str(tmp_path / "status.sock"),
                                   "--key-file", str(procs.key_file), name="sender")
        assert await sender.wait() == 0
        await asyncio.wait_for(proxy.done.wait(), 20)
    assert await lossd.stop() == 0
    assert proxy.transport is not None
    proxy.transport.close()
    assert max(xs) >= FAR_M + 6.0, "the agent walked far enough for bins beyond 15 m"

    out = tmp_path / "report"
    assert report_main(["report", str(db), "--out", str(out), "--base", "0,0",
                        "--distance-bin", "4"]) == 0
    with PacketStore.open_readonly(db) as store:
        (info,) = store.runs()
    stem = run_id_hex(info.run_id)
    with (out / f"{stem}-loss_by_distance.csv").open() as f:
        rows = [{k: float(v) if v else None for k, v in r.items()} for r in csv.DictReader(f)]
    assert sum(r["lost"] for r in rows) == len(proxy.dropped)  # type: ignore[misc]
    assert sum(r["sent"] for r in rows) == count  # type: ignore[misc]
    near = [r for r in rows if r["to_m"] <= FAR_M - 1.0 and r["sent"]]  # type: ignore[operator]
    far = [r for r in rows if r["from_m"] >= FAR_M + 1.0 and r["sent"] >= 20]  # type: ignore[operator]
    assert near and far
    assert all(r["lost"] == 0 for r in near)
    for r in far:  # every other one lost, give or take the packet at a pose step
        assert r["loss_ratio"] == pytest.approx(0.5, abs=0.08), r
    assert (out / f"{stem}-loss_by_distance.png").stat().st_size > 5000
    s = json.loads((out / f"{stem}-summary.json").read_text())
    assert s["distance_problem"] is None and s["base_xy_m"] == [0.0, 0.0]


def _rows(seqs: list[int], xs: list[float]) -> tuple[np.ndarray, ...]:
    seq = np.array(seqs, dtype=np.int64)
    return (seq, seq * 100_000_000, np.full(seq.shape, FLAG_POSE, dtype=np.int64),
            np.array(xs, dtype=np.float64), np.zeros(seq.shape))


def test_a_lost_packet_is_placed_between_its_neighbours() -> None:
    # received 0 at 1 m, 1 at 2 m, 4 at 8 m; lost 2 and 3 at 4 m and 6 m (linear)
    seq, send, flags, x, y = _rows([0, 1, 4], [1.0, 2.0, 8.0])
    b = loss_by_distance(seq, send, flags, x, y, (0.0, 0.0), 1.0)
    assert b.edges_m.tolist() == [float(k) for k in range(10)]
    assert b.received.tolist() == [0, 1, 1, 0, 0, 0, 0, 0, 1]
    assert b.lost.tolist() == [0, 0, 0, 0, 1, 0, 1, 0, 0]
    assert b.with_pose == 3
    shifted = loss_by_distance(seq, send, flags, x, y, (8.0, 0.0), 1.0)
    assert shifted.lost.tolist() == [0, 0, 1, 0, 1, 0, 0, 0]  # 4 m and 2 m from (8, 0)


def test_rows_without_a_usable_pose() -> None:
    seq, send, flags, x, y = _rows([0, 1, 2], [np.nan, np.inf, 3.0])
    b = loss_by_distance(seq, send, flags, x, y, (0.0, 0.0), 2.0)
    assert b.with_pose == 1 and b.received.tolist() == [0, 3]  # placed at the one pose
    with pytest.raises(AnalysisError, match="carries the agent's pose"):
        loss_by_distance(seq, send, np.zeros(3, dtype=np.int64), x, y, (0.0, 0.0), 2.0)
    seq, send, flags, x, y = _rows([0, 1], [0.0, 1e300])
    with pytest.raises(AnalysisError, match="implausible poses"):
        loss_by_distance(seq, send, flags, x, y, (0.0, 0.0), 2.0)
    seq, send, flags, x, y = _rows([0, 2**40], [0.0, 1.0])
    with pytest.raises(AnalysisError, match="packets lost"):
        loss_by_distance(seq, send, flags, x, y, (0.0, 0.0), 2.0)


def test_a_run_without_poses_still_gets_its_report(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "t.db"
    with PacketStore.open(path) as st:
        st.begin_session(0, "x", False)
        for q in (0, 1, 3):
            st.add(TelemetryPacket(run_id=0xAB, seq=q, send_time_ns=q * 10**8), q * 10**8, "s")
        st.commit()
    out = tmp_path / "r"
    assert report_main(["report", str(path), "--out", str(out)]) == 0
    s = json.loads((out / f"{run_id_hex(0xAB)}-summary.json").read_text())
    assert s["lost"] == 1 and "no received packet carries" in s["distance_problem"]
    assert not (out / f"{run_id_hex(0xAB)}-loss_by_distance.csv").exists()
    assert "no loss by distance" in capsys.readouterr().err


@pytest.mark.parametrize("flag", [["--base", "1"], ["--base", "a,b"], ["--base", "nan,0"],
                                  ["--distance-bin", "0"], ["--distance-bin", "inf"]])
def test_bad_options_exit_2(tmp_path: Path, flag: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        report_main(["report", str(tmp_path / "t.db"), "--out", str(tmp_path / "r"), *flag])
    assert e.value.code == 2 and flag[0] in capsys.readouterr().err


def test_a_hand_edited_pose_is_no_pose(tmp_path: Path) -> None:
    import sqlite3

    from manetd.geometry import Pose

    path = tmp_path / "t.db"
    with PacketStore.open(path) as st:
        st.begin_session(0, "x", False)
        for q in range(4):
            st.add(TelemetryPacket(run_id=0xAC, seq=q, send_time_ns=q * 10**8,
                                   pose=Pose(float(q), 0.0, 0.0)), q * 10**8, "s")
        st.commit()
    with contextlib.closing(sqlite3.connect(path)) as c:
        c.execute("UPDATE packets SET x_m = 'far away' WHERE seq = 3")
        c.execute("UPDATE packets SET y_m = X'00ff' WHERE seq = 2")
        c.commit()
    out = tmp_path / "r"
    assert report_main(["report", str(path), "--out", str(out), "--distance-bin", "1"]) == 0
    with (out / f"{run_id_hex(0xAC)}-loss_by_distance.csv").open() as f:
        received = [int(r["received"]) for r in csv.DictReader(f)]
    assert received == [1, 3]  # seqs 2 and 3 placed at seq 1's pose, 1 m out
