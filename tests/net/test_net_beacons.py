"""Beacon codec and verifier: round trips, replay window, forgeries, restarts, challenges,
rate limit, key file."""

from __future__ import annotations

import dataclasses
import logging
import math
import struct
import time
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.keys import MAC_BYTES
from manetd.mission.messages import (
    BEACON_SEQ_MODULUS,
    MESSAGE_TYPES,
    Beacon,
    FixedPoint,
    IntRange,
    Message,
    PathMsg,
)
from manetd.mission.role import Role
from manetd.net.beacons import BeaconCodec, TeamKeyError, load_team_key, sign_body
from manetd.net.beacons_fresh import COUNT_MAX, Challenge, ChallengeReply, FreshnessParams, join_counter
from manetd.net.beacons_verify import REJECT_REASONS, BeaconVerifier
from manetd.net.beacons_wire import (
    FLOAT32_SUFFIXES,
    MAX_STR_CHARS,
    MAX_TUPLE_ITEMS,
    WIRE_VERSION,
    BeaconError,
)

from . import proving

KEY = bytes(range(32))
TEAM = ["base", "r1", "r2", "r3", "agent"]
SRC = ("10.0.0.2", 7070)
S0 = 0x5EED1234  # a sender's session


def STILL() -> float:  # noqa: N802 - a clock, named as a constant
    """A sender's clock that stands still: its counts go 1, 2, 3 (one per message)."""
    return 0.0


class Clock:
    """A sender's clock the test moves (s), to send at the times the receiver receives."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t
ME = "base"  # the receiving node


def verifier(senders: list[str] = TEAM, **kw: Any) -> BeaconVerifier:
    return BeaconVerifier(KEY, senders, self_id=kw.pop("self_id", ME), **kw)


def prove(v: BeaconVerifier, codec: BeaconCodec, now: float = 0.0, src: tuple[Any, ...] = SRC) -> None:
    proving.prove(v, codec, now, src)


def beacon(sender: str = "r1", x: float = 1.5, t: float = 1765000000.25) -> Beacon:
    return Beacon(sender, t, x, -2.25, 0.5, 0.1, -0.05, Role.ON_PATH, True, "base", "agent", "base", "r2")


def f32(v: float) -> float:
    return float(struct.unpack(">f", struct.pack(">f", v))[0])


def on_wire(msg: Message) -> Message:
    """``msg`` as the receiver sees it: float32 fields rounded, fixed-point ones to their step."""
    hints = typing.get_type_hints(type(msg), include_extras=True)
    changes: dict[str, float] = {}
    for f in dataclasses.fields(msg):
        v = getattr(msg, f.name)
        fixed = [m for m in getattr(hints[f.name], "__metadata__", ()) if isinstance(m, FixedPoint)]
        if fixed:
            changes[f.name] = round(v * fixed[0].per_unit) / fixed[0].per_unit
        elif f.name.endswith(FLOAT32_SUFFIXES) and isinstance(v, float):
            changes[f.name] = f32(v)
    out: Message = dataclasses.replace(typing.cast(Any, msg), **changes)
    return out


# --- round trips of every message type, generated from the dataclass annotations -------------

_name = st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=MAX_STR_CHARS)


def _strategy(name: str, tp: Any) -> st.SearchStrategy[Any]:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        (r,) = tp.__metadata__
        if isinstance(r, FixedPoint):
            return st.floats(-r.limit, r.limit)
        assert isinstance(r, IntRange)
        return st.integers(r.lo, r.hi)
    if tp is float:
        limit = 1e30 if name.endswith(FLOAT32_SUFFIXES) else 1e300
        return st.floats(-limit, limit, allow_nan=False, allow_infinity=False)
    if tp is int:
        return st.integers(-(2**63), 2**63 - 1)
    if tp is bool:
        return st.booleans()
    if tp is str:
        return _name
    if tp is Role:
        return st.sampled_from(Role)
    if origin is tuple:
        return st.lists(_strategy(name, args[0]), max_size=6).map(tuple)
    if type(None) in args:
        return st.one_of(st.none(), _strategy(name, next(a for a in args if a is not type(None))))
    raise AssertionError(f"no strategy for {tp}")


def _message(cls: type[Message]) -> st.SearchStrategy[Message]:
    hints = typing.get_type_hints(cls, include_extras=True)
    kw = {f.name: _strategy(f.name, hints[f.name]) for f in dataclasses.fields(cls)}
    kw["sender"] = st.just("r1")
    built = st.builds(cls, **kw)
    if cls is Beacon:  # a link report has as many figures as names
        built = built.map(lambda b: dataclasses.replace(
            b, lq_rx=(b.lq_rx * len(b.lq_ids))[:len(b.lq_ids)] if b.lq_rx else (50,) * len(b.lq_ids)))
    return built


@settings(max_examples=400, deadline=None)
@given(st.one_of([_message(cls) for cls in MESSAGE_TYPES.values()]))
def test_every_message_type_round_trips(msg: Message) -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier()
    prove(v, codec)
    data = codec.encode(msg)
    out = v.decode(data, SRC, 0.0)
    assert out == on_wire(msg), v.rejected
    assert type(out) is type(msg)
    assert v.accepted == 1 and not v.rejected


def test_beacon_is_compact_and_keeps_time_in_float64() -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    msg = beacon()
    v = verifier()
    prove(v, codec)
    data = codec.encode(msg)
    assert len(data) <= 100
    body = msgpack.unpackb(data[:-MAC_BYTES])
    assert body[:3] == [WIRE_VERSION, 1, join_counter(S0, 3)]  # after the proof's beacon and reply
    out = v.decode(data, SRC, 0.0)
    assert isinstance(out, Beacon)
    assert out.time_s == msg.time_s  # 1.7e9 s to the microsecond: float64
    assert out.x_m == f32(1.5) and abs(out.heading_rad - 0.5) < 1e-7


@pytest.mark.parametrize(("sender", "names", "report"), [
    ("r2", ("r1", "r3", "r1", "r3"), ("r1", "r3", "r4", "r5", "r6")),       # on the path
    ("r2", ("r1", "r3", "r1", "r3"), ("r1", "r3", "r4", "base", "agent")),  # the whole corridor team
    ("agent", ("r4", None, "r4", None), ("r1", "r2", "r3", "r4", "base")),
    ("r4", (None, None, "base", "agent"), ("r1", "r2", "r3", "base", "agent")),  # off the path
])
def test_a_beacon_reporting_on_five_neighbours_stays_under_100_bytes(
        sender: str, names: tuple[str | None, ...], report: tuple[str, ...]) -> None:
    """MAC and counter (a 32-bit session, a count of 5 digits) included, at full speed
    both ways, every figure two digits or more."""
    codec = BeaconCodec(KEY, sender, session=2**32 - 1, clock=STILL)
    codec.count = 99_999
    msg = Beacon(sender, 1765000123.456789, -123.456, 78.9, -3.1, -0.2, -0.2, Role.ON_PATH, True,
                 *names, BEACON_SEQ_MODULUS - 1, report, (100, 99, 10, 55, 73))
    data = codec.encode(msg)
    assert len(data) <= 100, len(data)
    v = verifier([*TEAM, "r4", "r5", "r6"], self_id="r6" if sender != "r6" else "r5")
    prove(v, codec)
    assert v.decode(codec.encode(msg), SRC, 0.0) == on_wire(msg)


def test_repeated_names_go_as_references_and_a_reference_must_point_back() -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier()
    prove(v, codec)
    path = PathMsg("r1", "agent", 5, 0.0, ("agent", "r3", "r1"))
    body = msgpack.unpackb(codec.encode(path)[:-MAC_BYTES])
    assert body[3:] == ["r1", "agent", 5, 0.0, [1, "r3", 0]]  # strings: r1 (0), agent (1), r3 (2)
    assert v.decode(sign_body(KEY, msgpack.packb([*body[:7], [1, "r3", 2]])), SRC, 0.0) == PathMsg(
        "r1", "agent", 5, 0.0, ("agent", "r3", "r3"))
    for bad in ([3], [-1], [0, 1, 2, 3], [128], [1.0]):  # no 4th string; negative; float
        assert v.decode(sign_body(KEY, msgpack.packb([*body[:7], bad])), SRC, 0.0) is None
    assert v.rejected == {"bad_field": 5}
    assert v.decode(sign_body(KEY, msgpack.packb([*body[:3], 0, *body[4:]])), SRC, 0.0) is None
    assert v.rejected["bad_field"] == 6  # the sender itself cannot refer to anything


def test_encode_rejects_values_without_a_wire_form() -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    for bad in [dataclasses.replace(beacon(), x_m=math.nan), dataclasses.replace(beacon(), time_s=math.inf),
                dataclasses.replace(beacon(), x_m=1e39),
                dataclasses.replace(beacon(), role=typing.cast(Role, 4)),
                dataclasses.replace(beacon(), predecessor="x" * (MAX_STR_CHARS + 1)),
                PathMsg("r1", "agent", 2**63, 0.0, ()),
                PathMsg("r1", "agent", 1, 0.0, tuple(["n"] * (MAX_TUPLE_ITEMS + 1))),
                PathMsg("r1", "agent", 1, 0.0,  # > 512 bytes: 32 different 30-character names
                        tuple(f"{i:02d}" + "n" * 28 for i in range(MAX_TUPLE_ITEMS))),
                beacon(sender="r2")]:
        with pytest.raises(BeaconError):
            codec.encode(bad)  # type: ignore[arg-type]
    assert codec.count == 0  # nothing refused used up a count
    with pytest.raises(TeamKeyError):
        BeaconCodec(b"short", "r1")


def test_schema_is_generic_over_the_message_dataclasses() -> None:
    @dataclass(frozen=True)
    class Extra:
        sender: str
        speed_mps: float
        stamp_s: float
        n: int
        flag: bool
        role: Role
        note: str | None
        names: tuple[str, ...]

    types: dict[int, type[Any]] = {**MESSAGE_TYPES, 99: Extra}
    codec = BeaconCodec(KEY, "r1", session=S0, message_types=types, clock=STILL)
    v = verifier(message_types=types)
    prove(v, codec)
    msg: Any = Extra("r1", 0.1, 12345678.000001, -7, True, Role.HELPER, None, ("a", "b"))
    decoded: Any = v.decode(codec.encode(msg), SRC, 0.0)
    assert decoded == dataclasses.replace(msg, speed_mps=f32(0.1))

    @dataclass(frozen=True)
    class Unsupported:
        sender: str
        table: dict[str, int]

    with pytest.raises(TypeError, match="table"):
        BeaconCodec(KEY, "r1", message_types={1: Unsupported})  # type: ignore[dict-item]
    with pytest.raises(TypeError, match="freshness"):
        BeaconCodec(KEY, "r1", message_types={**MESSAGE_TYPES, 127: Extra})


# --- replay window, forgeries, restarts, challenges -------------------------------------------


def test_replays_rejected_reordered_fresh_accepted_once() -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier(window=64)
    prove(v, codec)
    data = [codec.encode(beacon(x=float(i))) for i in range(100)]
    order = [0, 5, 3, 4, 1, 2, 99, 40, 36, 98]
    for i in order:
        assert v.decode(data[i], SRC, 0.0) is not None, (i, v.rejected)
    for i in order:
        assert v.decode(data[i], SRC, 0.0) is None
    # 99, 40, 36, 98 are replays; 0..5 fell out of the 64-wide window behind 99
    assert v.rejected == {"replayed": 4, "too_old": 6}
    assert v.decode(data[35], SRC, 0.0) is None and v.rejected["too_old"] == 7  # 99 - 35 == 64
    assert v.decode(data[36 + 1], SRC, 0.0) is not None
    assert v.accepted == len(order) + 1 and v.last_counter("r1") == codec.counter


def test_a_message_held_back_more_than_max_age_is_stale() -> None:
    """The count tells when a message was sent: one that arrives more than ``max_age_s``
    later than the quickest do (held back, or recorded by someone else when the receiver
    never got it, and sent later) is refused, even one ahead of everything accepted."""
    clock = Clock(10.0)
    codec = BeaconCodec(KEY, "r1", session=S0, clock=clock)
    v = verifier()
    prove(v, codec, now=10.0)
    held = [codec.encode(beacon(x=float(i))) for i in range(3)]  # sent at 10.0, not delivered
    clock.t = 10.5
    assert v.decode(codec.encode(beacon(x=9.0)), SRC, 10.5) is not None
    assert v.decode(held[0], SRC, 10.9) is not None  # 0.9 s late: reordered, taken
    assert v.decode(held[1], SRC, 11.2) is None and v.rejected == {"stale": 1}
    clock.t = 12.0
    recorded = codec.encode(beacon())  # the newest count, heard by someone else only
    assert v.decode(recorded, SRC, 13.5) is None and v.rejected == {"stale": 2}
    clock.t = 13.6
    assert v.decode(codec.encode(beacon()), SRC, 13.6) is not None  # the sender itself: fine


def test_bad_mac_never_changes_sender_state() -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier()
    prove(v, codec)
    assert v.decode(codec.encode(beacon()), SRC, 0.0) is not None
    held = v.last_counter("r1")
    # a forger without the key: far-future counter, valid structure, wrong key
    forger = BeaconCodec(b"x" * 32, "r1", session=S0, clock=STILL)
    forger.count = COUNT_MAX - 5
    forged = forger.encode(beacon(x=99.0))
    flipped = bytearray(codec.encode(beacon(x=5.0)))
    flipped[-1] ^= 1
    for d in [forged, bytes(flipped), forged[:-MAC_BYTES] + b"\0" * MAC_BYTES]:
        assert v.decode(d, SRC, 0.0) is None
    assert v.rejected == {"bad_mac": 3} and not v.outbox  # not even a challenge
    assert v.last_counter("r1") == held
    # the genuine sender is not locked out
    assert v.decode(codec.encode(beacon(x=6.0)), SRC, 0.0) == on_wire(beacon(x=6.0))


def test_a_restarted_sender_is_challenged_once_and_accepted_and_its_old_messages_never() -> None:
    first = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier()
    prove(v, first)
    old = [first.encode(beacon(x=float(i))) for i in range(3)]
    assert all(v.decode(d, SRC, 0.0) is not None for d in old)
    restarted = BeaconCodec(KEY, "r1", session=S0 + 1, clock=STILL)
    assert v.decode(restarted.encode(beacon(x=7.0)), SRC, 1.0) is None
    assert v.rejected == {"unknown_session": 1}
    (dest, ch), = v.take_outbox()
    assert dest == "r1" and ch == Challenge(ME, "r1", ch.nonce)
    # the old process's messages are refused; challenges are paced (one per interval, same nonce)
    for d in old:
        assert v.decode(d, SRC, 1.05) is None
    assert v.decode(restarted.encode(beacon(x=7.0)), SRC, 1.1) is None
    assert v.rejected == {"unknown_session": 2, "replayed": 3} and not v.outbox
    assert v.decode(restarted.encode(beacon(x=7.0)), SRC, 1.25) is None
    assert v.take_outbox() == [("r1", ch)]
    # a reply with another nonce, or for another node, proves nothing
    for bad, reason in [(ChallengeReply("r1", ME, ch.nonce ^ 1), "stale_reply"),
                        (ChallengeReply("r1", "r2", ch.nonce), "not_for_us")]:
        assert v.decode(restarted.encode(bad), SRC, 1.3) is None and v.rejected[reason] == 1
    reply = restarted.encode(ChallengeReply("r1", ME, ch.nonce))
    assert v.decode(reply, SRC, 1.3) is None and v.freshness["synced"] == 2  # proof, then this
    assert v.decode(restarted.encode(beacon(x=8.0)), SRC, 1.35) == on_wire(beacon(x=8.0))
    # the nonce was used up: the reply replayed proves nothing; nor do the old messages now
    assert v.decode(reply, SRC, 1.4) is None and v.rejected["stale_reply"] == 2
    assert all(v.decode(d, SRC, 1.4) is None for d in old)
    assert v.accepted == 4


def test_a_restarted_receiver_accepts_no_recording_even_one_made_just_now() -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    recorded = [codec.encode(beacon(x=float(i))) for i in range(50)]
    v = verifier()  # it knows nothing of r1: every session is one to prove
    assert all(v.decode(d, SRC, 0.01 * i) is None for i, d in enumerate(recorded))
    assert v.rejected == {"unknown_session": 50}
    challenges = v.take_outbox()  # at 0.0, 0.2 and 0.4 s, the same nonce
    assert len(challenges) == 3 and len({c.nonce for _, c in challenges}) == 1
    # the live sender answers: everything it sent before the answer is old
    (_, ch) = challenges[-1]
    assert v.decode(codec.encode(ChallengeReply("r1", ME, ch.nonce)), SRC, 0.6) is None
    assert all(v.decode(d, SRC, 0.7) is None for d in recorded)
    assert v.rejected == {"unknown_session": 50, "replayed": 50}
    assert v.decode(codec.encode(beacon(x=9.0)), SRC, 0.7) is not None and v.accepted == 1


def test_a_counter_far_ahead_is_refused_not_adopted() -> None:
    clock = Clock(10.0)
    codec = BeaconCodec(KEY, "r1", session=S0, clock=clock)
    p = FreshnessParams()
    v = verifier()
    prove(v, codec, now=10.0)
    held = v.last_counter("r1")
    body = list(msgpack.unpackb(codec.encode(beacon())[:-MAC_BYTES]))

    def at(sender_s: float) -> bytes:
        """A signed beacon whose count says it was sent at ``sender_s`` (sender clock)."""
        count = int(sender_s * 1000) if sender_s < COUNT_MAX / 1000 else COUNT_MAX
        return sign_body(KEY, msgpack.packb([*body[:2], join_counter(S0, count), *body[3:]]))

    for sender_s, now in [(COUNT_MAX, 10.0), (10.0 + p.max_ahead_s + 0.1, 10.0), (12.5, 11.0)]:
        assert v.decode(at(sender_s - 10.0), SRC, now) is None
    assert v.rejected == {"too_far_ahead": 3} and v.last_counter("r1") == held
    assert len(v.take_outbox()) == 2  # the sender is asked again (paced: 0.2 s apart)
    # a sender silent for a while has counted that much more: after 10 s, 10 000 counts on
    clock.t = 20.0
    assert v.decode(codec.encode(beacon()), SRC, 20.0) is not None


def test_a_bad_counter_within_the_skew_cannot_lock_the_sender_out() -> None:
    """A member's counter 0.9 s ahead of the sender's own is taken, and the sender's own
    messages still are: they are within the window (1024 counts, 1 s) behind it."""
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier()
    prove(v, codec)
    body = list(msgpack.unpackb(codec.encode(beacon())[:-MAC_BYTES]))
    ahead = sign_body(KEY, msgpack.packb([*body[:2], join_counter(S0, codec.count + 900), *body[3:]]))
    assert v.decode(ahead, SRC, 0.05) is not None
    for x in (3.0, 4.0, 5.0):
        assert v.decode(codec.encode(beacon(x=x)), SRC, 0.1) == on_wire(beacon(x=x)), v.rejected
    assert not v.rejected


def test_a_reply_overtaken_by_later_messages_keeps_them() -> None:
    clock = Clock()
    codec = BeaconCodec(KEY, "r1", session=S0, clock=clock)
    v = verifier()
    prove(v, codec)
    recorded = codec.encode(beacon())
    clock.t = 2.0
    assert v.decode(codec.encode(beacon()), SRC, 2.0) is not None
    assert v.decode(recorded, SRC, 2.0) is None and v.rejected == {"too_old": 1}  # 2000 counts back
    (_, ch), = v.take_outbox()  # the sender may be out of step: it is asked
    reply = codec.encode(ChallengeReply("r1", ME, ch.nonce))
    later = [codec.encode(beacon(x=float(i))) for i in range(2)]
    assert all(v.decode(d, SRC, 2.01) is not None for d in later)  # they overtake the reply
    assert v.decode(reply, SRC, 2.02) is None and v.freshness["synced"] == 2
    assert all(v.decode(d, SRC, 2.03) is None for d in later) and v.rejected["replayed"] == 2
    assert v.decode(codec.encode(beacon()), SRC, 2.04) is not None


def test_challenges_are_answered_fresh_or_within_their_own_budget() -> None:
    """r1 answers base's challenges: at once when it is in step with base, else at most
    ``reply_burst`` then ``reply_rate_hz``; replays of an old challenge never use up the
    answers to a genuine one."""
    base = BeaconCodec(KEY, ME, session=S0, clock=STILL)
    r1 = verifier(self_id="r1")
    p = FreshnessParams()
    src = ("10.0.0.1", 7070)
    old = base.encode(Challenge(ME, "r1", 42))
    # r1 restarted and knows nothing of base: it answers within budget, and asks base in turn
    assert r1.decode(old, src, 0.0) is None
    out = r1.take_outbox()
    assert [type(m) for _, m in out] == [Challenge, ChallengeReply] and {d for d, _ in out} == {ME}
    assert out[1][1] == ChallengeReply("r1", ME, 42)
    n1 = out[0][1].nonce
    for _ in range(10):
        r1.decode(old, src, 0.0)
    answers = [m for _, m in r1.take_outbox() if isinstance(m, ChallengeReply)]
    assert len(answers) == p.reply_burst - 1 and r1.rejected == {"reply_limited": 10 - len(answers)}
    # base proves itself; from then on only base's fresh challenges are answered
    assert r1.decode(base.encode(ChallengeReply(ME, "r1", n1)), src, 0.0) is None
    for i in range(100):
        r1.decode(old, src, 0.001 * i)
    assert not r1.take_outbox() and r1.rejected["replayed"] == 100
    held = base.encode(Challenge(ME, "r1", 44))  # heard by someone, sent on 5 s later
    assert r1.decode(base.encode(Challenge(ME, "r1", 43)), src, 0.1) is None
    assert r1.take_outbox() == [(ME, ChallengeReply("r1", ME, 43))]
    assert r1.decode(held, src, 5.1) is None and r1.rejected["stale"] == 1
    assert r1.take_outbox() == [(ME, Challenge("r1", ME, r1.fresh._peers[ME].nonce or 0))]  # not answered
    assert r1.freshness == {"answers": p.reply_burst + 1, "challenges": 2, "synced": 1}
    assert r1.accepted == 0  # freshness messages never reach the Brain


def test_the_codec_reads_no_clock_and_draws_a_session_per_start(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_clock() -> float:
        raise AssertionError("the codec read the wall clock")

    monkeypatch.setattr(time, "time", no_clock)
    a, b = BeaconCodec(KEY, "r1"), BeaconCodec(KEY, "r1")
    assert a.session != b.session and a.count == b.count == 0
    sessions = iter([7, 8])
    c = BeaconCodec(KEY, "r1", sessions=lambda: next(sessions))
    c.count = COUNT_MAX - 1
    assert msgpack.unpackb(c.encode(beacon())[:-MAC_BYTES])[2] == join_counter(7, COUNT_MAX)
    assert msgpack.unpackb(c.encode(beacon())[:-MAC_BYTES])[2] == join_counter(8, 1)  # a new session


def test_per_sender_rate_limit_token_bucket() -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier(rate_hz=10.0, burst=5.0)
    r2 = BeaconCodec(KEY, "r2", session=S0 + 1, clock=STILL)
    prove(v, codec, now=100.0)
    prove(v, r2, now=100.0, src=("10.0.0.3", 7070))
    results = [v.decode(codec.encode(beacon()), SRC, 100.0) is not None for _ in range(8)]
    assert results == [True] * 5 + [False] * 3 and v.rejected["rate_limited"] == 3
    # another sender has its own bucket; the first refills at 10/s
    assert v.decode(r2.encode(beacon("r2")), ("10.0.0.3", 7070), 100.0) is not None
    assert v.decode(codec.encode(beacon()), SRC, 100.05) is None
    # 0.15 s later 2 tokens are back; the address does not matter: the source is the sender
    later = [v.decode(codec.encode(beacon()), (host, 7070), 100.2) is not None
             for host in ("10.0.0.2", "10.0.0.77", "fd00::5")]
    assert later == [True, True, False]


def test_spoofed_floods_do_not_use_up_a_neighbours_budget() -> None:
    """Garbage, forgeries and replays claiming r1's address change nothing for r1."""
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier(rate_hz=1.0, burst=2.0)
    prove(v, codec)
    first = codec.encode(beacon())
    assert v.decode(first, SRC, 0.0) is not None
    forger = BeaconCodec(b"f" * 32, "r1", session=S0, clock=STILL)
    forger.count = 10**9
    for _ in range(1000):
        assert v.decode(b"\xff" * 60, SRC, 0.0) is None
        assert v.decode(forger.encode(beacon()), SRC, 0.0) is None
        assert v.decode(first, SRC, 0.0) is None  # replay
    assert v.rejected == {"bad_mac": 2000, "replayed": 1000} and not v.outbox
    assert v.decode(codec.encode(beacon()), SRC, 0.0) is not None  # the second token is still there
    assert v.decode(codec.encode(beacon()), SRC, 0.0) is None and v.rejected["rate_limited"] == 1
    # a rate-limited message was not remembered: the window only holds what was accepted
    assert v.last_counter("r1") == codec.counter - 1


def test_sender_checks() -> None:
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    v = verifier(["base", "r2"], self_id="r2")
    assert v.decode(codec.encode(beacon()), SRC, 0.0) is None
    assert v.rejected == {"unknown_sender": 1}
    own = BeaconCodec(KEY, "r2", session=S0, clock=STILL)
    assert v.decode(own.encode(beacon(sender="r2")), SRC, 0.0) is None and v.rejected["own_message"] == 1
    pinned = verifier(source_addresses={"10.0.0.2": "r1", "fd00::3": "r2"})
    assert pinned.decode(codec.encode(beacon()), ("10.0.0.3", 7070), 0.0) is None
    assert pinned.rejected == {"address_mismatch": 1} and not pinned.outbox
    prove(pinned, codec, src=("::ffff:10.0.0.2", 7070, 0, 0))
    assert pinned.decode(codec.encode(beacon()), ("::ffff:10.0.0.2", 7070, 0, 0), 0.0) is not None
    r2 = BeaconCodec(KEY, "r2", session=S0, clock=STILL)
    prove(pinned, r2, src=("fd00::3%wlan0", 7070, 0, 3))
    assert pinned.decode(r2.encode(beacon(sender="r2")), ("fd00::3%wlan0", 7070, 0, 3), 0.0) is not None


def test_rejections_are_logged_at_debug_with_their_reason(caplog: pytest.LogCaptureFixture) -> None:
    v = verifier()
    with caplog.at_level(logging.DEBUG, logger="manetd.net.beacons_verify"):
        v.decode(b"\x00" * 40, SRC, 0.0)
        v.decode(b"\x00" * 4, SRC, 0.0)
    assert "bad_mac" in caplog.text and "undersized" in caplog.text and "10.0.0.2" in caplog.text
    assert set(v.rejected) <= set(REJECT_REASONS)


def test_signed_but_malformed_bodies_are_rejected_by_reason() -> None:
    v = verifier()
    codec = BeaconCodec(KEY, "r1", session=S0, clock=STILL)
    good = list(msgpack.unpackb(codec.encode(beacon())[:-MAC_BYTES]))
    W = WIRE_VERSION
    cases = {
        "malformed": [b"\x91" * 300 + b"\xc0", b"\xc1", b"\x93\x01\x01", msgpack.packb({"a": 1}),
                      msgpack.packb([1, 1])],
        "bad_version": [msgpack.packb([3, *good[1:]]), msgpack.packb([True, *good[1:]])],
        "unknown_type": [msgpack.packb([W, 77, *good[2:]]), msgpack.packb([W, "1", *good[2:]])],
        "bad_counter": [msgpack.packb([W, 1, -1, *good[3:]]), msgpack.packb([W, 1, 0, *good[3:]]),
                        msgpack.packb([W, 1, 1.5, *good[3:]]),
                        msgpack.packb([W, 1, join_counter(S0, 0), *good[3:]])],  # count 0
        "bad_field_count": [msgpack.packb([*good, 1]), msgpack.packb(good[:-1]),
                            msgpack.packb([W, 126, *good[2:]])],  # a beacon's fields as a challenge
        "bad_field": [msgpack.packb([*good[:4], float("nan"), *good[5:]]),
                      msgpack.packb([*good[:5], float("inf"), *good[6:]]),
                      msgpack.packb([*good[:5], 3, *good[6:]]),            # int for a float
                      msgpack.packb([*good[:10], 42, *good[11:]]),         # bad Role value
                      msgpack.packb([*good[:11], 1, *good[12:]]),          # int for a bool
                      msgpack.packb([*good[:12], "x" * 33, *good[13:]]),   # long name
                      msgpack.packb([*good[:12], b"bytes", *good[13:]]),
                      msgpack.packb([*good[:12], [1], *good[13:]]),
                      msgpack.packb([W, 126, good[2], "r1", ME, -1]),      # negative nonce
                      msgpack.packb([W, 127, good[2], "r1", ME, 2**63])],  # beyond 63 bits
    }
    for reason, bodies in cases.items():
        for body in bodies:
            assert v.decode(sign_body(KEY, body), SRC, 0.0) is None, (reason, body)
            assert v.rejected[reason] >= 1, (reason, body, v.rejected)
    assert sum(v.rejected.values()) == sum(len(b) for b in cases.values())
    assert v.last_counter("r1") is None and not v.outbox  # none of them touched the sender's state


# --- team key file ---------------------------------------------------------------------------


def test_load_team_key(tmp_path: Path) -> None:
    """The forms and the short or malformed ones (the rule itself: ``test_net_keyfile.py``)."""
    p = tmp_path / "team.key"
    with pytest.raises(TeamKeyError, match=r"not found.*manetd keygen"):
        load_team_key(p)
    for content, problem in [("zz not hex\n", "11 bytes, at least 16"), ("abc" * 11, "odd number"),
                             ("00" * 15, "hex team key is 15 bytes, at least 16"), ("", "0 bytes")]:
        p.write_text(content)
        p.chmod(0o600)
        with pytest.raises(TeamKeyError, match=problem):
            load_team_key(p)
    raw = bytes(range(200, 232)) + b"\n"  # head -c 32 /dev/urandom: raw bytes, used as they are
    p.write_bytes(raw)
    assert load_team_key(p) == raw
    with pytest.raises(TeamKeyError, match="not a regular file"):
        load_team_key(tmp_path)
    p.write_text(KEY.hex() + "\n")
    assert load_team_key(p) == KEY


@pytest.mark.parametrize("key_len", [16, 32, 64, 65, 200])
def test_truncated_hmac_is_hmac_sha256(key_len: int) -> None:
    import hmac

    from manetd.keys import TruncatedHmac

    key = bytes((i * 7 + 3) % 256 for i in range(key_len))
    mac = TruncatedHmac(key)
    for data in [b"", b"a", bytes(range(256)) * 3]:
        assert mac.mac(data) == hmac.digest(key, data, "sha256")[:MAC_BYTES]
        assert mac.mac(data) == mac.mac(data)  # the precomputed states are not consumed
