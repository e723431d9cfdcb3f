"""Messages between nodes, as frozen dataclasses (the sans-IO core's vocabulary).

Every message names its ``sender`` (the node that put it on the air; a forwarder
puts its own id). Units: m, rad, m/s, s. Times are the sender's clock (s).

Wire form is generic (see ``manetd.net.beacons_wire``): a message is encoded as its type
tag followed by its fields in declaration order. Field types are limited to
``float``, ``int``, ``bool``, ``str``, ``Role``, ``X | None``, ``tuple[X, ...]``,
``Annotated[int, IntRange(lo, hi)]`` (an int with its range) and
``Annotated[float, FixedPoint(per_unit, limit)]`` (a float sent as an integer count of
``1 / per_unit``, within ``limit``) so that the codec can
validate every field of every message from this module alone; a check across fields
of one message is a function in :data:`MESSAGE_CHECKS`, run by the codec on both
sides and by the Brain on receipt. Adding a field or a message type here is all the
codec needs.

Protocol (see README "Mission protocol"):

- ``Beacon``: periodic, to every one-hop neighbour. It carries the sender's beacon
  counter ``seq`` and its link report: for some of the neighbours it hears
  (``lq_ids``), the share of their beacons it received (``lq_rx``, percent), so that
  both ends of a link know both directions (``manetd.mission.linkquality``).
- ``PathMsg``: the agent emits one per period to its first hop towards the base;
  each receiver forwards it (new ``sender``, same ``origin``/``seq``, ``hops`` grown)
  to its own first hop towards the base. A receiver is on the path; its successor is
  the sender, its predecessor its own first hop towards the base.
- ``HelpRequest`` / ``HelpOffer`` / ``HelpAssign`` / ``HelpRelease``: an on-path robot
  whose link to predecessor or successor is stretched asks its off-path one-hop
  neighbours; those free offer (with their distance to the midpoint); the requester
  assigns exactly one, which goes to the midpoint until released or timed out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import MISSING, dataclass, fields
from typing import Annotated, Any

from manetd.mission.role import Role

NodeId = str
"""A node's name in the team roster (for example ``"base"``, ``"r1"``, ``"agent"``)."""


@dataclass(frozen=True, slots=True)
class IntRange:
    """Range of an ``int`` field or tuple item: ``lo <= value <= hi`` (both ends in)."""

    lo: int
    hi: int


@dataclass(frozen=True, slots=True)
class FixedPoint:
    """Wire form of a ``float`` field: an integer count of ``1 / per_unit`` of its unit
    (1000 for a speed in m/s: mm/s), at most ``limit`` (its unit) in magnitude."""

    per_unit: int
    limit: float


Speed = Annotated[float, FixedPoint(1000, 100.0)]
"""A speed (m/s) sent to the millimetre per second (1 to 3 bytes instead of 5)."""

BEACON_SEQ_MODULUS = 128
"""``Beacon.seq`` counts modulo this (one byte on the wire). A receiver resolves a wrap
with the time between two beacons (``manetd.mission.linkquality``)."""
LQ_SCALE = 100
"""A delivery ratio in a beacon's link report is an integer 0..LQ_SCALE (percent)."""
MAX_LQ_REPORTS = 32
"""Most entries a beacon's link report may carry (the codec's longest tuple)."""

BeaconSeq = Annotated[int, IntRange(0, BEACON_SEQ_MODULUS - 1)]
LinkPercent = Annotated[int, IntRange(0, LQ_SCALE)]


@dataclass(frozen=True, slots=True)
class Beacon:
    """Position beacon, broadcast to one-hop neighbours."""

    sender: NodeId
    time_s: float
    x_m: float
    y_m: float
    heading_rad: float
    vx_mps: Speed
    vy_mps: Speed
    role: Role
    on_path: bool
    predecessor: NodeId | None
    """First hop towards the base while on the path."""
    successor: NodeId | None
    """Node the path message came from while on the path."""
    hop_to_base: NodeId | None
    """Own first hop towards the base (routing table)."""
    hop_to_agent: NodeId | None
    """Own first hop towards the agent (routing table)."""
    seq: BeaconSeq = 0
    """The sender's beacon counter: +1 per beacon it sends, modulo
    :data:`BEACON_SEQ_MODULUS`; back to 0 when it restarts."""
    lq_ids: tuple[NodeId, ...] = ()
    """Neighbours the sender reports on (at most :data:`MAX_LQ_REPORTS`)."""
    lq_rx: tuple[LinkPercent, ...] = ()
    """Per ``lq_ids`` entry, the share of that neighbour's beacons the sender received
    lately, 0..:data:`LQ_SCALE` (percent): for the neighbour, its forward delivery."""
    route_lq: LinkPercent = LQ_SCALE
    """The weakest measured link quality (d_f * d_r, percent) on the sender's route to
    the base: its own link to its first hop and what that hop beacons, so that the
    agent learns of a stretched link anywhere on its path (``LQ_SCALE`` where nothing
    is measured, 0 without a route)."""


_FIGURES = frozenset(range(LQ_SCALE + 1))


def beacon_problem(b: Beacon) -> str | None:
    """What makes ``b``'s counter or link report unusable, or None if they are fine:
    ``seq`` not an int in [0, BEACON_SEQ_MODULUS), ``lq_ids``/``lq_rx`` of different
    lengths or longer than :data:`MAX_LQ_REPORTS`, a figure that is not an integer in
    [0, LQ_SCALE] (NaN, infinite, fractional, out of range), in ``lq_rx`` or
    ``route_lq``. Never raises."""
    seq = b.seq
    ids, rx = b.lq_ids, b.lq_rx
    try:  # the common case in one expression (on the Brain's beacon fast path)
        if (type(seq) is int and 0 <= seq < BEACON_SEQ_MODULUS and len(ids) == len(rx) <= MAX_LQ_REPORTS
                and _FIGURES.issuperset(rx) and type(b.route_lq) is int and b.route_lq in _FIGURES):
            return None
    except TypeError:  # not sequences, unhashable figures
        return "link report: lq_ids and lq_rx must be sequences, lq_rx of integers"
    if type(seq) is not int or not 0 <= seq < BEACON_SEQ_MODULUS:
        return f"seq: expected an int in [0, {BEACON_SEQ_MODULUS}), got {seq!r:.20}"
    if len(ids) != len(rx):
        return f"lq_ids has {len(ids)} entries, lq_rx {len(rx)}"
    if len(ids) > MAX_LQ_REPORTS:
        return f"link report of {len(ids)} entries, at most {MAX_LQ_REPORTS}"
    if not _FIGURES.issuperset(rx):
        return f"lq_rx: expected integers in [0, {LQ_SCALE}], got {rx!r:.60}"
    return f"route_lq: expected an integer in [0, {LQ_SCALE}], got {b.route_lq!r:.20}"


MESSAGE_CHECKS: dict[type, Callable[[Any], str | None]] = {Beacon: beacon_problem}
"""Checks across the fields of one message, by type: the problem, or None."""


@dataclass(frozen=True, slots=True)
class PathMsg:
    """The agent's path message, forwarded hop by hop towards the base."""

    sender: NodeId
    origin: NodeId
    seq: int
    time_s: float
    hops: tuple[NodeId, ...]
    """Nodes the message went through so far, agent first."""


def _fast_init(cls: type) -> None:
    """Give frozen slotted dataclass ``cls`` (built on every control tick) an
    ``__init__`` that fills the slots through their descriptors: the same fields,
    order, keywords, defaults and (absent) checks as the dataclass one, at about half
    its cost (a frozen dataclass's ``__init__`` goes through ``object.__setattr__``
    by name). Generated from the fields, as :mod:`dataclasses` generates its own, so
    a new field needs nothing here."""
    names = tuple(f.name for f in fields(cls))
    slots = cls.__dict__.get("__slots__")
    if slots != names:
        raise TypeError(f"{cls.__name__}: slots {slots} are not its fields in order")
    params, defaults = [], {}
    for f in fields(cls):
        if f.default_factory is not MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: a default factory is not supported")
        if f.default is MISSING:
            params.append(f.name)
        else:
            params.append(f"{f.name}=_d_{f.name}")
            defaults[f"_d_{f.name}"] = f.default
    outer = [f"_s_{n}" for n in names] + list(defaults)
    body = "".join(f"        _s_{n}(self, {n})\n" for n in names)
    src = (f"def _factory({', '.join(outer)}):\n"
           f"    def __init__(self, {', '.join(params)}):\n{body}"
           f"    return __init__\n")
    scope: dict[str, Any] = {}
    exec(src, {}, scope)  # source made above from the field names only
    setters = [cls.__dict__[n].__set__ for n in names]
    init = scope["_factory"](*setters, *defaults.values())
    init.__qualname__ = f"{cls.__name__}.__init__"
    init.__doc__ = cls.__dict__["__init__"].__doc__
    type.__setattr__(cls, "__init__", init)


def _fast_inits() -> None:
    """The message types built on every control tick get :func:`_fast_init`."""
    for cls in (Beacon, PathMsg):
        _fast_init(cls)


_fast_inits()


@dataclass(frozen=True, slots=True)
class HelpRequest:
    """A stretched link ``a-b`` (m apart) asks off-path neighbours to come to its midpoint."""

    sender: NodeId
    request_id: int
    a: NodeId
    b: NodeId
    x_m: float
    y_m: float
    """Midpoint of the stretched link."""
    time_s: float
    links_to_agent: int = 0
    """Place of the link on the path counted from the agent (1: the link to the agent
    itself, 2: the next one, ...); 0 if unknown. Lower is more urgent."""


@dataclass(frozen=True, slots=True)
class HelpOffer:
    """An off-path robot offers to answer ``request_id``; ``distance_m`` to the midpoint."""

    sender: NodeId
    requester: NodeId
    request_id: int
    distance_m: float


@dataclass(frozen=True, slots=True)
class HelpAssign:
    """The requester picks ``helper`` for ``request_id``; target is the link's midpoint."""

    sender: NodeId
    request_id: int
    helper: NodeId
    a: NodeId
    b: NodeId
    x_m: float
    y_m: float


@dataclass(frozen=True, slots=True)
class HelpRelease:
    """The requester no longer needs ``helper`` for ``request_id``."""

    sender: NodeId
    request_id: int
    helper: NodeId


Message = Beacon | PathMsg | HelpRequest | HelpOffer | HelpAssign | HelpRelease

MESSAGE_TYPES: dict[int, type[Message]] = {
    1: Beacon,
    2: PathMsg,
    3: HelpRequest,
    4: HelpOffer,
    5: HelpAssign,
    6: HelpRelease,
}
"""Wire type tag -> message class. Never renumber a tag."""
