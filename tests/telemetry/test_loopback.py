"""End to end over loopback: sender -> lossy proxy -> logger -> database -> report.

The proxy drops, duplicates and reorders known sequence numbers; the report must
count exactly those."""

from __future__ import annotations

import asyncio
import csv
import json
import random
import socket
from pathlib import Path

import numpy as np
import pytest

from manetd.telemetry.analysis import missing_seqs
from manetd.telemetry.report import main as report_main
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import TelemetryCodec, TelemetryPacket, run_id_hex

from .conftest import CODEC, LOOPBACK, Procs, free_udp_port, start_proxy

encode = CODEC.encode

COUNT = 1500


def choose_faults(seed: int, n: int) -> tuple[set[int], set[int], dict[int, int]]:
    """Disjoint drop / duplicate / delay sets within [0, n - 2] (the last packet arrives),
    with single drops, a 40-packet outage, and delays whose release packet is not faulty."""
    rng = random.Random(seed)
    pool = list(range(5, n - 60))
    rng.shuffle(pool)
    outage = set(range(700, 740))
    drop = {s for s in pool[:60] if s not in range(690, 750)} | outage
    rest = [s for s in pool[60:] if s not in drop and s not in range(690, 750)]
    dup = set(rest[:25])
    delay: dict[int, int] = {}
    for s in rest[25:]:
        if len(delay) >= 20:
            break
        k = s + rng.randint(1, 8)
        bad = drop | dup | set(delay) | set(delay.values())
        if k < n - 1 and k not in bad and s not in bad and all(s < a or s > b for a, b in delay.items()):
            delay[s] = k
    return drop, dup, delay


async def test_report_counts_exactly_the_induced_faults(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    lport = free_udp_port()
    lossd = await procs.lossd(db, lport)
    drop, dup, delay = choose_faults(6, COUNT)
    proxy, pport = await start_proxy(lport, drop=drop, dup=dup, delay=delay)
    proxy.expect = COUNT
    sender = await procs.sender(pport, "--rate", "1000", "--count", str(COUNT), "--size", "100",
                                "--clock-synced", "yes")
    assert await sender.wait() == 0
    await asyncio.wait_for(proxy.done.wait(), 20)
    assert not proxy.held, "every delayed packet was released"
    assert await lossd.stop() == 0
    assert proxy.transport is not None
    proxy.transport.close()

    with PacketStore.open_readonly(db) as store:
        (info,) = store.runs()
        rows = store.run_rows(info.run_id)
    assert sorted(missing_seqs(rows.seq).tolist()) == sorted(drop)
    assert len(rows.seq) == COUNT - len(drop) + len(dup)
    # rows are stored in arrival order: exactly the proxy's forwarding order
    assert rows.seq.tolist() == proxy.forwarded

    out = tmp_path / "report"
    assert report_main(["report", str(db), "--out", str(out)]) == 0
    stem = run_id_hex(info.run_id)
    s = json.loads((out / f"{stem}-summary.json").read_text())
    assert s["sent"] == COUNT
    assert s["lost"] == len(drop)
    assert s["received"] == COUNT - len(drop)
    assert s["duplicates"] == len(dup)
    assert s["reordered"] == len(delay)
    assert abs(s["loss_ratio"] - len(drop) / COUNT) < 1e-12
    # the longest run of lost packets, timed by the sender's own send times of the
    # packets around it (the sender may stall on a busy machine: 41 periods of 1 ms at
    # best); no run of lost ones lasts longer
    send = {int(q): int(t) for q, t in zip(rows.seq.tolist(), rows.send_ns.tolist(), strict=True)}
    runs = []
    for q in sorted(drop):
        if q - 1 not in drop:
            end = q
            while end in drop:
                end += 1
            runs.append((send[end] - send[q - 1]) / 1e9)
    assert s["longest_outage_s"] == pytest.approx(max(runs), abs=1e-9)
    # the 40-packet outage: 41 periods of 1 ms, less when a sender behind its schedule
    # catches up (its deadlines stay start + k / rate), as the original bound allowed
    assert max(runs) > 0.030
    # the sender flagged its clock synced, the logger's kernel did not: no latency quoted
    assert s["clocks_synced"] is False and s["latency_p50_s"] is None

    with (out / f"{stem}-loss_per_second.csv").open() as f:
        series = list(csv.DictReader(f))
    assert sum(int(r["lost"]) for r in series) == len(drop)
    assert sum(int(r["sent"]) for r in series) == COUNT
    with (out / f"{stem}-packets.csv").open() as f:
        packets = list(csv.DictReader(f))
    assert [int(p["seq"]) for p in packets] == proxy.forwarded
    png = (out / f"{stem}-loss.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 1000


async def test_latency_needs_both_clocks_synced(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    lport = free_udp_port()
    lossd = await procs.lossd(db, lport, "--clock-synced", "yes")
    sender = await procs.sender(lport, "--rate", "1000", "--count", "200", "--clock-synced", "yes")
    assert await sender.wait() == 0
    sender2 = await procs.sender(lport, "--rate", "1000", "--count", "200", "--clock-synced", "no")
    assert await sender2.wait() == 0
    assert await lossd.stop() == 0
    out = tmp_path / "r"
    assert report_main(["report", str(db), "--out", str(out), "--no-plots"]) == 0
    with (out / "summary.csv").open() as f:
        runs = list(csv.DictReader(f))
    assert [r["clocks_synced"] for r in runs] == ["True", "False"]
    lat = float(runs[0]["latency_p50_s"])
    assert 0 <= lat < 0.5  # same host, same clock
    assert runs[1]["latency_p50_s"] == ""


async def test_sender_restart_gives_separate_runs_counted_alone(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    lport = free_udp_port()
    lossd = await procs.lossd(db, lport)
    for count in (300, 450):
        sender = await procs.sender(lport, "--rate", "1000", "--count", str(count))
        assert await sender.wait() == 0
    assert await lossd.stop() == 0
    with PacketStore.open_readonly(db) as store:
        runs = store.runs()
        assert [r.rows for r in runs] == [300, 450]
        assert runs[0].run_id != runs[1].run_id
        for r in runs:
            assert np.array_equal(store.run_rows(r.run_id).seq, np.arange(r.rows))
    # the sender says how many it sent, and it is what arrived
    assert any("sent 450 packets" in line for line in sender.lines)


async def test_bad_datagrams_are_counted_by_reason_never_stored(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    lport = free_udp_port()
    lossd = await procs.lossd(db, lport)
    good = encode(TelemetryPacket(run_id=7, seq=0, send_time_ns=1, size_b=80))
    bad_version = bytearray(good)
    bad_version[4] = 9
    flipped = bytearray(good)
    flipped[30] ^= 0x10
    forged = TelemetryCodec(bytes(range(100, 132))).encode(TelemetryPacket(run_id=7, seq=5, send_time_ns=3))
    bad = {
        "not_telemetry": [b"hello", b"", b"GET / HTTP/1.1\r\n\r\n"],
        "truncated": [good[:3], good[:40], good[:79]],
        "unknown_version": [bytes(bad_version)],
        "bad_mac": [bytes(flipped), forged],  # corrupted; signed with another key
        "bad_length": [good + b"junk"],
    }
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for payloads in bad.values():
            for p in payloads:
                s.sendto(p, (LOOPBACK, lport))
        s.sendto(good, (LOOPBACK, lport))
        s.sendto(encode(TelemetryPacket(run_id=7, seq=1, send_time_ns=2)), (LOOPBACK, lport))
    assert await lossd.stop() == 0
    with PacketStore.open_readonly(db) as store:
        assert store.reject_counts() == {k: len(v) for k, v in bad.items()}
        (info,) = store.runs()
        assert info.run_id == 7 and info.rows == 2
    assert "rejected 10 datagrams" in lossd.lines[-1]
