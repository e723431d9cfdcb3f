"""Loss statistics of one run from its stored rows (sans-IO, numpy).

Input: the run's rows in arrival order (the database's row order): sequence
numbers, the sender's send times and the logger's receive times (ns since the Unix
epoch), and the packets' flags. Definitions match :mod:`manetd.telemetry.seqtrack`:

- ``sent`` = highest sequence number + 1 (packets lost after the last received one
  cannot be seen); ``received`` = distinct sequence numbers; ``lost`` = sent -
  received; ``loss_ratio`` = lost / sent;
- ``duplicates`` = rows - received; ``reordered`` = first copies that arrived
  after a higher sequence number;
- ``longest_outage_s``: the longest time (s, on the sender's clock) without a
  delivered packet: send time of the first packet received after a run of lost
  ones minus that of the last one received before it (0 without loss);
- one-way latency = receive time - send time of first copies (s); quoted only when
  both clocks were synchronised (or the caller says they are);
- loss by the agent's distance from the base (:func:`loss_by_distance`): every
  datagram carries the agent's pose, a lost one is placed between its neighbours;
- loss by the route's hop count (:func:`loss_by_hops`): the logger stores each
  datagram's hop count from its IP TTL (:mod:`manetd.telemetry.hops`); a lost one is
  counted at the hop count of the last one received before it (the route it was
  sent along, as far as the base knows).

Send times of lost packets are interpolated from their received neighbours (linear
in the sequence number) to place them on the time axis. Send times are first made
non-decreasing in the sequence number (a sender clock stepped back, or forged rows,
would otherwise give negative intervals). A row whose sequence number is outside
``[0, 2**62)`` makes the run one that cannot be analysed (:class:`AnalysisError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manetd.telemetry.wire import FLAG_CLOCK_SYNCED, FLAG_POSE, MAX_SEQ

IntArray = npt.NDArray[np.int64]

MAX_SERIES_S = 30 * 86_400  # longest run (s) given a per-second series


class AnalysisError(ValueError):
    """The rows cannot be analysed as asked (a sequence number out of range, an
    implausibly long time axis). The only error :func:`summarise` and
    :func:`loss_series` raise on what a database holds."""


@dataclass(frozen=True, slots=True)
class RunSummary:
    """Summary of one run; times in s, latencies None when the clocks are not synced."""

    run_id: int
    rows: int
    sent: int
    received: int
    lost: int
    loss_ratio: float
    duplicates: int
    reordered: int
    longest_outage_s: float
    duration_s: float
    period_s: float
    first_send_ns: int
    with_pose: int
    clocks_synced: bool
    latency_p50_s: float | None
    latency_p90_s: float | None
    latency_p99_s: float | None
    latency_max_s: float | None


@dataclass(frozen=True, slots=True)
class LossCounts:
    """Packets sent, received and lost per bin (the bins: a subclass's)."""

    sent: IntArray
    received: IntArray
    lost: IntArray

    @property
    def loss_ratio(self) -> npt.NDArray[np.float64]:
        """Lost / sent per bin (NaN where nothing was sent)."""
        out = np.full(self.sent.shape, np.nan)
        some = self.sent > 0
        out[some] = self.lost[some] / self.sent[some]
        return out


@dataclass(frozen=True, slots=True)
class LossSeries(LossCounts):
    """Per-second counts by send time: bin ``i`` covers ``[t_s[i], t_s[i] + 1)`` s
    from the estimated send time of sequence number 0."""

    t_s: IntArray


@dataclass(frozen=True, slots=True)
class _Distinct:
    seqs: IntArray  # sorted distinct received sequence numbers
    send_ns: IntArray  # send time of each one's first copy, made non-decreasing in seqs
    first_idx: IntArray  # row index of each one's first copy
    period_ns: float  # median send interval (>= 0)


def _distinct(seq: IntArray, send_ns: IntArray) -> _Distinct:
    """The distinct sequence numbers and their send times. Sequence numbers outside
    ``[0, 2**62)`` raise :class:`AnalysisError`; send times are made non-decreasing
    in the sequence number (a sender clock stepped back, or forged times, would
    otherwise fold the time axis and give negative intervals)."""
    if len(seq) == 0:
        raise AnalysisError("no rows")
    seqs, first_idx = np.unique(seq, return_index=True)
    if seqs[0] < 0 or seqs[-1] > MAX_SEQ:
        bad = int(seqs[0]) if seqs[0] < 0 else int(seqs[-1])
        raise AnalysisError(f"sequence number {bad} is outside [0, 2**62)")
    sends = np.maximum.accumulate(send_ns[first_idx])
    period = 0.0
    if len(seqs) >= 2:
        period = float(np.median(_intervals_ns(sends) / np.diff(seqs)))
    return _Distinct(seqs.astype(np.int64), sends.astype(np.int64), first_idx.astype(np.int64), period)


def _intervals_ns(times_ns: IntArray) -> npt.NDArray[np.float64]:
    """Differences of non-decreasing int64 times (ns), exact as unsigned 64-bit
    integers (a difference need not fit int64; float64 times lose ns near 2**60)."""
    return np.diff(times_ns.view(np.uint64)).astype(np.float64)


def _difference_ns(a: IntArray, b: IntArray) -> npt.NDArray[np.float64]:
    """``a - b`` (ns) of int64 times, exact where it fits int64 (forged times: float)."""
    approx = a.astype(np.float64) - b.astype(np.float64)
    exact = (a.view(np.uint64) - b.view(np.uint64)).view(np.int64).astype(np.float64)
    return np.where(np.abs(approx) < 2.0**62, exact, approx)


def missing_intervals(seq: IntArray) -> list[tuple[int, int]]:
    """Sequence numbers in ``[0, max(seq)]`` that never arrived, as sorted half-open
    intervals (memory grows with the received packets, not the sequence numbers)."""
    if len(seq) == 0:
        return []
    u = np.unique(seq)
    starts = np.concatenate(([-1], u[:-1])) + 1
    gap = u > starts
    return [(int(a), int(b)) for a, b in zip(starts[gap], u[gap], strict=True)]


def missing_seqs(seq: IntArray) -> IntArray:
    """The sequence numbers of :func:`missing_intervals`, one by one (small runs)."""
    parts = [np.arange(a, b, dtype=np.int64) for a, b in missing_intervals(seq)]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def reordered_count(seq: IntArray) -> int:
    """First copies (in arrival order) that arrived after a higher sequence number."""
    if len(seq) < 2:
        return 0
    _, first_idx = np.unique(seq, return_index=True)
    first = np.zeros(len(seq), dtype=bool)
    first[first_idx] = True
    prev_max = np.empty(len(seq), dtype=np.int64)
    prev_max[0] = -1
    prev_max[1:] = np.maximum.accumulate(seq)[:-1]
    return int(np.count_nonzero(first & (seq < prev_max)))


def send_times_ns(seq_all: IntArray, d: _Distinct) -> npt.NDArray[np.float64]:
    """Send time (ns) of every sequence number in ``seq_all``: measured for received
    ones, interpolated (extrapolated with the median period) for lost ones."""
    xs = d.seqs.astype(np.float64)
    ys = d.send_ns.astype(np.float64)
    q = seq_all.astype(np.float64)
    out = np.interp(q, xs, ys)
    before = q < xs[0]
    out[before] = ys[0] - (xs[0] - q[before]) * d.period_ns
    after = q > xs[-1]
    out[after] = ys[-1] + (q[after] - xs[-1]) * d.period_ns
    return out


def summarise(run_id: int, seq: IntArray, send_ns: IntArray, recv_ns: IntArray, flags: IntArray,
              logger_synced: bool, clocks: bool | None = None) -> RunSummary:
    """The :class:`RunSummary` of one run's rows (arrival order; at least one row,
    else :class:`AnalysisError`).

    ``logger_synced``: every logger session that stored rows of the run had a
    synchronised clock; ``clocks``: override (True/False) the synchronisation
    judgement, None = the packets' flags and ``logger_synced`` decide.
    """
    d = _distinct(seq, send_ns)
    rows = len(seq)
    sent = int(d.seqs[-1]) + 1
    received = len(d.seqs)
    lost = sent - received
    outage_ns = 0.0
    if lost:
        steps = np.diff(d.seqs)
        gaps = steps > 1
        if np.any(gaps):
            outage_ns = float(np.max(_intervals_ns(d.send_ns)[gaps]))
        if d.seqs[0] > 0:
            outage_ns = max(outage_ns, (float(d.seqs[0]) + 1.0) * d.period_ns)
    synced = bool(np.all(flags & FLAG_CLOCK_SYNCED)) and logger_synced if clocks is None else clocks
    lat: list[float | None] = [None, None, None, None]
    if synced:
        lat_s = _difference_ns(recv_ns[d.first_idx], send_ns[d.first_idx]) / 1e9  # as sent
        lat = [float(v) for v in np.percentile(lat_s, [50.0, 90.0, 99.0, 100.0])]
    first_send = float(send_times_ns(np.zeros(1, dtype=np.int64), d)[0])
    return RunSummary(
        run_id=run_id, rows=rows, sent=sent, received=received, lost=lost,
        loss_ratio=lost / sent, duplicates=rows - received, reordered=reordered_count(seq),
        longest_outage_s=outage_ns / 1e9,
        duration_s=(float(d.send_ns[-1]) - first_send) / 1e9 + d.period_ns / 1e9,
        period_s=d.period_ns / 1e9, first_send_ns=round(first_send),
        with_pose=int(np.count_nonzero(flags[d.first_idx] & FLAG_POSE)),
        clocks_synced=synced, latency_p50_s=lat[0], latency_p90_s=lat[1],
        latency_p99_s=lat[2], latency_max_s=lat[3])


def loss_series(seq: IntArray, send_ns: IntArray) -> LossSeries:
    """Packets sent, received and lost per second of send time (at least one row).

    Memory and time grow with the received packets and the number of seconds, not
    with the sequence numbers, so a forged huge sequence number cannot exhaust
    memory; a run longer than :data:`MAX_SERIES_S` raises :class:`AnalysisError`.
    Send times are non-decreasing in the sequence number (:func:`_distinct`).
    """
    d = _distinct(seq, send_ns)
    xs = [int(v) for v in d.seqs]
    ys = [int(v) for v in d.send_ns]
    if xs[0] > 0:  # place sequence number 0 by the median period
        ys.insert(0, ys[0] - round(xs[0] * d.period_ns))
        xs.insert(0, 0)
    t0 = ys[0]
    n = (ys[-1] - t0) // 1_000_000_000 + 1
    if n > MAX_SERIES_S:
        raise AnalysisError(f"run spans {n} s of send time, more than {MAX_SERIES_S} s: "
                            "implausible send times or sequence numbers")
    ys = [y - t0 for y in ys]  # from here on within MAX_SERIES_S s: fits int64
    y_arr = np.array(ys, dtype=np.int64)
    edges = np.arange(n + 1, dtype=np.int64) * 1_000_000_000
    js = np.searchsorted(y_arr, edges, side="left")
    cum = np.where(js == 0, 0, xs[-1] + 1).astype(np.int64)
    inner = (js > 0) & (js < len(ys))
    if np.any(inner):  # xs[j-1] is sent before the edge, xs[j] not: count k with t(k) < edge
        j = js[inner]
        x_arr = np.array(xs, dtype=np.int64)
        x0, dx = x_arr[j - 1], x_arr[j] - x_arr[j - 1]
        y0, dy = y_arr[j - 1], y_arr[j] - y_arr[j - 1]
        rise = edges[inner] - y0  # 0 < rise <= dy
        exact = dx <= (1 << 62) // rise  # rise * dx fits int64: exact integer count
        counted = np.where(exact, -((-rise * np.where(exact, dx, 0)) // dy),
                           np.minimum(dx, np.ceil(rise * (dx / dy)).astype(np.int64)))
        cum[inner] = x0 + counted  # a gap too long for that (forged): float, within the gap
    sent = np.diff(cum)
    rx_bins = y_arr[1:] if len(ys) > len(d.seqs) else y_arr
    received = np.bincount(rx_bins // 1_000_000_000, minlength=n).astype(np.int64)
    return LossSeries(t_s=np.arange(n, dtype=np.int64), sent=sent, received=received,
                      lost=sent - received)


MAX_PLACED_LOST = 2_000_000
"""Lost packets placed on the distance axis at most (one float each); a run that lost
more (a forged sequence number) gets no loss-by-distance figures."""
MAX_DISTANCE_BINS = 10_000


@dataclass(frozen=True, slots=True)
class DistanceBins(LossCounts):
    """Packets by the agent's distance from the base (m) when each was sent: bin ``i``
    covers ``[edges_m[i], edges_m[i + 1])``. ``with_pose``: received packets whose own
    pose placed them; every other packet (lost, or sent without a pose) is placed
    where the agent was by interpolation, linear in the sequence number, between the
    nearest packets with a pose (before the first one and after the last one: at
    theirs)."""

    edges_m: npt.NDArray[np.float64]
    with_pose: int


def _check_placeable(d: _Distinct, axis: str) -> IntArray:
    """The missing sequence numbers of ``d``'s run, or :class:`AnalysisError` when
    more than :data:`MAX_PLACED_LOST` would have to be placed on ``axis``."""
    lost_total = int(d.seqs[-1]) + 1 - len(d.seqs)
    if lost_total > MAX_PLACED_LOST:
        raise AnalysisError(f"{lost_total} packets lost, more than {MAX_PLACED_LOST} to place "
                            f"on the {axis} axis: implausible sequence numbers")
    return missing_seqs(d.seqs)


def loss_by_distance(seq: IntArray, send_ns: IntArray, flags: IntArray,
                     x_m: npt.NDArray[np.float64], y_m: npt.NDArray[np.float64],
                     base_xy_m: tuple[float, float], bin_m: float) -> DistanceBins:
    """The :class:`DistanceBins` of one run's rows (arrival order, as for
    :func:`summarise`; ``x_m``/``y_m`` the stored pose, NaN where a row has none).

    Raises :class:`AnalysisError` when no received packet carries a finite pose, when
    more than :data:`MAX_PLACED_LOST` packets were lost, or when the poses lie further
    than :data:`MAX_DISTANCE_BINS` bins from the base."""
    if not (math.isfinite(bin_m) and bin_m > 0):
        raise AnalysisError(f"distance bin {bin_m} m: must be a finite value above 0 m")
    d = _distinct(seq, send_ns)
    x, y = x_m[d.first_idx], y_m[d.first_idx]
    posed = ((flags[d.first_idx] & FLAG_POSE) != 0) & np.isfinite(x) & np.isfinite(y)
    if not posed.any():
        raise AnalysisError("no received packet carries the agent's pose")
    missing = _check_placeable(d, "distance")
    ps = d.seqs[posed].astype(np.float64)
    px, py = x[posed], y[posed]

    def distance(at: IntArray) -> npt.NDArray[np.float64]:
        q = at.astype(np.float64)
        out: npt.NDArray[np.float64] = np.hypot(np.interp(q, ps, px) - base_xy_m[0],
                                                np.interp(q, ps, py) - base_xy_m[1])
        return out

    rx_d = distance(d.seqs)
    lost_d = distance(missing)
    top = float(max(rx_d.max(), lost_d.max() if lost_d.size else 0.0))
    bins = math.floor(top / bin_m) + 1
    if bins > MAX_DISTANCE_BINS:
        raise AnalysisError(f"a pose is {top:.3g} m from the base, more than {MAX_DISTANCE_BINS} "
                            f"bins of {bin_m:g} m: implausible poses, or the wrong --base")
    received = np.bincount((rx_d // bin_m).astype(np.int64), minlength=bins)
    lost = np.bincount((lost_d // bin_m).astype(np.int64), minlength=bins)
    return DistanceBins(edges_m=np.arange(bins + 1, dtype=np.float64) * bin_m, sent=received + lost,
                        received=received, lost=lost, with_pose=int(np.count_nonzero(posed)))


@dataclass(frozen=True, slots=True)
class HopBins(LossCounts):
    """Packets by the hop count of the route they were sent along: entry ``i`` is
    ``hops[i]`` hops (1 = the agent's own link to the base). ``with_hops``: received
    packets whose own TTL gave the hop count; every other packet (lost, or received
    without a hop count) is counted at the hop count of the nearest received packet
    before it that has one (before the first one: at its)."""

    hops: IntArray
    with_hops: int


def loss_by_hops(seq: IntArray, send_ns: IntArray, hops: IntArray) -> HopBins:
    """The :class:`HopBins` of one run's rows (arrival order, as for :func:`summarise`;
    ``hops`` the stored hop count, -1 where a row has none).

    Raises :class:`AnalysisError` when no received packet has a hop count, or when
    more than :data:`MAX_PLACED_LOST` packets were lost."""
    d = _distinct(seq, send_ns)
    h = hops[d.first_idx]
    known = h >= 1
    if not known.any():
        raise AnalysisError("no received packet has a hop count")
    missing = _check_placeable(d, "hop count")
    ks = d.seqs[known]
    kh = h[known]

    def hop_at(at: IntArray) -> IntArray:
        k = np.searchsorted(ks, at, side="right") - 1
        out: IntArray = kh[np.maximum(k, 0)]
        return out

    top = int(kh.max())
    received = np.bincount(hop_at(d.seqs), minlength=top + 1)[1:].astype(np.int64)
    lost = np.bincount(hop_at(missing), minlength=top + 1)[1:].astype(np.int64)
    return HopBins(hops=np.arange(1, top + 1, dtype=np.int64), sent=received + lost,
                   received=received, lost=lost, with_hops=int(np.count_nonzero(known)))
