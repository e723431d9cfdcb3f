"""Sequence accounting: the live tracker and the report's numpy analysis agree with a
plain set-based oracle, and seeding a tracker from the gaps reproduces its state."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from manetd.telemetry.analysis import (
    AnalysisError,
    loss_series,
    missing_intervals,
    missing_seqs,
    reordered_count,
    summarise,
)
from manetd.telemetry.seqtrack import Arrival, RunTracker
from manetd.telemetry.wire import FLAG_CLOCK_SYNCED, FLAG_POSE


def oracle(seqs: list[int]) -> dict[str, object]:
    seen: set[int] = set()
    top = -1
    reordered = dups = 0
    for s in seqs:
        if s in seen:
            dups += 1
        elif s < top:
            reordered += 1
        seen.add(s)
        top = max(top, s)
    missing = sorted(set(range(top + 1)) - seen)
    return {"received": len(seen), "dups": dups, "reordered": reordered, "missing": missing,
            "sent": top + 1}


arrivals = st.lists(st.integers(0, 60), min_size=1, max_size=150)


@given(arrivals)
def test_tracker_matches_oracle(seqs: list[int]) -> None:
    o = oracle(seqs)
    t = RunTracker()
    for s in seqs:
        t.add(s)
    assert t.received == o["received"]
    assert t.duplicates == o["dups"]
    assert t.reordered == o["reordered"]
    assert t.lost == len(o["missing"])  # type: ignore[arg-type]
    assert [q for lo, hi in t.missing() for q in range(lo, hi)] == o["missing"]
    assert t.rows == len(seqs)


@given(arrivals)
def test_analysis_matches_oracle(seqs: list[int]) -> None:
    o = oracle(seqs)
    a = np.array(seqs, dtype=np.int64)
    assert missing_seqs(a).tolist() == o["missing"]
    assert reordered_count(a) == o["reordered"]
    s = summarise(1, a, a * 1_000_000, a * 1_000_000 + 5, np.zeros(len(a), dtype=np.int64), False)
    assert (s.sent, s.received, s.lost, s.duplicates, s.reordered) == (
        o["sent"], o["received"], len(o["missing"]), o["dups"], o["reordered"])  # type: ignore[arg-type]
    assert s.rows == len(seqs)


@given(arrivals, arrivals)
def test_seeded_tracker_continues_like_the_original(first: list[int], then: list[int]) -> None:
    """A logger restart: seeding from (max, gaps) classifies later arrivals the same."""
    full = RunTracker()
    for s in first:
        full.add(s)
    seeded = RunTracker.seeded(full.max_seq, full.received, full.missing())
    assert seeded.lost == full.lost
    for s in then:
        assert seeded.add(s) == full.add(s)
    assert seeded.missing() == full.missing()


def test_arrival_kinds() -> None:
    t = RunTracker()
    assert [t.add(s) for s in (0, 1, 4, 2, 2, 4, 3, 5)] == [
        Arrival.NEW, Arrival.NEW, Arrival.NEW, Arrival.REORDERED, Arrival.DUPLICATE,
        Arrival.DUPLICATE, Arrival.REORDERED, Arrival.NEW]
    assert t.lost == 0 and t.missing() == []


def test_seeded_rejects_bad_intervals() -> None:
    with pytest.raises(ValueError):
        RunTracker.seeded(10, 6, [(5, 3)])
    with pytest.raises(ValueError):
        RunTracker.seeded(10, 6, [(2, 5), (4, 6)])
    with pytest.raises(ValueError):
        RunTracker.seeded(10, 6, [(8, 12)])
    with pytest.raises(ValueError):
        RunTracker.seeded(10, 12, [])


def _run(received: list[int], period_ns: int = 100_000_000, t0: int = 10**18) -> tuple[np.ndarray, ...]:
    seq = np.array(received, dtype=np.int64)
    send = t0 + seq * period_ns
    return seq, send, send + 2_000_000


def test_outage_is_the_longest_span_without_a_delivered_packet() -> None:
    # 10 Hz; lost 3..4 (outage 2 -> 5 = 0.3 s) and 10..19 (9 -> 20 = 1.1 s)
    got = [0, 1, 2, 5, 6, 7, 8, 9, 20, 21]
    seq, send, recv = _run(got)
    s = summarise(1, seq, send, recv, np.zeros(len(seq), dtype=np.int64), False)
    assert s.lost == 12 and s.sent == 22
    assert s.longest_outage_s == pytest.approx(1.1)
    assert s.period_s == pytest.approx(0.1)
    assert s.duration_s == pytest.approx(2.2)


def test_leading_loss_counts_as_outage_from_the_estimated_start() -> None:
    seq, send, recv = _run([15, 16, 17, 18])
    s = summarise(1, seq, send, recv, np.zeros(4, dtype=np.int64), False)
    assert s.lost == 15
    assert s.longest_outage_s == pytest.approx(1.6)
    assert s.first_send_ns == int(send[0] - 15 * 100_000_000)


def test_no_loss_no_outage_and_latency_only_when_synced() -> None:
    seq, send, recv = _run(list(range(50)))
    flags = np.full(50, FLAG_CLOCK_SYNCED | FLAG_POSE, dtype=np.int64)
    s = summarise(1, seq, send, recv, flags, logger_synced=True)
    assert s.lost == 0 and s.longest_outage_s == 0.0 and s.with_pose == 50
    assert s.clocks_synced and s.latency_p50_s == pytest.approx(0.002)
    assert s.latency_max_s == pytest.approx(0.002)
    s2 = summarise(1, seq, send, recv, flags, logger_synced=False)
    assert not s2.clocks_synced and s2.latency_p50_s is None
    flags[7] = 0
    assert summarise(1, seq, send, recv, flags, logger_synced=True).latency_p50_s is None
    assert summarise(1, seq, send, recv, flags, logger_synced=False, clocks=True).latency_p99_s is not None


def test_loss_series_places_lost_packets_in_their_second() -> None:
    # 10 Hz for 5 s; seconds 1 and 3 lose 4 and 10 packets
    lost = set(range(12, 16)) | set(range(30, 40))
    seq, send, _ = _run([q for q in range(50) if q not in lost])
    ser = loss_series(seq, send)
    assert ser.t_s.tolist() == [0, 1, 2, 3, 4]
    assert ser.sent.tolist() == [10] * 5
    assert ser.lost.tolist() == [0, 4, 0, 10, 0]
    assert (ser.received + ser.lost).tolist() == ser.sent.tolist()


def series_oracle(seq: np.ndarray, send: np.ndarray) -> tuple[list[int], list[int]]:
    """Per-sequence-number brute force: every seq gets an interpolated send time."""
    u, first = np.unique(seq, return_index=True)
    ys = np.maximum.accumulate(send[first])
    period = float(np.median(np.diff(ys) / np.diff(u))) if len(u) > 1 else 0.0
    xs = [int(v) for v in u]
    yl = [int(v) for v in ys]
    if xs[0] > 0:
        yl.insert(0, yl[0] - round(xs[0] * period))
        xs.insert(0, 0)
    from fractions import Fraction
    times = []
    for k in range(xs[-1] + 1):
        j = int(np.searchsorted(xs, k))
        if xs[j] == k:
            times.append(Fraction(yl[j]))
        else:
            times.append(yl[j - 1] + Fraction(k - xs[j - 1], xs[j] - xs[j - 1]) * (yl[j] - yl[j - 1]))
    bins = [int((t - yl[0]) // 10**9) for t in times]
    n = max(bins) + 1
    sent = [bins.count(i) for i in range(n)]
    got = set(xs[1:] if len(xs) > len(u) else xs)
    received = [sum(1 for k, b in enumerate(bins) if b == i and k in got) for i in range(n)]
    return sent, received


@given(st.lists(st.tuples(st.integers(0, 80), st.integers(0, 3 * 10**8)), min_size=1, max_size=60,
                unique_by=lambda t: t[0]))
def test_loss_series_matches_a_per_packet_oracle(pairs: list[tuple[int, int]]) -> None:
    """Irregular send intervals (0 to 0.3 s per step) and gaps anywhere."""
    pairs.sort()
    seq = np.array([p[0] for p in pairs], dtype=np.int64)
    send = 10**18 + np.cumsum([p[1] for p in pairs]).astype(np.int64)
    ser = loss_series(seq, send)
    sent, received = series_oracle(seq, send)
    assert ser.sent.tolist() == sent
    assert ser.received.tolist() == received
    assert int(ser.lost.sum()) == len(missing_seqs(seq))


def test_forged_huge_seq_costs_no_memory() -> None:
    seq = np.array([0, 1, 2, 2**62 - 1], dtype=np.int64)
    send = 10**18 + np.array([0, 1, 2, 3], dtype=np.int64) * 100_000_000
    s = summarise(1, seq, send, send, np.zeros(4, dtype=np.int64), False)
    assert s.sent == 2**62 and s.lost == 2**62 - 4
    ser = loss_series(seq, send)
    assert int(ser.sent.sum()) == 2**62 and int(ser.received.sum()) == 4
    assert missing_intervals(seq) == [(3, 2**62 - 1)]


def test_implausible_time_axis_is_an_analysis_error() -> None:
    seq = np.array([0, 1], dtype=np.int64)
    send = np.array([0, 2**62], dtype=np.int64)
    with pytest.raises(AnalysisError, match="implausible"):
        loss_series(seq, send)
