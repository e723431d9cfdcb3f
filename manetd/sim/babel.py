"""babeld's link costs from its hello history, for every node's neighbours at once.

What each node ``j`` keeps for each neighbour ``i`` (index ``[j, i]``), as babeld 1.12
does on a ``type wireless`` interface (``neighbour.c``, ``message.c``):

- a 16-bit reachability register ``reach`` (the last 16 hellos, newest in the top
  bit), the expected hello sequence number and the time of the last hello. A hello
  shifts the register right by the hellos its sequence number says were missed, then
  once more with the top bit set. A neighbour check (every ``roughly(1.5 x
  interval)``, and at most ``roughly(1.5 x interval)`` after any hello) counts a hello
  as missed 0.7 intervals after it was due (:data:`HELLO_SLACK`) and shifts the
  register by as many zeros; an empty register drops the neighbour;
- ``rxcost`` from the register (:func:`rxcost`): ``0x8000 x 256 / (sreach + 1)`` with
  the two newest hellos weighted 2 and 1.5 (``sreach``), so a loss-free link costs
  256, and 341, 512, 1024 after 1, 2, 3 hellos missed; infinite with none of the 12
  newest heard. It remembers the misses of the last 16 hellos: soon after a repair a
  link costs more than a settled one, and a fresh miss raises it sooner;
- ``txcost``: the neighbour's rxcost of this node, from its last IHU. IHUs travel in
  the hello's packet: to every neighbour each third hello, to marginal ones (txcost
  384 or more, or a miss among the 4 newest hellos) with every hello. No IHU for 10
  IHU intervals (30 hellos), or 3 intervals with nothing heard, makes it infinite;
- the link cost (:func:`link_cost`): ETX, ``txcost x rxcost / 256``, each at least 256.

Costs are in babeld's metric units (256 a loss-free hop; :data:`INFINITY` is no
route). A neighbour whose register shows a new association (a hello after 7 or more
misses) is sent a hello at once (babeld's early feedback): :meth:`BabelLinks.hello`
returns the nodes that do so.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

INFINITY = 0xFFFF
"""babeld's infinite metric (no route)."""
HOP_COST = 256
"""A loss-free wireless hop (babeld's default ``rxcost`` on wireless interfaces)."""
HELLO_SLACK = 0.7
"""Hello intervals after a hello was due before a neighbour check counts it missed."""
CHECK_FACTOR = 1.5
"""Neighbour checks every ``roughly(1.5 x hello interval)`` (babeld's main loop)."""
IHU_FACTOR = 3
"""The IHU interval in hello intervals (babeld sends a full IHU every third hello)."""
MARGINAL_TXCOST = 384
"""A neighbour with this txcost or more gets an IHU with every hello."""
FLUSH_S = 300.0
"""A neighbour not heard for this long is dropped (s)."""
STALE_S = 180.0
"""No hello (rxcost) or IHU (txcost) for this long makes the cost infinite (s)."""
LATE_S = 40.0
"""From this long without a hello the rxcost grows with the delay (s)."""


def roughly(rng: np.random.Generator, value: float) -> float:
    """babeld's ``roughly``: ``value`` times a factor drawn uniformly in [0.75, 1.25)."""
    return value * (0.75 + 0.5 * float(rng.random()))


def rxcost(reach: IntArray, delay_s: FloatArray) -> IntArray:
    """babeld's rxcost of a wireless link (metric units) from its register ``reach``
    and the time since its last hello ``delay_s`` (s); :data:`INFINITY` when none of
    the 12 newest hellos came or the last is :data:`STALE_S` old."""
    sreach = ((reach & 0x8000) >> 2) + ((reach & 0x4000) >> 1) + (reach & 0x3FFF)
    cost = (0x8000 * HOP_COST) // (sreach + 1)
    delay = np.where(np.isfinite(delay_s), np.clip(delay_s, 0.0, 2.0 * FLUSH_S), 2.0 * FLUSH_S)
    delay_ms = np.floor(delay * 1000.0).astype(np.int64)
    late = delay_ms >= int(LATE_S * 1000)
    cost = np.where(late, (cost * (delay_ms - 20000) + 10000) // 20000, cost)
    dead = ((reach & 0xFFF0) == 0) | (delay_ms >= int(STALE_S * 1000))
    return np.where(dead, INFINITY, np.minimum(cost, INFINITY))


def link_cost(txcost: IntArray, rx: IntArray) -> IntArray:
    """babeld's cost of a wireless link from its txcost and rxcost (metric units):
    ETX, each direction counted as at least a loss-free hop."""
    a = np.maximum(txcost, HOP_COST)
    b = np.maximum(rx, HOP_COST)
    etx = np.minimum((a * b + 128) >> 8, INFINITY)
    both_low = (txcost < HOP_COST) & (rx < HOP_COST)
    out = np.where(both_low, txcost, etx)
    return np.where((txcost >= INFINITY) | (rx >= INFINITY), INFINITY, out)


class BabelLinks:
    """Every node's babeld neighbour table for every ordered pair (N, N).

    Parameters
    ----------
    n:
        Number of nodes.
    hello_interval_s:
        Every node's hello interval (s), which its hellos announce.
    """

    def __init__(self, n: int, hello_interval_s: float) -> None:
        self.n = n
        self.interval_s = hello_interval_s
        self.exists = np.zeros((n, n), dtype=bool)
        """[j, i]: j has a neighbour entry for i."""
        self.reach = np.zeros((n, n), dtype=np.int64)
        """[j, i]: j's 16-hello register of i's hellos (newest in bit 15)."""
        self.expected = np.full((n, n), -1, dtype=np.int64)
        self.hello_s = np.full((n, n), -math.inf)
        self.txcost = np.full((n, n), INFINITY, dtype=np.int64)
        """[j, i]: i's rxcost of j as i's last IHU to j gave it."""
        self.ihu_s = np.zeros((n, n))
        self.ihu_interval_s = np.zeros((n, n))
        self.seqno = np.zeros(n, dtype=np.int64)
        """[i]: the sequence number of i's last hello."""
        self.cost: FloatArray = np.full((n, n), math.inf)
        """[j, i]: j's link cost to i as of its last event (metric units; inf: none)."""

    def rxcosts(self, j: int, now_s: float) -> IntArray:
        """Node ``j``'s rxcost of each node (N,), :data:`INFINITY` without an entry."""
        out = rxcost(self.reach[j], now_s - self.hello_s[j])
        return np.where(self.exists[j], out, INFINITY)

    def hello(self, s: int, rx: IntArray, now_s: float) -> IntArray:
        """``s`` sends a hello (and its IHUs) that nodes ``rx`` receive at ``now_s``
        (s). Returns the receivers that answer with a hello at once (a new association)."""
        self.seqno[s] += 1
        seq = int(self.seqno[s])
        full = seq % IHU_FACTOR == 0
        ihu = self.exists[s] & (full | (self.txcost[s] >= MARGINAL_TXCOST)
                                | ((self.reach[s] & 0xF000) != 0xF000))
        ihu_value = self.rxcosts(s, now_s)
        feedback = []
        for j in rx.tolist():
            if not self.exists[j, s]:
                self._create(j, s, now_s)
            self._heard(j, s, seq, now_s)
            if (int(self.reach[j, s]) & 0xBF00) == 0x8000:
                feedback.append(j)
            if ihu[j]:
                self.txcost[j, s] = ihu_value[j]
                self.ihu_s[j, s] = now_s
                self.ihu_interval_s[j, s] = IHU_FACTOR * self.interval_s
            self._update_cost(j, s, now_s)
        return np.array(feedback, dtype=np.int64)

    def _create(self, j: int, s: int, now_s: float) -> None:
        self.exists[j, s] = True
        self.reach[j, s] = 0
        self.expected[j, s] = -1
        self.hello_s[j, s] = -math.inf
        self.txcost[j, s] = INFINITY
        self.ihu_s[j, s] = now_s
        self.ihu_interval_s[j, s] = 0.0

    def _heard(self, j: int, s: int, seq: int, now_s: float) -> None:
        """babeld's ``update_neighbour`` for a hello numbered ``seq``."""
        reach = int(self.reach[j, s])
        missed = 0
        if self.expected[j, s] >= 0 and reach > 0:
            missed = seq - int(self.expected[j, s]) - 1
            if missed < -8:  # a neighbour that restarted: start afresh
                reach, missed = 0, 0
            elif missed < 0:  # a late hello
                reach, missed = (reach << -missed) & 0xFFFF, 0
        self.hello_s[j, s] = now_s
        reach >>= missed
        self.reach[j, s] = (reach >> 1) | 0x8000
        self.expected[j, s] = seq

    def check(self, j: int, now_s: float) -> bool:
        """Node ``j``'s neighbour check at ``now_s`` (s): count missed hellos, drop
        empty neighbours, expire txcosts. Returns whether a link cost changed."""
        interval = self.interval_s
        nb = self.exists[j].nonzero()[0]
        if nb.size == 0:
            return False
        elapsed = now_s - self.hello_s[j, nb]
        missed = np.floor((elapsed - HELLO_SLACK * interval) / interval + 1e-9).astype(np.int64)
        missed = np.where(np.isfinite(elapsed), np.maximum(missed, 0), 0)
        shift = missed > 0
        if shift.any():
            k = nb[shift]
            self.hello_s[j, k] += missed[shift] * interval
            self.reach[j, k] >>= np.minimum(missed[shift], 16)
            self.expected[j, k] += missed[shift]
        gone = nb[(self.reach[j, nb] == 0) | (now_s - self.hello_s[j, nb] > FLUSH_S)]
        self.exists[j, gone] = False
        delay = now_s - self.ihu_s[j, nb]
        ihu_iv = self.ihu_interval_s[j, nb]
        due = ~((ihu_iv > 0) & (delay < 3 * ihu_iv))
        lost = due & ((delay >= STALE_S) | ((self.reach[j, nb] & 0xFFF0) == 0)
                      | ((ihu_iv > 0) & (delay >= 10 * ihu_iv)))
        reset = nb[lost & (self.txcost[j, nb] < INFINITY)]
        self.txcost[j, reset] = INFINITY
        self.ihu_s[j, nb[lost]] = now_s
        before = self.cost[j].copy()
        self._update_cost(j, nb, now_s)
        self.cost[j, gone] = math.inf
        return not np.array_equal(before, self.cost[j])

    def _update_cost(self, j: int, i: int | IntArray, now_s: float) -> None:
        k = np.atleast_1d(i)
        c = link_cost(self.txcost[j, k], rxcost(self.reach[j, k], now_s - self.hello_s[j, k]))
        self.cost[j, k] = np.where(c >= INFINITY, math.inf, c.astype(float))

    def restart(self, m: int) -> None:
        """``m``'s babeld restarts: it forgets its neighbours, and its hello sequence
        numbers start elsewhere (the others' registers start afresh at its next hello)."""
        self.exists[m] = False
        self.reach[m] = 0
        self.txcost[m] = INFINITY
        self.cost[m] = math.inf
        self.seqno[m] += 1 << 10
