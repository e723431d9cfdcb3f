"""Authenticated wire form of the mission messages (sans-IO): codec, verifier, team key.

Wire format (version 4)::

    datagram = body || mac
    body     = msgpack array [version, tag, counter, field_1, ..., field_n]
    mac      = HMAC-SHA256(team_key, body)[:16]          (128 bits kept)

- ``version`` is 4 (3 counted from the sender's wall clock in microseconds, 2 sent
  every string in full and speeds as float32, 1 had no beacon counter and link
  report); ``tag`` the message type (``manetd.mission.messages.MESSAGE_TYPES``, and
  the freshness messages of :data:`manetd.net.beacons_fresh.CONTROL_TYPES`);
  ``counter`` (uint64) is ``session << 32 | count``: a random session per sender
  start, and the milliseconds of the sender's monotonic clock since (+1 at least
  per message: it counts messages and tells when each was sent); fields
  follow the message dataclass in declaration order (``sender`` first).
- Generic over the dataclasses: each field's annotation gives its check.
  ``float`` fields whose name ends in ``_m``, ``_rad``, ``_mps`` or ``_radps`` go on
  the wire as float32 (resolution 61 um at 1 km, 0.24 urad at pi: far below what the
  robots measure); every other float (times ``*_s``: the sender's clock may read
  1e9 s) as float64; an ``Annotated[float, FixedPoint(per_unit, limit)]`` (the
  beacon's speeds: mm/s) as the integer ``round(value * per_unit)``, within
  ``limit``. Floats must be finite. ``int`` must fit int64, and the range of
  an ``Annotated[int, IntRange(lo, hi)]`` (``Beacon.seq``, each ``Beacon.lq_rx``
  figure); ``str`` at most :data:`MAX_STR_CHARS` characters; ``Role`` (any
  ``IntEnum``) by value; ``X | None``; ``tuple[X, ...]`` at most
  :data:`MAX_TUPLE_ITEMS` items. Then the message's check across its fields, if it
  has one (``manetd.mission.messages.MESSAGE_CHECKS``: a beacon's link report has as
  many figures as names); the sender runs the same checks before it signs.
- Names: a string the message already carried (a tuple item too) goes as a positive
  fixint, the index of its first appearance among the message's non-empty strings
  (``sender`` is 0; the first :data:`MAX_STRING_REFS`): a beacon names its
  predecessor and first hops, and reports on the same neighbours, once each. A
  reference to a string not yet read is a ``bad_field``.
- A Beacon is 74 to 78 bytes on the wire with short node names (``r2``, its
  predecessor and successor ``r1``/``r3``) and no link report; each new name costs
  its length + 1 byte, a repeated one 1 byte, each reported figure 1 byte. At full
  speed: 92 bytes reporting on ``r1 r3 r4 r5 r6``, 97 on ``r1 r3 r4 base agent``
  (``tests/net/test_net_beacons.py``). A :class:`~manetd.net.beacons_fresh.Challenge`
  or its reply is about 40 bytes.

Freshness (:mod:`manetd.net.beacons_fresh`): a receiver accepts a sender's messages
only in a session the sender proved live by answering a challenge, so a node is
accepted one round trip after it restarts whatever its clock reads, a restarted
receiver accepts no recording, a message more than 1 s late is refused, and a
counter beyond what the sender can have counted is refused, never adopted. Nothing
is kept across restarts and no wall clock of the sender's is trusted.

Receiver (:class:`BeaconVerifier`), in order, cheapest first. The receiver keeps
state only per authenticated sender (counter window, challenge, token buckets), and
changes it only for a message that passed every check before: a forged or malformed
datagram changes nothing, whatever source address it claims; a replayed one can at
most make the receiver challenge the sender (rate-limited).

1. size (``undersized``/``oversized``), 2. MAC (``bad_mac``), 3. msgpack decode
with limits (``malformed``), 4. version/tag/counter/field checks (``bad_version``,
``unknown_type``, ``bad_counter``, ``bad_field_count``, ``bad_field``),
5. sender known (``unknown_sender``, ``own_message``, ``address_mismatch``; a
freshness message for another node: ``not_for_us``), 6. a challenge reply: the
outstanding nonce (``stale_reply``), 7. freshness (``unknown_session``,
``too_old``, ``replayed``, ``stale``, ``too_far_ahead``: every one but ``replayed`` queues a
challenge in :attr:`BeaconVerifier.outbox`; a challenge in a session not proven
live is still answered within its own budget, ``reply_limited`` beyond), 8. per-source token
bucket on ``now_s`` (``rate_limited``), the source being the authenticated sender.

The rate limit comes after the MAC on purpose: a limit keyed by the claimed
source address before it would let anyone on the link, spoofing a neighbour's
address with garbage, use up that neighbour's budget. The MAC costs about as
much as the msgpack decode, so the unauthenticated flood a radio can carry is
cheap to reject anyway.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import hmac
import logging
import math
import os
import secrets
import struct
import time
import types
import typing
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any

import msgpack

from manetd.keys import MAC_BYTES, MIN_KEY_BYTES, KeyFileError, TruncatedHmac, load_key
from manetd.mission.messages import MESSAGE_CHECKS, MESSAGE_TYPES, FixedPoint, IntRange, Message, NodeId
from manetd.net.beacons_fresh import (
    CONTROL_TYPES,
    COUNT_HZ,
    COUNT_MAX,
    SESSION_BITS,
    Challenge,
    ChallengeReply,
    ControlMessage,
    Freshness,
    FreshnessParams,
    join_counter,
    split_counter,
)

log = logging.getLogger(__name__)

WIRE_VERSION = 4
MAX_DATAGRAM_BYTES = 512
"""Largest datagram accepted or produced (bytes)."""
MIN_DATAGRAM_BYTES = MAC_BYTES + 4
MAX_STR_CHARS = 32
MAX_TUPLE_ITEMS = 32
MAX_STRING_REFS = 128
"""Strings of one message a later string may refer to (a positive fixint, one byte)."""
REPLAY_WINDOW = 1024
"""Counts (ms of the sender's clock) accepted out of order behind the highest one seen."""
COUNTER_MAX = 2**64 - 1
INT_MIN, INT_MAX = -(2**63), 2**63 - 1
FLOAT32_SUFFIXES = ("_m", "_rad", "_mps", "_radps")
F32_MAX = 3.4028234663852886e38

REJECT_REASONS = (
    "undersized", "oversized", "bad_mac", "malformed", "bad_version", "unknown_type",
    "bad_counter", "bad_field_count", "bad_field", "unknown_sender", "own_message",
    "address_mismatch", "not_for_us", "stale_reply", "unknown_session", "replayed", "too_old",
    "stale", "too_far_ahead", "reply_limited", "rate_limited", "internal_error",
)
"""Every reason :meth:`BeaconVerifier.decode` may count in ``rejected``."""


class BeaconError(ValueError):
    """A message cannot be encoded (bad field value, too large, wrong sender)."""


TeamKeyError = KeyFileError
"""The team key file is missing, unreadable, exposed or weak. ``str()`` names the file and the fix."""


# --- schema: field checks from the message dataclasses ----------------------------------


class _RejectError(Exception):
    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail


_F32 = struct.Struct(">Bf")
_F64 = struct.Struct(">Bd")


@dataclass(frozen=True, slots=True)
class _Field:
    name: str
    encode: Callable[[Any, dict[str, int]], bytes]
    """Wire bytes of a value; the dict: strings written so far in this message -> index."""
    check: Callable[[Any, list[str]], Any]
    """Checked value of a decoded item; the list: strings read so far in this message."""


def _bad(name: str, what: str, value: Any) -> _RejectError:
    text = repr(value)
    return _RejectError("bad_field", f"{name}: expected {what}, got {text[:40]}")


def _field_for(name: str, tp: Any, pack: Callable[[Any], bytes]) -> _Field:
    """Encoder and checker of one field of annotation ``tp``."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    meta = getattr(tp, "__metadata__", ())

    if tp is float:
        f32 = name.endswith(FLOAT32_SUFFIXES)

        def enc_float(v: Any, strs: dict[str, int]) -> bytes:
            if isinstance(v, bool) or not isinstance(v, float | int) or not math.isfinite(v):
                raise BeaconError(f"{name}: expected a finite float, got {v!r}")
            if f32:
                if abs(v) > F32_MAX:
                    raise BeaconError(f"{name}: {v!r} does not fit float32")
                return _F32.pack(0xCA, v)
            return _F64.pack(0xCB, v)

        def chk_float(v: Any, strs: list[str]) -> Any:
            if type(v) is not float or not math.isfinite(v):
                raise _bad(name, "a finite float", v)
            return v

        return _Field(name, enc_float, chk_float)

    if origin is typing.Annotated and args[0] is float:
        (fixed,) = (m for m in meta if isinstance(m, FixedPoint))
        per_unit, limit = fixed.per_unit, round(fixed.limit * fixed.per_unit)
        what = f"a count of 1/{per_unit} within +-{limit}"

        def enc_fixed(v: Any, strs: dict[str, int]) -> bytes:
            if isinstance(v, bool) or not isinstance(v, float | int) or not math.isfinite(v) \
                    or abs(v) > fixed.limit:
                raise BeaconError(f"{name}: expected a finite float within +-{fixed.limit}, got {v!r}")
            return pack(round(v * per_unit))

        def chk_fixed(v: Any, strs: list[str]) -> Any:
            if type(v) is not int or not -limit <= v <= limit:
                raise _bad(name, what, v)
            return v / per_unit

        return _Field(name, enc_fixed, chk_fixed)

    if tp is bool:
        def enc_bool(v: Any, strs: dict[str, int]) -> bytes:
            if not isinstance(v, bool):
                raise BeaconError(f"{name}: expected a bool, got {v!r}")
            return b"\xc3" if v else b"\xc2"

        def chk_bool(v: Any, strs: list[str]) -> Any:
            if type(v) is not bool:
                raise _bad(name, "a bool", v)
            return v

        return _Field(name, enc_bool, chk_bool)

    if tp is int or (origin is typing.Annotated and args[0] is int):
        lo, hi, what = INT_MIN, INT_MAX, "an int64"
        for r in meta:
            if isinstance(r, IntRange):
                lo, hi, what = max(lo, r.lo), min(hi, r.hi), f"an int in [{r.lo}, {r.hi}]"

        def enc_int(v: Any, strs: dict[str, int]) -> bytes:
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise BeaconError(f"{name}: expected {what}, got {v!r}")
            return pack(v)

        def chk_int(v: Any, strs: list[str]) -> Any:
            if type(v) is not int or not lo <= v <= hi:
                raise _bad(name, what, v)
            return v

        return _Field(name, enc_int, chk_int)

    if tp is str:
        def enc_str(v: Any, strs: dict[str, int]) -> bytes:
            if not isinstance(v, str) or len(v) > MAX_STR_CHARS:
                raise BeaconError(f"{name}: expected a string of <= {MAX_STR_CHARS} chars, got {v!r}")
            ref = strs.get(v)
            if ref is not None:
                return bytes((ref,))  # a positive fixint: the string written ref-th
            if v and len(strs) < MAX_STRING_REFS:
                strs[v] = len(strs)
            return pack(v)

        def chk_str(v: Any, strs: list[str]) -> Any:
            if type(v) is int:
                if not 0 <= v < len(strs):
                    raise _bad(name, f"a string or a reference to one of the {len(strs)} before", v)
                return strs[v]
            if type(v) is not str or len(v) > MAX_STR_CHARS:
                raise _bad(name, f"a string of <= {MAX_STR_CHARS} chars", v)
            if v and len(strs) < MAX_STRING_REFS:
                strs.append(v)
            return v

        return _Field(name, enc_str, chk_str)

    if isinstance(tp, type) and issubclass(tp, enum.IntEnum):
        enum_tp: type[enum.IntEnum] = tp
        values = {int(m): m for m in enum_tp}

        def enc_enum(v: Any, strs: dict[str, int]) -> bytes:
            if not isinstance(v, enum_tp):
                raise BeaconError(f"{name}: expected a {enum_tp.__name__}, got {v!r}")
            return pack(int(v))

        def chk_enum(v: Any, strs: list[str]) -> Any:
            if type(v) is not int or v not in values:
                raise _bad(name, f"a {enum_tp.__name__} value", v)
            return values[v]

        return _Field(name, enc_enum, chk_enum)

    if origin in (typing.Union, types.UnionType) and len(args) == 2 and type(None) in args:
        inner = _field_for(name, next(a for a in args if a is not type(None)), pack)

        def enc_opt(v: Any, strs: dict[str, int]) -> bytes:
            return b"\xc0" if v is None else inner.encode(v, strs)

        def chk_opt(v: Any, strs: list[str]) -> Any:
            return None if v is None else inner.check(v, strs)

        return _Field(name, enc_opt, chk_opt)

    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        item = _field_for(f"{name}[]", args[0], pack)

        def enc_tuple(v: Any, strs: dict[str, int]) -> bytes:
            if not isinstance(v, tuple) or len(v) > MAX_TUPLE_ITEMS:
                raise BeaconError(f"{name}: expected a tuple of <= {MAX_TUPLE_ITEMS} items, got {v!r}")
            head = bytes([0x90 | len(v)]) if len(v) < 16 else b"\xdc" + struct.pack(">H", len(v))
            return head + b"".join([item.encode(x, strs) for x in v])

        def chk_tuple(v: Any, strs: list[str]) -> Any:
            if type(v) is not tuple or len(v) > MAX_TUPLE_ITEMS:
                raise _bad(name, f"a list of <= {MAX_TUPLE_ITEMS} items", v)
            return tuple([item.check(x, strs) for x in v])

        return _Field(name, enc_tuple, chk_tuple)

    raise TypeError(f"message field {name!r}: type {tp!r} has no wire form "
                    "(allowed: float, int, Annotated[int, IntRange], Annotated[float, FixedPoint], "
                    "bool, str, IntEnum, X | None, tuple[X, ...])")


@dataclass(frozen=True, slots=True)
class _MessageSpec:
    tag: int
    cls: type[Any]
    """A mission message (``Message``) or a freshness message (``ControlMessage``)."""
    fields: tuple[_Field, ...]
    problem: Callable[[Any], str | None] | None
    """Check across the fields (``MESSAGE_CHECKS``), or None."""


def _build_schema(message_types: Mapping[int, type[Any]]) -> dict[int, _MessageSpec]:
    pack = msgpack.Packer(use_bin_type=True).pack
    out: dict[int, _MessageSpec] = {}
    for tag, cls in message_types.items():
        hints = typing.get_type_hints(cls, include_extras=True)
        flds = fields(cls)
        if any(not f.init or f.kw_only for f in flds):
            raise TypeError(f"{cls.__name__}: every field must be a positional __init__ argument")
        names = [f.name for f in flds]
        if not names or names[0] != "sender":
            raise TypeError(f"{cls.__name__}: the first field must be 'sender'")
        out[tag] = _MessageSpec(tag, cls, tuple(_field_for(n, hints[n], pack) for n in names),
                                MESSAGE_CHECKS.get(cls))
    return out


# --- sender side ---------------------------------------------------------------------------


def new_session() -> int:
    """A random 32-bit session for a sender that starts (``secrets``: the OS's randomness)."""
    return secrets.randbits(SESSION_BITS)


def new_nonce() -> int:
    """A random challenge nonce in [0, 2^63)."""
    return secrets.randbits(63)


class BeaconCodec:
    """Sender side: message -> signed datagram.

    Parameters
    ----------
    team_key:
        shared secret (>= 16 bytes), see :func:`load_team_key`.
    sender:
        this node's id; every encoded message must name it as ``sender``.
    session:
        this process's session (32 bits; default: :func:`new_session`). Counts are
        the milliseconds of ``clock`` (s, monotonic; default ``time.monotonic``) since
        the session began, +1 at least per message; after
        :data:`~manetd.net.beacons_fresh.COUNT_MAX` the codec draws a new session
        from ``sessions``.
    message_types:
        tag -> message dataclass (default ``MESSAGE_TYPES``); the freshness messages
        (:data:`~manetd.net.beacons_fresh.CONTROL_TYPES`) are always added.
    """

    def __init__(self, team_key: bytes, sender: NodeId, *, session: int | None = None,
                 message_types: Mapping[int, type[Message]] = MESSAGE_TYPES,
                 max_datagram_bytes: int = MAX_DATAGRAM_BYTES,
                 sessions: Callable[[], int] = new_session,
                 clock: Callable[[], float] = time.monotonic) -> None:
        _check_key(team_key)
        if session is None:
            session = sessions()
        if not 0 <= session < 2**SESSION_BITS:
            raise ValueError(f"session {session} outside [0, 2^{SESSION_BITS})")
        self._mac = TruncatedHmac(bytes(team_key))
        self.sender = sender
        self.session = session
        self.count = 0
        """Count of the last message encoded in :attr:`session`."""
        self._sessions = sessions
        self._clock = clock
        self._start_s = clock()
        self._max = max_datagram_bytes
        self._specs = {spec.cls: spec for spec in _build_schema(_with_control(message_types)).values()}
        self._pack = msgpack.Packer(use_bin_type=True).pack

    @property
    def counter(self) -> int:
        """Wire counter of the last message encoded."""
        return join_counter(self.session, self.count)

    def encode(self, msg: Message | ControlMessage) -> bytes:
        """Signed datagram of ``msg``; raises :class:`BeaconError` on a field that has no wire form."""
        spec = self._specs.get(type(msg))
        if spec is None:
            raise BeaconError(f"{type(msg).__name__} is not a registered message type")
        if msg.sender != self.sender:
            raise BeaconError(f"message sender {msg.sender!r} is not this node ({self.sender!r})")
        if spec.problem is not None:
            problem = spec.problem(msg)
            if problem is not None:
                raise BeaconError(f"{type(msg).__name__}: {problem}")
        n = 3 + len(spec.fields)
        head = bytes([0x90 | n]) if n < 16 else b"\xdc" + struct.pack(">H", n)
        pack = self._pack
        strs: dict[str, int] = {}
        parts = [f.encode(getattr(msg, f.name), strs) for f in spec.fields]
        count = max(self.count + 1, 1 + int((self._clock() - self._start_s) * COUNT_HZ))
        if count > COUNT_MAX:  # 49 days: receivers challenge the new session once
            self.session, self.count, self._start_s = self._sessions(), 0, self._clock()
            count = 1
        body = b"".join([head, pack(WIRE_VERSION), pack(spec.tag), pack(join_counter(self.session, count)),
                         *parts])
        if len(body) + MAC_BYTES > self._max:
            raise BeaconError(f"{type(msg).__name__} is {len(body) + MAC_BYTES} bytes on the wire, "
                              f"more than {self._max}")
        self.count = count
        return body + self._mac.mac(body)


def sign_body(team_key: bytes, body: bytes) -> bytes:
    """``body`` followed by its MAC: a datagram with any content (tests of the verifier)."""
    return body + hmac.digest(team_key, body, "sha256")[:MAC_BYTES]


def _with_control(message_types: Mapping[int, type[Message]]) -> dict[int, type[Any]]:
    clash = set(message_types) & set(CONTROL_TYPES)
    if clash:
        raise TypeError(f"message tags {sorted(clash)} are the freshness messages' (CONTROL_TYPES)")
    return {**message_types, **CONTROL_TYPES}


# --- receiver side -------------------------------------------------------------------------


@dataclass(slots=True)
class _Bucket:
    tokens: float
    last_s: float


OUTBOX_MAX = 64
"""Freshness messages kept for the transport to send (the oldest dropped beyond)."""


class BeaconVerifier:
    """Receiver side: datagram -> message, or None with the reason counted.

    Parameters
    ----------
    team_key:
        shared secret (same as the senders').
    senders:
        node ids accepted as ``sender`` (the team roster).
    self_id:
        this node's id: its own messages (looped back) are rejected, and it signs
        the challenges it sends.
    source_addresses:
        if given, address -> node id: a message must come from an address of its sender.
    window:
        replay window (counts, ms of the sender's clock, behind the highest seen accepted once).
    rate_hz, burst:
        per-sender token bucket: sustained messages/s and bucket depth.
    freshness:
        limits of the counter check and the challenges (:class:`FreshnessParams`;
        ``window`` overrides its window).
    nonces:
        source of challenge nonces (default :func:`new_nonce`).

    Freshness messages to send (challenges, answers) wait in :attr:`outbox` as
    (destination node, message) for the transport, which signs them with this
    node's :class:`BeaconCodec` and sends them to the node's roster address.
    """

    def __init__(self, team_key: bytes, senders: Iterable[NodeId], *, self_id: NodeId,
                 source_addresses: Mapping[str, NodeId] | None = None, window: int = REPLAY_WINDOW,
                 rate_hz: float = 50.0, burst: float = 50.0,
                 message_types: Mapping[int, type[Message]] = MESSAGE_TYPES,
                 max_datagram_bytes: int = MAX_DATAGRAM_BYTES,
                 freshness: FreshnessParams | None = None,
                 nonces: Callable[[], int] = new_nonce) -> None:
        _check_key(team_key)
        params = dataclasses.replace(freshness or FreshnessParams(), window=window)
        self._mac = TruncatedHmac(bytes(team_key))
        self._senders = frozenset(senders)
        self._self_id = self_id
        self._addresses = None if source_addresses is None else {
            _host(a): n for a, n in source_addresses.items()}
        self._rate_hz = rate_hz
        self._burst = burst
        self.max_datagram_bytes = max_datagram_bytes
        self._specs = _build_schema(_with_control(message_types))
        self._max_fields = max(len(s.fields) for s in self._specs.values()) + 3
        self.fresh = Freshness(nonces, params)
        self._buckets: dict[str, _Bucket] = {}
        self.outbox: collections.deque[tuple[NodeId, ControlMessage]] = collections.deque(maxlen=OUTBOX_MAX)
        self.accepted = 0
        self.rejected: Counter[str] = Counter()
        """Rejections by reason (see :data:`REJECT_REASONS`)."""
        self.freshness: Counter[str] = Counter()
        """The challenge exchange: ``challenges`` sent, ``answers`` sent, ``synced`` (a
        sender proved live)."""

    def reject(self, reason: str, source: tuple[Any, ...] | None = None, detail: str = "") -> None:
        """Count (and log at debug) a rejected datagram; also used by the transport."""
        self.rejected[reason] += 1
        if log.isEnabledFor(logging.DEBUG):
            log.debug("datagram from %s rejected: %s%s", source, reason, f" ({detail})" if detail else "")

    def last_counter(self, sender: NodeId) -> int | None:
        """Wire counter of the highest message accepted from ``sender`` in its session, or None."""
        held = self.fresh.session_of(sender)
        return None if held is None else join_counter(*held)

    def take_outbox(self) -> list[tuple[NodeId, ControlMessage]]:
        """The freshness messages queued since the last call, oldest first."""
        out = list(self.outbox)
        self.outbox.clear()
        return out

    def decode(self, datagram: bytes, source: tuple[Any, ...], now_s: float) -> Message | None:
        """The mission message in ``datagram`` from ``source`` (host, port[, ...]) at ``now_s``
        (s, receiver clock), or None: rejected (the reason counted) or a freshness
        message (handled here). Never raises."""
        try:
            return self._decode(datagram, source, now_s)
        except _RejectError as rej:
            self.reject(rej.reason, source, rej.detail)
        except Exception as exc:  # a bug, not bad input: keep receiving, but say so
            log.exception("beacon decode failed on a datagram from %s", source)
            self.reject("internal_error", source, str(exc))
        return None

    def _decode(self, datagram: bytes, source: tuple[Any, ...], now_s: float) -> Message | None:
        if not isinstance(datagram, bytes | bytearray | memoryview):
            raise _RejectError("malformed", f"not bytes: {type(datagram).__name__}")
        n = len(datagram)
        if n < MIN_DATAGRAM_BYTES:
            raise _RejectError("undersized", f"{n} bytes")
        if n > self.max_datagram_bytes:
            raise _RejectError("oversized", f"{n} bytes")
        host = _host(source[0]) if source else ""
        data = bytes(datagram)
        body, mac = data[:-MAC_BYTES], data[-MAC_BYTES:]
        if not hmac.compare_digest(self._mac.mac(body), mac):
            raise _RejectError("bad_mac", "")
        try:
            items = msgpack.unpackb(body, use_list=False, raw=False, strict_map_key=True,
                                    max_str_len=4 * MAX_STR_CHARS, max_bin_len=0, max_ext_len=0,
                                    max_map_len=0, max_array_len=max(self._max_fields, MAX_TUPLE_ITEMS))
        except Exception as exc:  # msgpack raises several types (ValueError, StackError, ...)
            raise _RejectError("malformed", f"{type(exc).__name__}: {exc}") from None
        if type(items) is not tuple or len(items) < 3:
            raise _RejectError("malformed", "not an array of >= 3 items")
        version, tag, counter = items[0], items[1], items[2]
        if type(version) is not int or version != WIRE_VERSION:
            raise _RejectError("bad_version", repr(version)[:20])
        spec = self._specs.get(tag) if type(tag) is int else None
        if spec is None:
            raise _RejectError("unknown_type", repr(tag)[:20])
        if type(counter) is not int or not 0 < counter <= COUNTER_MAX or not counter & COUNT_MAX:
            raise _RejectError("bad_counter", repr(counter)[:30])
        values = items[3:]
        if len(values) != len(spec.fields):
            raise _RejectError("bad_field_count", f"{spec.cls.__name__}: {len(values)} != {len(spec.fields)}")
        strs: list[str] = []
        checked = [f.check(v, strs) for f, v in zip(spec.fields, values, strict=True)]
        msg = spec.cls(*checked)  # fields in declaration order
        if spec.problem is not None:
            problem = spec.problem(msg)
            if problem is not None:
                raise _RejectError("bad_field", f"{spec.cls.__name__}: {problem}")
        sender = checked[0]
        if sender not in self._senders:
            raise _RejectError("unknown_sender", sender)
        if sender == self._self_id:
            raise _RejectError("own_message", sender)
        if self._addresses is not None and self._addresses.get(host) != sender:
            raise _RejectError("address_mismatch", f"{sender} from {host}")
        if spec.tag in CONTROL_TYPES:
            self._control(msg, counter, now_s)
            return None
        stale = self.fresh.check(sender, counter, now_s)
        if stale is not None:
            self._refused(sender, stale, now_s)
        if not self._take_token(sender, now_s):
            raise _RejectError("rate_limited", f"{sender} from {host}")
        self.fresh.commit(sender, counter, now_s)
        self.accepted += 1
        out: Message = msg
        return out

    def _refused(self, sender: NodeId, stale: tuple[str, str], now_s: float) -> typing.NoReturn:
        """Raise the refusal; a sender that may be live and out of step is challenged."""
        reason, detail = stale
        if reason != "replayed":
            self._challenge(sender, now_s)
        raise _RejectError(reason, detail)

    def _challenge(self, sender: NodeId, now_s: float) -> None:
        nonce = self.fresh.challenge(sender, now_s)
        if nonce is not None:
            self.outbox.append((sender, Challenge(self._self_id, sender, nonce)))
            self.freshness["challenges"] += 1

    def _control(self, msg: Any, counter: int, now_s: float) -> None:
        """A :class:`Challenge` or a :class:`ChallengeReply` (signed, from a roster member)."""
        sender = msg.sender
        if msg.to != self._self_id:
            raise _RejectError("not_for_us", f"{type(msg).__name__} from {sender} for {msg.to}")
        if isinstance(msg, ChallengeReply):
            stale = self.fresh.sync(sender, counter, msg.nonce, now_s)
            if stale is not None:
                raise _RejectError(*stale)
            self.freshness["synced"] += 1
            log.debug("%s proved live (session %08x)", sender, split_counter(counter)[0])
            return
        stale = self.fresh.check(sender, counter, now_s)
        if stale is None:
            if not self._take_token(sender, now_s):
                raise _RejectError("rate_limited", f"challenge from {sender}")
            self.fresh.commit(sender, counter, now_s)
        elif stale[0] == "unknown_session":  # it restarted, or we did: answer within budget, ask it
            self._challenge(sender, now_s)
            if not self.fresh.may_answer(sender, now_s):
                raise _RejectError("reply_limited", f"{stale[0]} challenge from {sender}")
        else:  # a recording (or its clock ran off: then our challenge sets us in step again)
            self._refused(sender, stale, now_s)
        self.outbox.append((sender, ChallengeReply(self._self_id, sender, msg.nonce)))
        self.freshness["answers"] += 1

    def _take_token(self, sender: NodeId, now_s: float) -> bool:
        b = self._buckets.get(sender)  # one per roster member: bounded
        if b is None:
            b = self._buckets[sender] = _Bucket(self._burst, now_s)
        else:
            b.tokens = min(self._burst, b.tokens + max(0.0, now_s - b.last_s) * self._rate_hz)
            b.last_s = max(b.last_s, now_s)
        if b.tokens < 1.0:
            return False
        b.tokens -= 1.0
        return True


def _host(addr: Any) -> str:
    """Host part of a socket address: zone (``%wlan0``) dropped, IPv4-mapped IPv6 unmapped."""
    text = str(addr).split("%", 1)[0]
    if text.startswith("::ffff:") and "." in text:
        return text[7:]
    return text


# --- team key --------------------------------------------------------------------------------


def _check_key(key: bytes) -> None:
    if not isinstance(key, bytes | bytearray) or len(key) < MIN_KEY_BYTES:
        raise TeamKeyError(f"team key must be at least {MIN_KEY_BYTES} bytes")


def load_team_key(path: str | os.PathLike[str]) -> bytes:
    """The team key in ``path`` under the key-file rule (:func:`manetd.keys.load_key`):
    :class:`TeamKeyError` naming the file and the fix when it is missing, unreadable,
    a symbolic link, open to other users or weak."""
    return load_key(path, "team key")
