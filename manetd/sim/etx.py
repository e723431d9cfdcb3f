"""olsrd's ``etx_ff`` link quality, for every node's link set at once (vectorised).

What each node ``j`` keeps for each link entry towards a neighbour ``i`` (index
``[j, i]``), as olsrd's ``lq_plugin_default_ff.c`` does:

- a ring of ``window`` one-second buckets (``LQ_FF_WINDOW`` 32), each with the
  packets received from ``i`` and the packets ``i`` sent (``total``, from the gaps
  in ``i``'s packet sequence numbers: a gap of k counts k sent, one received);
- every second (the plugin's timer, 1000 ms, whatever the hello interval):
  ``LQ = received / total`` over the window, as a byte ``floor(255 LQ)``. A new link
  starts with a window of 4 buckets (``LQ_FF_QUICKSTART_INIT``) that grows by one a
  second, and with 3 packets counted as sent and lost in every bucket not yet used,
  so its LQ rises slowly: ``t / (t + 12)`` after ``t`` s of one hello a second.
  Lost hellos are counted from time as well: a loss timer fires 1.5 hello intervals
  after the last hello and then every interval; with more than one fire since the
  last packet, ``received`` is scaled by ``(window - missed x interval) / window``;
- ``NLQ`` = the LQ that ``i``'s last hello gave for ``j`` (0 if it did not list
  ``j``);
- a smoothed (LQ, NLQ) that follows the current pair only on a relevant change
  (more than a tenth, or up to 255); when any link of the node changes relevantly,
  all its links take their current pair. Link cost (ETX) =
  ``255^2 / (LQ_byte x NLQ_byte)`` from the smoothed pair, broken (``inf``) when
  either byte is below 25 (``MINIMAL_USEFUL_LQ`` 0.1); hellos and TCs carry the
  smoothed pair.

The first packet of a new link entry is the hello that creates it and is not
counted (olsrd's packet parser runs before the hello makes the entry).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

LQ_BUCKET_S = 1.0
"""The etx_ff timer's period (s): one bucket per second."""
QUICKSTART_BUCKETS = 4
"""Window size (buckets) of a new link entry (``LQ_FF_QUICKSTART_INIT``)."""
QUICKSTART_TOTAL = 3
"""Packets counted as sent in every bucket of a new link entry."""
MIN_LQ_BYTE = 25
"""``255 * MINIMAL_USEFUL_LQ`` (0.1), truncated: below it a link is broken."""
SEQ_JUMP = 256
"""A sequence gap above this counts as 1 (a restarted neighbour)."""


def etx_cost(lq_byte: IntArray, nlq_byte: IntArray) -> FloatArray:
    """ETX ``255^2 / (LQ x NLQ)`` of byte-valued pairs; ``inf`` when either is below
    :data:`MIN_LQ_BYTE` (broken)."""
    ok = (lq_byte >= MIN_LQ_BYTE) & (nlq_byte >= MIN_LQ_BYTE)
    with np.errstate(divide="ignore"):
        c = 65025.0 / (lq_byte * nlq_byte).astype(np.float64)
    return np.asarray(np.where(ok, np.maximum(c, 1.0), math.inf), dtype=np.float64)


def _relevant(cur: IntArray, smooth: IntArray) -> BoolArray:
    """etx_ff's hysteresis: a change of more than a tenth of the smoothed byte, or a
    rise to 255."""
    up = (smooth < cur) & ((cur == 255) | (cur - smooth > smooth // 10))
    down = (smooth > cur) & (smooth - cur > smooth // 10)
    return np.asarray(up | down, dtype=bool)


class EtxFF:
    """Every node's etx_ff state for every ordered pair (N, N).

    Parameters
    ----------
    n:
        Number of nodes.
    window:
        Buckets in the full window (olsrd's ``LQ_FF_WINDOW``, 32).
    """

    def __init__(self, n: int, window: int = 32) -> None:
        self.n = n
        self.window = window
        self.received = np.zeros((n, n, window), dtype=np.int64)
        self.total = np.zeros((n, n, window), dtype=np.int64)
        self.size = np.zeros((n, n), dtype=np.int64)
        self.active = np.zeros((n, n), dtype=np.int64)
        self.last_seq = np.full((n, n), -1, dtype=np.int64)
        self.last_packet_s = np.full((n, n), -math.inf)
        self.lq = np.zeros((n, n), dtype=np.int64)
        """[j, i]: byte LQ of j's link to i (what j receives of i's packets)."""
        self.nlq = np.zeros((n, n), dtype=np.int64)
        """[j, i]: byte NLQ (what i said it receives of j's)."""
        self.smooth_lq = np.zeros((n, n), dtype=np.int64)
        self.smooth_nlq = np.zeros((n, n), dtype=np.int64)
        self.cost: FloatArray = np.full((n, n), math.inf)
        """[j, i]: ETX of j's link to i from the smoothed pair; inf broken or none."""

    def create(self, rx: IntArray, s: int, now_s: float) -> None:
        """Nodes ``rx`` make a new link entry for ``s`` (a hello from it, no entry)."""
        if rx.size == 0:
            return
        self.received[rx, s, :] = 0
        self.total[rx, s, :] = QUICKSTART_TOTAL
        self.size[rx, s] = QUICKSTART_BUCKETS
        self.active[rx, s] = 0
        self.last_seq[rx, s] = -1
        self.last_packet_s[rx, s] = now_s
        for a in (self.lq, self.nlq, self.smooth_lq, self.smooth_nlq):
            a[rx, s] = 0
        self.cost[rx, s] = math.inf

    def count(self, rx: IntArray, s: int, seq: int, now_s: float) -> None:
        """Nodes ``rx`` (each with a link entry for ``s``) received ``s``'s packet
        number ``seq``."""
        # a handful of receivers per frame: scalar item access beats fancy indexing
        # (sim bench, corridor_realistic: routing stage)
        last_seq, active = self.last_seq, self.active
        received, total, last_s = self.received, self.total, self.last_packet_s
        for j in rx.tolist():
            last = int(last_seq[j, s])
            gap = 1 if last < 0 else seq - last
            if gap > SEQ_JUMP or gap < 1:
                gap = 1
            b = int(active[j, s])
            received[j, s, b] += 1
            total[j, s, b] += gap
            last_seq[j, s] = seq
            last_s[j, s] = now_s

    def heard_hello(self, rx: IntArray, s: int, listed: BoolArray) -> None:
        """``s``'s hello reached ``rx``: NLQ is the LQ it gives for each of them
        (its smoothed byte), 0 where it did not list them."""
        if rx.size:
            self.nlq[rx, s] = np.where(listed, self.smooth_lq[s, rx], 0)

    def tick(self, j: int, exists: BoolArray, last_hello_s: FloatArray, now_s: float,
             hello_interval_s: float) -> bool:
        """Node ``j``'s one-second timer over its link entries ``exists`` (N,):
        LQ from the window, then the hysteresis. ``last_hello_s`` (N,): when j last
        heard each neighbour's hello. Returns whether a link cost changed."""
        ii = exists.nonzero()[0]
        if ii.size == 0:
            return False
        w = self.window
        size = np.minimum(self.size[j, ii] + 1, w)
        self.size[j, ii] = size
        used = np.arange(w)[None, :] < size[:, None]
        rec = np.sum(self.received[j, ii] * used, axis=1)
        tot = np.sum(self.total[j, ii] * used, axis=1)
        h = hello_interval_s
        fires = np.floor((now_s - last_hello_s[ii] - 1.5 * h) / h) + 1.0
        before = np.floor((self.last_packet_s[j, ii] - last_hello_s[ii] - 1.5 * h) / h) + 1.0
        missed = np.maximum(fires, 0.0) - np.maximum(before, 0.0)
        interval = np.floor(missed * h).astype(np.int64)
        scaled = np.where(interval > w, 0, (rec * (w - interval)) // w)
        rec = np.where(missed > 1, scaled, rec)
        with np.errstate(divide="ignore", invalid="ignore"):
            lq = np.where(tot > 0, np.floor(255.0 * rec / np.maximum(tot, 1)), 0.0)
        self.lq[j, ii] = np.minimum(lq.astype(np.int64), 255)
        act = (self.active[j, ii] + 1) % w
        self.active[j, ii] = act
        self.received[j, ii, act] = 0
        self.total[j, ii, act] = 0
        return self._smooth(j, ii)

    def _smooth(self, j: int, ii: IntArray) -> bool:
        lq, nlq = self.lq[j, ii], self.nlq[j, ii]
        slq, snlq = self.smooth_lq[j, ii], self.smooth_nlq[j, ii]
        relevant = _relevant(lq, slq) | _relevant(nlq, snlq)
        if not relevant.any():
            return False
        perfect = (slq == 255) & (snlq == 255)
        take = relevant | (~perfect & ((slq != lq) | (snlq != nlq)))
        slq = np.where(take, lq, slq)
        snlq = np.where(take, nlq, snlq)
        self.smooth_lq[j, ii] = slq
        self.smooth_nlq[j, ii] = snlq
        old = self.cost[j, ii]
        new = etx_cost(slq, snlq)
        self.cost[j, ii] = new
        return not np.array_equal(old, new)

    def drop(self, exists: BoolArray) -> None:
        """Forget the cost of link entries no longer in ``exists`` (N, N)."""
        self.cost[~exists] = math.inf
