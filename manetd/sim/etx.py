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
from manetd.sim.etx_kernel import lq_tick

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

LQ_BUCKET_S = 1.0
"""The etx_ff timer's period (s): one bucket per second."""
QUICKSTART_BUCKETS = 4
"""Window size (buckets) of a new link entry (``LQ_FF_QUICKSTART_INIT``)."""
QUICKSTART_TOTAL = 3
"""Packets counted as sent in every bucket of a new link entry."""
SEQ_JUMP = 256
"""A sequence gap above this counts as 1 (a restarted neighbour)."""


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
        LQ from the window, then the hysteresis (one loop kernel,
        :func:`manetd.sim.etx_kernel.lq_tick`). ``last_hello_s`` (N,): when j last
        heard each neighbour's hello. Returns whether a link cost changed."""
        return bool(lq_tick(j, exists, last_hello_s, now_s, hello_interval_s, self.received,
                            self.total, self.size, self.active, self.last_packet_s, self.lq,
                            self.nlq, self.smooth_lq, self.smooth_nlq, self.cost))

    def forget(self, m: int) -> None:
        """Node ``m`` restarted: none of its link entries is left."""
        for a in (self.lq, self.nlq, self.smooth_lq, self.smooth_nlq, self.size, self.active):
            a[m, :] = 0
        self.received[m] = 0
        self.total[m] = 0
        self.last_seq[m, :] = -1
        self.last_packet_s[m, :] = -math.inf
        self.cost[m, :] = math.inf

    def drop(self, exists: BoolArray) -> None:
        """Forget the cost of link entries no longer in ``exists`` (N, N)."""
        self.cost[~exists] = math.inf
