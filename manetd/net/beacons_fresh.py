"""Freshness of authenticated messages (sans-IO): session counters that tell time, and
a challenge for a sender not yet proven live, after babeld's HMAC (RFC 8967).

A MAC says *who* sent a datagram, not *when*: a recording replays with a valid MAC.
Freshness here needs no wall clock, no clocks in step and no state kept across
restarts:

- **Counter** (one uint64 on the wire): ``session << 32 | count``. A sender draws a
  random 32-bit ``session`` at every start; ``count`` is the milliseconds of its
  monotonic clock since then, +1 at least per message (:data:`COUNT_HZ`): it counts
  messages and tells when each was sent. After 2^32 - 1 (49 days) it draws a new
  session.
- **Window** per sender: the session it is known to be in, the highest count
  accepted and which of the :attr:`FreshnessParams.window` counts behind it were
  seen, and the offset from the sender's clock (count / :data:`COUNT_HZ`) to the
  receiver's: the least seen (receive time - send time), allowed to grow by
  ``drift`` (clocks run apart). A count already seen is ``replayed``; one behind the
  window ``too_old``; one sent more than ``max_age_s`` ago by that reckoning
  ``stale`` (a recording replayed later, also of a message the receiver never got:
  the air dropped it, someone else heard it); one more than ``max_ahead_s`` ahead
  (a counter at 2^32 - 1) ``too_far_ahead``: refused, never adopted. A session the
  receiver is not in (a sender or a receiver that restarted, or a recording of an
  earlier session) is ``unknown_session``.
- **Challenge**: every refusal but ``replayed`` makes the receiver ask the sender,
  at its roster address, for proof that it is live: a :class:`Challenge` with a
  random 63-bit nonce (at most one per ``challenge_interval_s`` per sender, the same
  nonce until answered or ``challenge_ttl_s`` old). The sender answers with a
  :class:`ChallengeReply` carrying the nonce, signed as every message, under its
  current counter. A reply with the outstanding nonce puts the receiver into the
  sender's current session at that count (everything counted before it is old) and
  sets the clock offset from it; any other reply is ``stale_reply``. A challenge is
  answered when it is fresh itself, or, in a session not proven live, at most
  ``reply_rate_hz`` a second per requester (two nodes that both restarted prove
  themselves to each other at once); a recorded one from a node in step is refused
  as any recording is, so it never uses up the answers to a genuine one.

What that gives: a restarted node, whatever its clock reads (1970 after a boot
without RTC), is accepted by every neighbour one round trip after its first
message reaches it; a restarted receiver accepts nothing recorded, since nothing
recorded can answer a nonce drawn after the recording; a message held back more
than ``max_age_s`` is refused; and no single datagram can lock a sender out: a
counter far ahead is refused, and any refusal of a live sender's message ends in a
challenge it answers, which also resets the offset (a sender whose clock drifted
further than ``drift`` allows). Times ``now_s`` are the receiver's clock (s); nonces
come from the caller's source, so the state machine is deterministic under test.
The senders' message times (``time_s`` fields) play no part: they are their wall
clocks, and may read 1970.

State is kept per roster member only (the caller checks the sender first).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated

from manetd.mission.messages import IntRange, NodeId

SESSION_BITS = 32
COUNT_MAX = 2**SESSION_BITS - 1
"""Highest count of a session (the low 32 bits of the counter)."""
COUNT_HZ = 1000.0
"""Counts per second of the sender's clock (a count is a millisecond)."""
NONCE_MAX = 2**63 - 1
Nonce = Annotated[int, IntRange(0, NONCE_MAX)]


def join_counter(session: int, count: int) -> int:
    """The wire counter of message ``count`` (1..:data:`COUNT_MAX`) in ``session`` (32 bits)."""
    return session << SESSION_BITS | count


def split_counter(counter: int) -> tuple[int, int]:
    """(session, count) of a wire counter."""
    return counter >> SESSION_BITS, counter & COUNT_MAX


@dataclass(frozen=True, slots=True)
class Challenge:
    """``sender`` asks ``to`` to prove it is live: answer with ``nonce``."""

    sender: NodeId
    to: NodeId
    nonce: Nonce


@dataclass(frozen=True, slots=True)
class ChallengeReply:
    """``sender``'s answer to ``to``'s challenge ``nonce``; its counter is the sender's now."""

    sender: NodeId
    to: NodeId
    nonce: Nonce


ControlMessage = Challenge | ChallengeReply
CONTROL_TYPES: dict[int, type[ControlMessage]] = {126: Challenge, 127: ChallengeReply}
"""Wire tags of the freshness messages (beside the mission's ``MESSAGE_TYPES``)."""


@dataclass(frozen=True, slots=True)
class FreshnessParams:
    """Limits of :class:`Freshness` (counts, s, Hz)."""

    window: int = 1024
    """Counts (ms) behind the highest accepted that may still arrive (reordering)."""
    max_age_s: float = 1.0
    """Oldest a message may be on arrival (s: its delay beyond the least seen)."""
    max_ahead_s: float = 1.0
    """Furthest ahead of the sender's clock as the receiver keeps it a count may be (s;
    a sender that sends more than :data:`COUNT_HZ` messages a second counts ahead)."""
    drift: float = 1e-4
    """How fast (s/s) the clock offset may grow between two least delays (100 ppm)."""
    challenge_interval_s: float = 0.2
    challenge_ttl_s: float = 2.0
    reply_rate_hz: float = 5.0
    reply_burst: float = 5.0

    def __post_init__(self) -> None:
        if not 1 <= self.window <= 4096:
            raise ValueError(f"window {self.window} outside [1, 4096]")
        for name in ("max_age_s", "max_ahead_s", "drift"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} {v} must be finite and >= 0")
        if not 0 < self.challenge_interval_s <= self.challenge_ttl_s:
            raise ValueError("need 0 < challenge_interval_s <= challenge_ttl_s")


@dataclass(slots=True)
class _Peer:
    session: int | None = None
    high: int = 0
    mask: int = 0  # bit i set: count (high - i) seen
    offset_s: float = 0.0
    """Least (receive time - send time) seen, at ``offset_at_s`` (receiver clock)."""
    offset_at_s: float = 0.0
    nonce: int | None = None
    nonce_s: float = -math.inf
    challenged_s: float = -math.inf
    reply_tokens: float = 0.0
    reply_s: float = -math.inf


class Freshness:
    """Per-sender counter windows and challenges (see the module docstring).

    :meth:`check` never changes anything; :meth:`commit` records an accepted
    message; :meth:`challenge`, :meth:`sync` and :meth:`may_answer` run the
    challenge exchange. ``nonces`` draws a nonce in [0, :data:`NONCE_MAX`].
    """

    def __init__(self, nonces: Callable[[], int], params: FreshnessParams | None = None) -> None:
        self.params = p = params or FreshnessParams()
        self._nonces = nonces
        self._mask = (1 << p.window) - 1
        self._peers: dict[NodeId, _Peer] = {}

    def _peer(self, sender: NodeId) -> _Peer:
        peer = self._peers.get(sender)
        if peer is None:
            peer = self._peers[sender] = _Peer(reply_tokens=self.params.reply_burst)
        return peer

    def session_of(self, sender: NodeId) -> tuple[int, int] | None:
        """(session, highest count accepted) the receiver holds for ``sender``, or None."""
        peer = self._peers.get(sender)
        if peer is None or peer.session is None:
            return None
        return peer.session, peer.high

    def _offset(self, peer: _Peer, now_s: float) -> float:
        return peer.offset_s + self.params.drift * max(0.0, now_s - peer.offset_at_s)

    def check(self, sender: NodeId, counter: int, now_s: float) -> tuple[str, str] | None:
        """(reason, detail) why ``counter`` is not fresh from ``sender`` at ``now_s``, or None."""
        peer = self._peers.get(sender)
        session, count = split_counter(counter)
        if peer is None or peer.session != session:
            return "unknown_session", f"{sender}: session {session:08x} not proven live"
        p = self.params
        if count <= peer.high:
            back = peer.high - count
            if back >= p.window:
                return "too_old", f"{sender}: count {count} < {peer.high - p.window + 1}"
            if (peer.mask >> back) & 1:
                return "replayed", f"{sender}: count {count}"
        late_s = now_s - count / COUNT_HZ - self._offset(peer, now_s)
        if late_s > p.max_age_s:
            return "stale", f"{sender}: count {count} sent {late_s:.2f} s before it could arrive"
        if -late_s > p.max_ahead_s:
            return "too_far_ahead", f"{sender}: count {count} is {-late_s:.1f} s ahead of its clock"
        return None

    def commit(self, sender: NodeId, counter: int, now_s: float) -> None:
        """Record ``counter`` (passed by :meth:`check`) as accepted at ``now_s``."""
        peer = self._peer(sender)
        _, count = split_counter(counter)
        if count > peer.high:
            shift = count - peer.high
            peer.mask = ((peer.mask << shift) | 1) & self._mask if shift < self.params.window else 1
            peer.high = count
        else:
            peer.mask |= 1 << (peer.high - count)
        delay = now_s - count / COUNT_HZ
        if delay < self._offset(peer, now_s):
            peer.offset_s, peer.offset_at_s = delay, now_s

    def challenge(self, sender: NodeId, now_s: float) -> int | None:
        """The nonce to send ``sender`` in a :class:`Challenge` now, or None (one went out
        less than ``challenge_interval_s`` ago)."""
        p = self.params
        peer = self._peer(sender)
        if now_s - peer.challenged_s < p.challenge_interval_s:
            return None
        peer.challenged_s = now_s
        if peer.nonce is None or now_s - peer.nonce_s > p.challenge_ttl_s:
            peer.nonce = self._nonces()
            peer.nonce_s = now_s
        return peer.nonce

    def sync(self, sender: NodeId, counter: int, nonce: int, now_s: float) -> tuple[str, str] | None:
        """Take a :class:`ChallengeReply` of ``sender`` carrying ``nonce`` under ``counter``:
        None when it answered the outstanding challenge (the receiver is now in the
        sender's session), else (reason, detail)."""
        peer = self._peers.get(sender)
        if (peer is None or peer.nonce is None or nonce != peer.nonce
                or now_s - peer.nonce_s > self.params.challenge_ttl_s):
            return "stale_reply", f"{sender}: nonce {nonce} is not outstanding"
        session, count = split_counter(counter)
        back = peer.high - count
        if peer.session == session and 0 <= back < self.params.window:
            # messages sent after the reply arrived first: keep them, the rest is old
            peer.mask |= self._mask & ~((1 << back) - 1)
        else:
            peer.session, peer.high, peer.mask = session, count, self._mask
        peer.offset_s, peer.offset_at_s = now_s - count / COUNT_HZ, now_s
        peer.nonce = None
        peer.challenged_s = -math.inf
        return None

    def may_answer(self, sender: NodeId, now_s: float) -> bool:
        """Whether a challenge from ``sender`` that is not fresh may be answered now
        (token bucket: ``reply_rate_hz``, ``reply_burst``); takes the token."""
        p = self.params
        peer = self._peer(sender)
        peer.reply_tokens = min(p.reply_burst,
                                peer.reply_tokens + max(0.0, now_s - peer.reply_s) * p.reply_rate_hz)
        peer.reply_s = max(peer.reply_s, now_s)
        if peer.reply_tokens < 1.0:
            return False
        peer.reply_tokens -= 1.0
        return True
