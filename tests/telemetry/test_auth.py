"""Telemetry cannot be forged by anyone on the mesh, and the logger's state and cost per
packet stay bounded whatever arrives: forged missing packets, a signed sequence number at
2^62-1, thousands of run ids, random sequence numbers."""

from __future__ import annotations

import random
import socket
import struct
import time
import zlib
from pathlib import Path

import pytest

from manetd.telemetry.analysis import summarise
from manetd.telemetry.ingest import MAX_RUNS, Ingest
from manetd.telemetry.seqtrack import WINDOW, RunTracker
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import MAX_SEQ, TelemetryCodec, TelemetryPacket

from .conftest import CODEC, LOOPBACK, Procs, free_udp_port, start_proxy, write_key

RUN = 0x3EDD4A1A5F46E662


def _ingest(tmp_path: Path) -> Ingest:
    store = PacketStore.open(tmp_path / "t.db")
    store.begin_session(0, "test", False)
    return Ingest(store, CODEC)


def _forgeries(genuine: bytes, seq: int) -> list[bytes]:
    """What someone who saw ``genuine`` on the mesh but holds no key can make of it for
    ``seq``: the fields copied (the run id is in clear), the seq changed, and the tail
    made the old CRC-32, left as it was, or signed with a key of its own."""
    d = bytearray(genuine)
    struct.pack_into("!Q", d, 16, seq)
    body = bytes(d[:-16])
    return [bytes(d[:-4]) + zlib.crc32(bytes(d[:-4])).to_bytes(4, "big"), bytes(d),
            TelemetryCodec(bytes(range(100, 132))).encode(TelemetryPacket(RUN, seq, 0)),
            body + bytes(16)]


def test_forged_missing_packets_do_not_hide_the_loss(tmp_path: Path) -> None:
    ing = _ingest(tmp_path)
    sent = [CODEC.encode(TelemetryPacket(RUN, s, 1_000_000 * s)) for s in range(100)]
    for s, d in enumerate(sent):
        if not 25 <= s < 75:
            ing.datagram(d, s, "10.0.0.2:40000", 0.01 * s)
    assert ing.lost_total() == 50
    for s in range(25, 75):
        for forged in _forgeries(sent[0], s):
            assert ing.datagram(forged, s, "10.0.7.7:1", 1.0) is None
    assert ing.lost_total() == 50 and ing.rejects["bad_mac"] == 200
    ing.store.commit()
    rows = ing.store.run_rows(RUN)
    assert sorted(rows.seq.tolist()) == [s for s in range(100) if not 25 <= s < 75]
    assert ing.store.reject_counts() == {"bad_mac": 200}


def test_a_signed_sequence_number_far_ahead_is_refused_and_the_run_goes_on(tmp_path: Path) -> None:
    """A member's bad sender (or a bug): one datagram cannot make the run lose 2^62."""
    ing = _ingest(tmp_path)
    for s in range(10):
        ing.datagram(CODEC.encode(TelemetryPacket(RUN, s, 0)), s, "a", 0.1 * s)
    for seq in (MAX_SEQ, 10 + 1025 + 1000):  # beyond 1024 + 1000 per second since the last
        assert ing.datagram(CODEC.encode(TelemetryPacket(RUN, seq, 0)), 0, "a", 1.9) is None
    assert ing.rejects["seq_jump"] == 2 and ing.lost_total() == 0
    assert ing.datagram(CODEC.encode(TelemetryPacket(RUN, 12, 0)), 0, "a", 2.0) is not None
    assert ing.lost_total() == 2 and ing.trackers[RUN].max_seq == 12  # 10 and 11
    # a sender silent for 60 s (the agent out of range) may come back 60 000 on: taken
    assert ing.datagram(CODEC.encode(TelemetryPacket(RUN, 60_012, 0)), 0, "a", 62.0) is not None
    assert ing.lost_total() == 2 + 59_999


def test_a_lost_packet_recorded_on_the_way_and_replayed_later_does_not_fill_the_loss(
        tmp_path: Path) -> None:
    """Someone who heard packet 5 on an earlier hop (it never reached the base) sends it
    3 s later: signed, but sent 3 s before the newest, so it is stale, not late."""
    ing = _ingest(tmp_path)
    sent = [CODEC.encode(TelemetryPacket(RUN, s, 10**9 + s * 100_000_000)) for s in range(40)]
    for s in range(40):
        if s not in (5, 36):
            ing.datagram(sent[s], s, "base-side", 0.1 * s)
    assert ing.datagram(sent[36], 0, "late but recent", 3.95) is not None  # 0.3 s behind: reordered
    assert ing.datagram(sent[5], 0, "replayed", 4.0) is None
    assert ing.rejects["too_late"] == 1 and ing.lost_total() == 1


def test_state_is_bounded_per_run_and_in_total(tmp_path: Path) -> None:
    ing = _ingest(tmp_path)
    template = CODEC.encode(TelemetryPacket(RUN, 0, 0))
    for rid in range(20_000):  # forged run ids: no state at all
        d = bytearray(template)
        struct.pack_into("!Q", d, 8, rid)
        assert ing.datagram(bytes(d), 0, "evil", 0.0) is None
    assert not ing.trackers and ing.rejects["bad_mac"] == 20_000 and ing.store.pending == 0
    # a member's sender restarting in a loop: at most MAX_RUNS trackers, the rest refused
    for rid in range(2_000):
        ing.datagram(CODEC.encode(TelemetryPacket(rid, 0, 0)), 0, "a", 0.001 * rid)
    assert len(ing.trackers) == MAX_RUNS and ing.rejects["too_many_runs"] == 2_000 - MAX_RUNS
    # once they fell silent, a new run takes the place of the one silent longest
    assert ing.datagram(CODEC.encode(TelemetryPacket(RUN, 0, 0)), 0, "a", 20.0) is not None
    assert len(ing.trackers) == MAX_RUNS and RUN in ing.trackers and 0 not in ing.trackers
    # a run's memory is its window, whatever its gaps
    t = ing.trackers[RUN]
    rnd = random.Random(5)
    for s in rnd.sample(range(1, 200_000, 2), 50_000):
        if t.refusal(s, 1e9) is None:
            t.add(s, 1e9)
    assert len(t._ring) == WINDOW


def test_cost_per_packet_does_not_grow_with_the_gaps() -> None:
    """A run that loses three packets of four, and as many datagrams again with random
    sequence numbers from anywhere in its past: the time per packet with 75 000 gaps
    behind is about what it was with 5 000 (a sorted gap list took 3.6 then 8.9 us, an
    insert into the whole list per packet; this one 2.4 and 2.0)."""
    rnd = random.Random(3)
    t = RunTracker()
    batch = 2_000
    per_packet: list[float] = []
    i = 0
    for _ in range(140_000 // batch):
        seqs = [q for k in range(i, i + batch // 2) for q in (4 * k, rnd.randrange(0, 4 * k + 4))]
        start = time.perf_counter()
        for n, q in enumerate(seqs):
            now_s = (i * 2 + n) / 1000.0  # 1000 datagrams a second
            if t.refusal(q, now_s) is None:
                t.add(q, now_s)
        per_packet.append((time.perf_counter() - start) / len(seqs))
        i += batch // 2
    assert t.lost >= 150_000 and len(t._ring) == WINDOW
    early, late = min(per_packet[4:9]), min(per_packet[-5:])
    assert late <= 1.6 * early, (early, late)


def test_the_report_agrees_with_the_live_counts_under_random_arrivals(tmp_path: Path) -> None:
    """What the logger stored is what it counted: late copies it refused are lost in both."""
    ing = _ingest(tmp_path)
    rnd = random.Random(11)
    seqs = [s for s in range(3 * WINDOW) if rnd.random() < 0.7]
    rnd.shuffle(seqs)  # some arrive far too late for the window
    seqs += rnd.sample(seqs, 500)  # and some twice
    for i, s in enumerate(seqs):
        ing.datagram(CODEC.encode(TelemetryPacket(RUN, s, 1000 * s)), i, "a", 1e6 + i)
    ing.store.commit()
    rows = ing.store.run_rows(RUN)
    t = ing.trackers[RUN]
    s = summarise(RUN, rows.seq, rows.send_ns, rows.recv_ns, rows.flags, False)
    assert ing.rejects["too_late"] > 0
    assert (s.sent, s.received, s.lost, s.duplicates, s.reordered) == (
        t.max_seq + 1, t.received, t.lost, t.duplicates, t.reordered)


async def test_a_forger_on_the_path_changes_nothing_in_the_base_figures(procs: Procs, tmp_path: Path) -> None:
    """Sender -> lossy proxy (drops 30 of 200) -> logger, and a forger who sees every
    datagram sends each missing one with the seq it lacks: the logger still counts 30
    lost, every forgery counted as bad_mac."""
    db = tmp_path / "t.db"
    lport = free_udp_port()
    lossd = await procs.lossd(db, lport)
    drop = set(range(100, 130))
    proxy, pport = await start_proxy(lport, drop=drop)
    proxy.expect = 200
    sender = await procs.sender(pport, "--rate", "400", "--count", "200", "--quiet")
    assert await sender.wait() == 0
    await proxy.done.wait()
    template = proxy.sample
    assert template is not None
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for seq in sorted(drop):
            for forged in _forgeries(template, seq):
                s.sendto(forged, (LOOPBACK, lport))
    assert await lossd.stop() == 0
    with PacketStore.open_readonly(db) as store:
        (info,) = store.runs()
        rows = store.run_rows(info.run_id)
        sm = summarise(info.run_id, rows.seq, rows.send_ns, rows.recv_ns, rows.flags, False)
        assert (sm.sent, sm.lost) == (200, 30)
        assert store.reject_counts() == {"bad_mac": 4 * len(drop)}


@pytest.mark.parametrize("tool", ["manetd.telemetry.lossd", "manetd.telemetry.sender"])
@pytest.mark.parametrize(("problem", "expect"), [
    ("missing", "telemetry key file not found"), ("0644", "mode 644): refused"),
    ("weak", "weak"), ("other key", None)])
async def test_the_tools_refuse_a_key_that_breaks_the_rule(procs: Procs, tmp_path: Path, tool: str,
                                                          problem: str, expect: str | None) -> None:
    key = tmp_path / "k.key"
    if problem == "0644":
        write_key(key).chmod(0o644)
    elif problem == "weak":
        write_key(key, bytes(32))
    elif problem == "other key":
        write_key(key, bytes(range(120, 152)))
    args = (["--db", str(tmp_path / "t.db"), "--listen", LOOPBACK, "--port", str(free_udp_port())]
            if tool.endswith("lossd") else [f"{LOOPBACK}:{free_udp_port()}", "--status-socket", "",
                                            "--count", "3"])
    p = await procs.start(tool, *args, "--key-file", str(key))
    if expect is None:  # a usable key: the tool runs (what it signs, others' loggers refuse)
        if tool.endswith("lossd"):
            await p.wait_line(lambda s: s.startswith("manet-lossd: listening"))
            assert await p.stop() == 0
        else:
            assert await p.wait() == 0
        return
    assert await p.wait() == 2
    assert expect in p.stderr and str(key) in p.stderr and "fix: " in p.stderr
