"""Traffic over the simulated radio: the Brain's messages and the agent's telemetry.

- :class:`MessageBus`: delivers each node's outbox for the next tick. A broadcast
  (``dest is None``) reaches every node in radio range, each with the broadcast
  delivery ratio; a unicast reaches its ``dest`` only if it is in radio range,
  with the MAC-retried delivery ratio, and is lost otherwise.
- :class:`Telemetry`: the agent's 10 Hz packets with sequence numbers, forwarded
  hop by hop along each node's OWN routing table towards the base. A packet is
  lost at a node without a route (``no_route``), on a first hop out of radio
  range (``no_link``), to frame loss on a hop (``radio``) or when it exceeds the
  hop limit (``hop_limit``, a routing loop of stale tables).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.mission.contract import Outgoing
from manetd.mission.messages import Message, NodeId
from manetd.sim.radio import unicast_delivery
from manetd.sim.tracemetrics import joined

LOSS_REASONS = ("no_route", "no_link", "radio", "hop_limit")


@dataclass
class BusCounters:
    """Frames offered and lost by the message bus, by kind."""

    broadcast_frames: int = 0
    broadcast_receptions: int = 0
    unicast_sent: int = 0
    unicast_lost_out_of_range: int = 0
    unicast_lost_radio: int = 0
    unknown_dest: int = 0


class MessageBus:
    """One-hop delivery of the Brain's messages over the radio model."""

    def __init__(self, ids: Sequence[NodeId], rng: np.random.Generator,
                 min_quality: float, mac_retries: int) -> None:
        self.ids = tuple(ids)
        self.index = {n: i for i, n in enumerate(self.ids)}
        self._rng = rng
        self.min_quality = min_quality
        self.mac_retries = mac_retries
        self.counters = BusCounters()
        self._inbox: list[list[Message]] = [[] for _ in self.ids]
        self._pending: list[list[Message]] = [[] for _ in self.ids]
        n = len(self.ids)
        self._q: FloatArray = np.zeros((n, n))
        self._in_range: list[list[int]] = [[] for _ in range(n)]
        self._q_rows: list[list[float]] = [[] for _ in range(n)]
        self._lossless = [True] * n

    def begin_tick(self, q: FloatArray) -> None:
        """Take the tick's delivery matrix ``q`` (N, N): who is in range of whom."""
        # the same bytes: the same matrix (a cheaper test than np.array_equal's; a NaN or
        # -0.0 that it would call different gives the same lists below)
        same = self._q.shape == q.shape and self._q.tobytes() == q.tobytes()
        self._q = q
        if same:  # the disk radio's matrix changes only when a link does
            return
        n = q.shape[0]
        ii, jj = np.nonzero(q >= self.min_quality)
        qv = q[ii, jj]
        bounds = np.searchsorted(ii, np.arange(n + 1)).tolist()
        jl, ql = jj.tolist(), qv.tolist()
        self._in_range = [jl[bounds[i]:bounds[i + 1]] for i in range(n)]
        self._q_rows = [ql[bounds[i]:bounds[i + 1]] for i in range(n)]
        if qv.size and float(qv.min()) >= 1.0:
            self._lossless = [True] * n
        else:
            self._lossless = [all(x >= 1.0 for x in row) for row in self._q_rows]

    def send(self, sender: int, outbox: Sequence[Outgoing], q: FloatArray | None = None) -> None:
        """Put ``sender``'s outbox on the air; receptions become visible to
        :meth:`take` after the next :meth:`deliver` (the end of the tick), so the
        order in which nodes step within a tick does not matter. ``q`` (N, N) is the
        tick's delivery matrix, if :meth:`begin_tick` was not called with it."""
        if not outbox:
            return
        if q is not None and q is not self._q:
            self.begin_tick(q)
        rng = self._rng
        c = self.counters
        inr = self._in_range[sender]
        pending = self._pending
        for out in outbox:
            dest = out.dest
            if dest is None:
                c.broadcast_frames += 1
                if not inr:
                    continue
                if self._lossless[sender]:
                    ok = inr
                else:
                    draws = rng.random(len(inr)).tolist()
                    ok = [j for j, u, qq in zip(inr, draws, self._q_rows[sender], strict=True)
                          if u < qq]
                msg = out.msg
                for j in ok:
                    pending[j].append(msg)
                c.broadcast_receptions += len(ok)
                continue
            c.unicast_sent += 1
            k = self.index.get(dest)
            if k is None:
                c.unknown_dest += 1
                continue
            qj = float(self._q[sender, k])
            if qj < self.min_quality:
                c.unicast_lost_out_of_range += 1
            elif qj >= 1.0 or rng.random() < float(unicast_delivery(qj, self.mac_retries)):
                pending[k].append(out.msg)
            else:
                c.unicast_lost_radio += 1

    def connected(self, a: int, b: int) -> bool:
        """Whether ``a`` and ``b`` are joined by links in range in the tick's delivery
        matrix (:meth:`begin_tick`; quality >= ``min_quality``), over any number of
        hops (:func:`manetd.sim.tracemetrics.joined`)."""
        return joined(self._in_range, a, b)

    def deliver(self) -> None:
        """End of a tick: what was sent becomes receivable."""
        for j, box in enumerate(self._pending):
            if box:
                self._inbox[j].extend(box)
                self._pending[j] = []

    def take(self, node: int) -> list[Message]:
        """Messages received by ``node`` up to the last :meth:`deliver`, in order of
        sending; each message is taken once."""
        box = self._inbox[node]
        if box:
            self._inbox[node] = []
        return box


class RouteTable(Protocol):
    """Per-node first hops, as :class:`manetd.sim.routing.LinkStateRouting` holds them."""

    def first_hop_index(self, m: int, dest: int) -> int: ...


@dataclass
class Telemetry:
    """The agent's telemetry stream and what became of every packet.

    ``rate_hz``: packets per second; ``hop_limit``: hops before a packet is dropped.
    Per-packet records (``send_s``, ``delivered``, ``hops``, ``reason``) feed the
    report; reason codes index :data:`LOSS_REASONS` (-1 = delivered).
    """

    source: int
    sink: int
    rate_hz: float
    rng: np.random.Generator
    min_quality: float
    mac_retries: int
    hop_limit: int = 16
    start_s: float = 0.0
    seq: int = 0
    _next_s: float = 0.0
    send_s: list[float] = field(default_factory=list)
    hops: list[int] = field(default_factory=list)
    reason: list[int] = field(default_factory=list)
    radio_hops: int = 0
    """Hop transmissions attempted (each one a unicast over one link)."""

    def __post_init__(self) -> None:
        self._next_s = self.start_s

    def step(self, now_s: float, routes: RouteTable, q: FloatArray) -> None:
        """Send the packets due by ``now_s`` (s) and forward each to its fate."""
        period = 1.0 / self.rate_hz
        while self._next_s <= now_s + 1e-9:
            self._forward(self._next_s, routes, q)
            self._next_s = self.start_s + self.seq * period  # packet seq+1 is due then

    def _forward(self, t_s: float, routes: RouteTable, q: FloatArray) -> None:
        self.seq += 1
        node = self.source
        hops = 0
        why = -1
        while node != self.sink:
            if hops >= self.hop_limit:
                why = 3
                break
            nh = routes.first_hop_index(node, self.sink)
            if nh < 0:
                why = 0
                break
            qq = float(q[node, nh])
            if qq < self.min_quality:
                why = 1
                break
            self.radio_hops += 1
            if self.rng.random() >= float(unicast_delivery(qq, self.mac_retries)):
                why = 2
                break
            node = nh
            hops += 1
        self.send_s.append(t_s)
        self.hops.append(hops)
        self.reason.append(why)

    # --- summaries ---------------------------------------------------------------
    @property
    def sent(self) -> int:
        return len(self.reason)

    @property
    def lost(self) -> int:
        return sum(1 for r in self.reason if r >= 0)

    def lost_by_reason(self) -> dict[str, int]:
        counts = dict.fromkeys(LOSS_REASONS, 0)
        for r in self.reason:
            if r >= 0:
                counts[LOSS_REASONS[r]] += 1
        return counts

    def longest_outage_s(self) -> float:
        """Longest run of consecutive lost packets, as time (s): run length x period."""
        best = run = 0
        for r in self.reason:
            run = run + 1 if r >= 0 else 0
            best = max(best, run)
        return best / self.rate_hz

    def lost_per_second(self, duration_s: float) -> npt.NDArray[np.int64]:
        """Packets lost in each whole second of the run (index = second)."""
        n = max(1, math.ceil(duration_s))
        out = np.zeros(n, dtype=np.int64)
        for t, r in zip(self.send_s, self.reason, strict=True):
            if r >= 0:
                out[min(n - 1, int(t))] += 1
        return out
