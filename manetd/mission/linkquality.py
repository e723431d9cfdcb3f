"""Link quality per neighbour, both directions, from beacon counters (sans-IO).

Every node beacons every ``beacon_period_s`` with its counter ``Beacon.seq`` (+1 per
beacon, modulo :data:`~manetd.mission.messages.BEACON_SEQ_MODULUS`). A receiver counts,
per neighbour, which of the last ``window`` counters it heard (a bit history, as
babeld keeps for hellos) and reports the ratio in its own beacon (``lq_ids`` /
``lq_rx``). Each end of a link thus knows:

- ``d_r`` = :meth:`LinkQualityTable.rx_ratio`: the share of the neighbour's beacons
  received here (reverse, the neighbour towards us);
- ``d_f`` = :meth:`LinkQualityTable.tx_ratio`: the share of our beacons the neighbour
  received, read from its beacon (forward);
- ``quality = d_f * d_r`` and ``ETX = 1 / (d_f * d_r)``, the expected transmissions of
  a frame and its acknowledgement, as olsrd (etx_ff) and babeld compute them.

Rules (``late`` = periods since the neighbour's last beacon was heard, receiver clock):

- A beacon whose counter advanced by ``d`` (modulo the counter's range) marks ``d - 1``
  beacons lost, if ``d <= late + SEQ_SLACK``. A counter that went back or jumped
  further than the time allows is a sender that restarted: the time since the last
  beacon says how many were missed (``round(late)``), not the counter. The same
  counter again is a duplicate (ignored, counted). After a silence of
  ``BEACON_SEQ_MODULUS - SEQ_SLACK`` periods or more (the counter may have wrapped)
  the history starts afresh.
- Silence: a beacon more than one period overdue counts as lost when a ratio is read
  (``missed = floor(late - 1)``), so a neighbour that stops beaconing decays to 0
  within ``window`` periods; the next beacon's counter then says what really happened
  (a sender that stopped beaconing lost nothing).
- Ratios cover the ``window`` periods up to now, or the periods since the neighbour was
  first heard when that is shorter. They are None until ``min_beacons`` beacons of it
  were heard (unmeasured: distance is the prior then). ``tx_ratio`` is the figure of the
  neighbour's latest report on us; 0.0 once it has not reported us for ``window``
  periods (it no longer hears us: a node reports only neighbours heard within the
  window); None if it never did.
- Bounded: at most ``max_nodes`` neighbours, the longest-silent forgotten first; a
  beacon reports at most ``reports_per_beacon`` of them, in turns when there are more.

The routing daemon's own view and the radio's, where a driver has them, come in as
:class:`LinkObservation` per neighbour (``BrainInputs.link_obs``): olsrd jsoninfo
``/links`` (LQ, NLQ, ETX), babeld's local socket (rxcost, txcost, cost), nl80211
station info (signal level). See ``manetd.net.linkviews`` for the parsers.

Units: s (receiver's clock), ratios in [0, 1], beacon counts, dBm.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TypeVar

from manetd.mission.messages import BEACON_SEQ_MODULUS, LQ_SCALE, MAX_LQ_REPORTS, Beacon, NodeId

SEQ_SLACK = 3
"""Beacons a counter may run ahead of the time since the last one (jitter, a burst
delivered late) before the jump is read as a restart."""
MAX_WINDOW = BEACON_SEQ_MODULUS // 2
"""Longest ``window`` (beacons): a counter gap is unambiguous only within half its range."""
_INV_SCALE = 1.0 / LQ_SCALE
_WRAP_LATE = BEACON_SEQ_MODULUS - SEQ_SLACK
"""Periods of silence after which the counter may have wrapped (the history restarts)."""


class _Link:
    """What is known of one neighbour: counter history, its report on us."""

    __slots__ = ("heard", "mask", "rx_s", "seq", "span", "tx", "tx_s")

    def __init__(self, seq: int, now_s: float) -> None:
        self.seq = seq
        self.rx_s = now_s
        self.mask = 1
        """Bit i set: counter ``seq - i`` heard (bit 0: the last one)."""
        self.span = 1
        """Beacon periods the mask covers (at most the window)."""
        self.heard = 1
        """Beacons heard, counted until the window has filled and it is measured (then
        ``window + 1`` for good)."""
        self.tx: int | None = None
        """Its latest figure for our beacons (0..LQ_SCALE), None if it never reported us."""
        self.tx_s = now_s


_T = TypeVar("_T")
BABEL_COST_INFINITY = 0xFFFF
"""babeld's infinite cost (a link it no longer uses)."""


@dataclass(frozen=True, slots=True)
class LinkObservation:
    """What the routing daemon or the radio says of the link to one neighbour; every
    field optional (None: that source has no figure). Checked on construction
    (``ValueError`` naming the field), so an instance is always usable.

    ``lq``, ``nlq``: olsrd's link quality (share of the neighbour's hellos received
    here) and neighbour link quality (share of ours it received), 0..1. ``etx``:
    olsrd's link cost, ``1 / (lq * nlq)`` (>= 1; inf for a broken link). ``rxcost``,
    ``txcost``, ``cost``: babeld's, 0..65535 (65535: infinite); on a ``wireless``
    interface (base cost 256) ``256 / rxcost`` is the share of hellos received and
    ``cost / 256`` the ETX. ``signal_dbm``: the radio's received signal level (nl80211
    station info, dBm).
    """

    lq: float | None = None
    nlq: float | None = None
    etx: float | None = None
    rxcost: int | None = None
    txcost: int | None = None
    cost: int | None = None
    signal_dbm: float | None = None

    def __post_init__(self) -> None:
        for name in ("lq", "nlq"):
            v = getattr(self, name)
            if v is not None and not (type(v) in (float, int) and 0.0 <= v <= 1.0):
                raise ValueError(f"{name}: expected a ratio in [0, 1], got {v!r:.30}")
        if self.etx is not None and not (type(self.etx) in (float, int) and self.etx >= 1.0):
            raise ValueError(f"etx: expected a cost >= 1 (inf: broken), got {self.etx!r:.30}")
        for name in ("rxcost", "txcost", "cost"):
            v = getattr(self, name)
            if v is not None and not (type(v) is int and 0 <= v <= BABEL_COST_INFINITY):
                raise ValueError(f"{name}: expected an int in [0, {BABEL_COST_INFINITY}], got {v!r:.30}")
        s = self.signal_dbm
        if s is not None and not (type(s) in (float, int) and -150.0 <= s <= 30.0):
            raise ValueError(f"signal_dbm: expected a level in [-150, 30] dBm, got {s!r:.30}")

    def merged(self, other: LinkObservation) -> LinkObservation:
        """This observation with ``other``'s figures where this one has none."""
        def pick(a: _T | None, b: _T | None) -> _T | None:
            return a if a is not None else b

        return LinkObservation(pick(self.lq, other.lq), pick(self.nlq, other.nlq), pick(self.etx, other.etx),
                               pick(self.rxcost, other.rxcost), pick(self.txcost, other.txcost),
                               pick(self.cost, other.cost), pick(self.signal_dbm, other.signal_dbm))

    def as_dict(self) -> dict[str, float | int | None]:
        """JSON-able fields (an infinite ETX as None)."""
        etx = self.etx if self.etx is None or math.isfinite(self.etx) else None
        return {"lq": self.lq, "nlq": self.nlq, "etx": etx, "rxcost": self.rxcost, "txcost": self.txcost,
                "cost": self.cost, "signal_dbm": self.signal_dbm}


NO_LINK_OBS: Mapping[NodeId, LinkObservation] = MappingProxyType({})
"""An empty view (no routing daemon or radio figures)."""


@dataclass(frozen=True, slots=True)
class LinkEstimate:
    """One neighbour's link at one instant (ratios 0..1, None while unmeasured)."""

    node: NodeId
    rx: float | None
    tx: float | None
    quality: float | None
    etx: float | None
    measured: bool
    """``lq_min_beacons`` of its beacons heard (before that, every figure is None)."""


class LinkQualityTable:
    """Delivery ratios of the links to the neighbours of node ``self_id``.

    Parameters
    ----------
    self_id:
        this node (its entry in a neighbour's report is the forward figure).
    beacon_period_s:
        the team's beacon period (s): the expected time between two beacons.
    window:
        beacons (periods) a ratio covers, ``min_beacons..MAX_WINDOW``.
    min_beacons:
        beacons heard before a link counts as measured.
    max_nodes:
        neighbours remembered at most.
    reports_per_beacon:
        entries of :meth:`estimates` per own beacon (at most ``MAX_LQ_REPORTS``).
    """

    def __init__(self, self_id: NodeId, beacon_period_s: float, window: int = 32, min_beacons: int = 5,
                 max_nodes: int = 256, reports_per_beacon: int = 8) -> None:
        if not (math.isfinite(beacon_period_s) and beacon_period_s > 0.0):
            raise ValueError(f"beacon_period_s must be > 0 s, got {beacon_period_s!r}")
        if not 1 <= min_beacons <= window <= MAX_WINDOW:
            raise ValueError(f"need 1 <= min_beacons ({min_beacons}) <= window ({window}) <= {MAX_WINDOW}")
        if max_nodes < 1 or not 1 <= reports_per_beacon <= MAX_LQ_REPORTS:
            raise ValueError(f"max_nodes ({max_nodes}) >= 1 and reports_per_beacon "
                             f"({reports_per_beacon}) in [1, {MAX_LQ_REPORTS}] needed")
        self.self_id = self_id
        self.beacon_period_s = beacon_period_s
        self.window = window
        self.min_beacons = min_beacons
        self.max_nodes = max_nodes
        self.reports_per_beacon = reports_per_beacon
        self._inv_period = 1.0 / beacon_period_s
        self._full = (1 << window) - 1
        self._steady = window + 1
        """``heard`` of a link whose window is full and that is measured: counting is over."""
        self._pct = [[round(k * LQ_SCALE / span) if span else 0 for k in range(span + 1)]
                     for span in range(window + 1)]
        """[span][heard]: heard / span in percent, rounded (the report's figures)."""
        self._window_s = window * beacon_period_s
        self._links: dict[NodeId, _Link] = {}
        self._turn = 0
        self.restarts = 0
        """Counters that went back or jumped (a sender restarted)."""
        self.duplicates = 0
        """Beacons with the counter of the one before (ignored)."""
        self.forgotten = 0
        """Neighbours dropped to stay within ``max_nodes``."""

    def __len__(self) -> int:
        return len(self._links)

    def __contains__(self, node: object) -> bool:
        return node in self._links

    # ------------------------------------------------------------------ input

    def on_beacon(self, b: Beacon, now_s: float) -> None:
        """Count ``b`` (checked: :func:`manetd.mission.messages.beacon_problem` is None),
        heard at ``now_s`` (s), and keep its sender's figure for this node if it has one."""
        self.on_beacons((b,), now_s)

    def on_beacons(self, beacons: Iterable[Beacon], now_s: float) -> None:
        """:meth:`on_beacon` for each of ``beacons`` in order, all heard at ``now_s`` (s):
        one call for a tick's inbox (the Brain's receive path; a node in a packed team
        hears dozens of beacons a tick)."""
        get = self._links.get
        inv_period = self._inv_period
        full = self._full
        steady = self._steady
        window = self.window
        need = self.min_beacons
        me = self.self_id
        for b in beacons:
            seq = b.seq
            e = get(b.sender)
            if e is None:
                e = self._add(b.sender, seq, now_s)
            else:
                late = (now_s - e.rx_s) * inv_period
                d = (seq - e.seq) % BEACON_SEQ_MODULUS
                if 0 < d <= late + SEQ_SLACK and late < _WRAP_LATE:  # the common case
                    e.mask = ((e.mask << d) | 1) & full
                    heard = e.heard
                    if heard < steady:  # until the window is full and the link measured
                        span = e.span + d
                        if span > window:
                            span = window
                        e.span = span
                        e.heard = steady if span == window and heard >= need else heard + 1
                elif d == 0 and late < _WRAP_LATE:
                    self.duplicates += 1
                    continue
                else:
                    self._resync(e, late)
                e.seq = seq
                e.rx_s = now_s
            ids = b.lq_ids
            if me in ids:
                e.tx = b.lq_rx[ids.index(me)]
                e.tx_s = now_s

    def _resync(self, e: _Link, late: float) -> None:
        """A counter the time since the last beacon cannot explain: after a silence long
        enough for it to wrap, start afresh; else the sender restarted, and the time
        says how many beacons were missed."""
        if late >= _WRAP_LATE:
            e.mask = e.span = e.heard = 1
            return
        self.restarts += 1
        d = max(1, round(late))
        e.mask = ((e.mask << d) | 1) & self._full
        e.span = min(self.window, e.span + d)
        e.heard = min(e.heard + 1, self._steady)

    def _add(self, sender: NodeId, seq: int, now_s: float) -> _Link:
        links = self._links
        if len(links) >= self.max_nodes:
            del links[min(links, key=lambda n: links[n].rx_s)]
            self.forgotten += 1
        e = links[sender] = _Link(seq, now_s)
        return e

    # ----------------------------------------------------------------- output

    def _rx(self, e: _Link, now_s: float) -> float:
        missed = int((now_s - e.rx_s) * self._inv_period - 1.0)
        if missed <= 0:
            return e.mask.bit_count() / e.span
        if missed >= self.window:
            return 0.0
        span = e.span + missed
        return ((e.mask << missed) & self._full).bit_count() / (span if span < self.window else self.window)

    def rx_ratio(self, node: NodeId | None, now_s: float) -> float | None:
        """Share (0..1) of ``node``'s beacons heard over the window up to ``now_s`` (s),
        or None while unmeasured (fewer than ``min_beacons`` heard, or never)."""
        e = self._links.get(node) if node is not None else None
        if e is None or e.heard < self.min_beacons:
            return None
        return self._rx(e, now_s)

    def tx_ratio(self, node: NodeId | None, now_s: float) -> float | None:
        """Share (0..1) of this node's beacons that ``node`` says it heard (its latest
        report on us); 0.0 when it has not reported us for ``window`` periods; None if it
        never reported us."""
        e = self._links.get(node) if node is not None else None
        if e is None or e.tx is None or e.heard < self.min_beacons:
            return None
        return e.tx * _INV_SCALE if now_s - e.tx_s <= self._window_s else 0.0

    def quality(self, node: NodeId | None, now_s: float) -> float | None:
        """``d_f * d_r`` (0..1): the chance a frame and its reply both get through; None
        while either direction is unmeasured. (:meth:`rx_ratio` times :meth:`tx_ratio`
        with one look-up: the Brain asks for two or three links every tick.)"""
        e = self._links.get(node) if node is not None else None
        if e is None or e.tx is None or e.heard < self.min_beacons:
            return None
        return self._rx(e, now_s) * (e.tx * _INV_SCALE if now_s - e.tx_s <= self._window_s else 0.0)

    def etx(self, node: NodeId | None, now_s: float) -> float | None:
        """``1 / (d_f * d_r)`` (expected transmissions, >= 1; inf for a dead link), None
        while unmeasured."""
        q = self.quality(node, now_s)
        if q is None:
            return None
        return 1.0 / q if q > 0.0 else math.inf

    def estimate(self, node: NodeId, now_s: float) -> LinkEstimate | None:
        """Everything known of the link to ``node`` at ``now_s`` (s), None if never heard."""
        e = self._links.get(node)
        if e is None:
            return None
        q = self.quality(node, now_s)
        return LinkEstimate(node, self.rx_ratio(node, now_s), self.tx_ratio(node, now_s), q,
                            None if q is None else (1.0 / q if q > 0.0 else math.inf),
                            e.heard >= self.min_beacons)

    def nodes(self) -> Iterator[NodeId]:
        """Neighbours remembered, in the order first heard."""
        return iter(self._links)

    def estimates(self, now_s: float) -> tuple[tuple[NodeId, ...], tuple[int, ...]]:
        """This node's report for its own beacon (``lq_ids``, ``lq_rx``): the measured
        neighbours heard within the window, each with its :meth:`rx_ratio` in percent
        (rounded); at most ``reports_per_beacon`` per call, in turns when there are more."""
        limit = now_s - self._window_s
        due = now_s - 2.0 * self.beacon_period_s  # heard since: no beacon overdue yet
        need = self.min_beacons
        pct = self._pct
        ids: list[NodeId] = []
        live: list[_Link] = []
        for node, e in self._links.items():
            if e.rx_s >= limit and e.heard >= need:
                ids.append(node)
                live.append(e)
        k = self.reports_per_beacon
        n = len(ids)
        if n > k:  # in turns: the k after those of the last report (figures only for them)
            start = self._turn % n
            end = self._turn = start + k
            ids = ids[start:end] + ids[:end - n] if end > n else ids[start:end]
            live = live[start:end] + live[:end - n] if end > n else live[start:end]
        rx: list[int] = []
        for e in live:  # heard lately: the table's figure; else the decayed ratio
            rx.append(pct[e.span][e.mask.bit_count()] if e.rx_s > due
                      else round(self._rx(e, now_s) * LQ_SCALE))
        return tuple(ids), tuple(rx)

    def snapshot(self, now_s: float) -> dict[str, dict[str, float | bool | None]]:
        """JSON-able links by neighbour (``rx``, ``tx``, ``quality``, ``etx``, ``measured``;
        an infinite ETX as None), for ``manetd status``."""
        out: dict[str, dict[str, float | bool | None]] = {}
        for node in self._links:
            est = self.estimate(node, now_s)
            assert est is not None
            etx = est.etx if est.etx is None or math.isfinite(est.etx) else None
            out[node] = {"rx": est.rx, "tx": est.tx, "quality": est.quality, "etx": etx,
                         "measured": est.measured}
        return out
