"""Receiver side of the authenticated wire form (sans-IO): datagram -> mission
message, or None with the reason counted (wire format: :mod:`manetd.net.beacons_wire`).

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
import hmac
import logging
import typing
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import msgpack

from manetd.keys import MAC_BYTES, TruncatedHmac
from manetd.mission.messages import MESSAGE_TYPES, Message, NodeId
from manetd.net.beacons import _check_key, new_nonce
from manetd.net.beacons_fresh import (
    CONTROL_TYPES,
    COUNT_MAX,
    Challenge,
    ChallengeReply,
    ControlMessage,
    Freshness,
    FreshnessParams,
    join_counter,
    split_counter,
)
from manetd.net.beacons_wire import (
    MAX_DATAGRAM_BYTES,
    MAX_STR_CHARS,
    MAX_TUPLE_ITEMS,
    WIRE_VERSION,
    _build_schema,
    _RejectError,
    _with_control,
)

log = logging.getLogger(__name__)

MIN_DATAGRAM_BYTES = MAC_BYTES + 4
COUNTER_MAX = 2**64 - 1
REPLAY_WINDOW = 1024
"""Counts (ms of the sender's clock) accepted out of order behind the highest one seen."""

REJECT_REASONS = (
    "undersized", "oversized", "bad_mac", "malformed", "bad_version", "unknown_type",
    "bad_counter", "bad_field_count", "bad_field", "unknown_sender", "own_message",
    "address_mismatch", "not_for_us", "stale_reply", "unknown_session", "replayed", "too_old",
    "stale", "too_far_ahead", "reply_limited", "rate_limited", "internal_error",
)
"""Every reason :meth:`BeaconVerifier.decode` may count in ``rejected``."""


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
