"""10^5 hostile datagrams interleaved with genuine beacons: no crash, every genuine beacon accepted,
every rejection counted under the reason the test expects."""

from __future__ import annotations

import dataclasses
import random
import struct
import typing
from collections import Counter
from typing import Any

import msgpack

from manetd.keys import MAC_BYTES
from manetd.mission.messages import BEACON_SEQ_MODULUS, LQ_SCALE, Beacon, PathMsg
from manetd.mission.role import Role
from manetd.net.beacons import BeaconCodec, sign_body
from manetd.net.beacons_fresh import join_counter
from manetd.net.beacons_verify import BeaconVerifier
from manetd.net.beacons_wire import MAX_DATAGRAM_BYTES, WIRE_VERSION

from .proving import prove

KEY = bytes(range(100, 132))
SENDERS = {"base": "10.0.0.1", "r1": "10.0.0.2", "r2": "10.0.0.3", "r3": "10.0.0.4", "agent": "10.0.0.9"}
HOSTILE_SOURCES = [f"10.0.7.{i}" for i in range(1, 21)] + list(SENDERS.values())
N_HOSTILE = 100_000
WINDOW = 1024  # counts: ms of the senders' clock
BURST = 200.0


def f32(v: float) -> float:
    return float(struct.unpack(">f", struct.pack(">f", v))[0])


def genuine_beacon(sender: str, rnd: random.Random, t: float) -> Beacon:
    return Beacon(sender, t, rnd.uniform(-50, 50), rnd.uniform(-50, 50), rnd.uniform(-3.14, 3.14),
                  rnd.uniform(-0.2, 0.2), rnd.uniform(-0.2, 0.2), rnd.choice(list(Role)), rnd.random() < 0.5,
                  rnd.choice([None, "base", "r1"]), rnd.choice([None, "agent", "r3"]), "base", "agent")


def received(b: Beacon) -> Beacon:
    return dataclasses.replace(b, x_m=f32(b.x_m), y_m=f32(b.y_m), heading_rad=f32(b.heading_rad),
                               vx_mps=round(b.vx_mps * 1000) / 1000, vy_mps=round(b.vy_mps * 1000) / 1000)


def signed_hostile_bodies() -> list[tuple[bytes, str]]:
    """Bodies signed with the team key (a buggy or compromised member) and the reason each gets."""
    template = BeaconCodec(KEY, "r1", session=1).encode(
        genuine_beacon("r1", random.Random(0), 1.0))[:-MAC_BYTES]
    good = list(msgpack.unpackb(template))
    hints = typing.get_type_hints(Beacon, include_extras=True)
    names = [f.name for f in dataclasses.fields(Beacon)]
    out: list[tuple[bytes, str]] = []
    for depth in (2, 10, 100, 400):
        out.append((b"\x91" * depth + b"\xc0", "malformed"))                # deep nesting
    out.append((b"\xdc\xff\xff" + b"\xc0" * 50, "malformed"))               # array longer than allowed
    out.append((msgpack.packb({"v": 1, "tag": 1}), "malformed"))
    out.append((template[: len(template) // 2], "malformed"))               # truncated, then signed
    out.append((template + b"\xc0", "malformed"))                           # trailing data
    out.append((b"\xc1" + template, "malformed"))                           # reserved byte
    out.append((msgpack.packb(7), "malformed"))
    out.append((msgpack.packb([1, 1]), "malformed"))
    for version in (0, WIRE_VERSION - 1, WIRE_VERSION + 1, 255, -1, str(WIRE_VERSION), 2.0, None, True):
        out.append((msgpack.packb([version, *good[1:]]), "bad_version"))
    for tag in (0, 7, 99, -3, "beacon", None, 1.0):
        out.append((msgpack.packb([WIRE_VERSION, tag, *good[2:]]), "unknown_type"))
    for counter in (0, -5, 1.5, "9", None, [1], join_counter(7, 0)):
        out.append((msgpack.packb([WIRE_VERSION, 1, counter, *good[3:]]), "bad_counter"))
    out.append((msgpack.packb([*good, "extra"]), "bad_field_count"))
    out.append((msgpack.packb(good[:-2]), "bad_field_count"))
    out.append((msgpack.packb([WIRE_VERSION, 2, *good[2:]]), "bad_field_count"))  # Beacon fields, PathMsg tag
    for i, name in enumerate(names):
        tp = hints[name]
        if tp is float:
            wrong: list[Any] = [float("nan"), float("inf"), float("-inf"), "1.0", None, True, 1, [1.0]]
        elif tp is bool:
            wrong = [0, 1, "true", None, 0.0]
        elif tp is Role:
            wrong = [99, -1, "ON_PATH", True, 4.0, None]
        elif tp is str:
            wrong = [1, -1, None, b"r1", "x" * 40, ["r1"]]  # 1: a reference to no string before
        elif name in ("vx_mps", "vy_mps"):  # mm/s on the wire
            wrong = [0.5, float("nan"), 10**9, -(10**9), "1", None, True, [1]]
        elif name == "seq":
            wrong = [-1, BEACON_SEQ_MODULUS, 2**63 - 1, 1.5, "1", None, True]
        elif name == "lq_ids":  # the template reports nobody: any name is a report without figures
            wrong = [["r2"], 1, "r2", [1], ["z" * 33], None]
        elif name == "lq_rx":  # nor figures without names, or beyond 0..LQ_SCALE, or not ints
            wrong = [[50], [LQ_SCALE + 1], [-1], [0.5], [float("nan")], [float("inf")], 50, ["50"],
                     [True], None]
        else:  # str | None
            wrong = [127, -1, 1.5, b"r1", "y" * 33, False]  # 127: a reference to no string before
        for value in wrong:
            fields = list(good)
            fields[3 + i] = value
            # binary values are refused by the msgpack decoder itself (max_bin_len=0)
            out.append((msgpack.packb(fields, use_bin_type=True),
                        "malformed" if isinstance(value, bytes) else "bad_field"))
    stranger = list(good)
    stranger[3] = "mallory"
    out.append((msgpack.packb(stranger), "unknown_sender"))
    path = BeaconCodec(KEY, "r1", session=1).encode(PathMsg("r1", "agent", 1, 0.0, ("agent",)))
    hops = list(msgpack.unpackb(path[:-MAC_BYTES]))
    out.append((msgpack.packb([*hops[:-1], ["a"] * 40]), "malformed"))  # beyond max_array_len
    out.append((msgpack.packb([*hops[:-1], [1, 2]]), "bad_field"))
    out.append((msgpack.packb([*hops[:-1], "agent"]), "bad_field"))
    return out


def test_hostile_datagrams_interleaved_with_genuine_beacons() -> None:
    rnd = random.Random(20261213)
    verifier = BeaconVerifier(KEY, [*SENDERS, "r9"], self_id="r8", window=WINDOW, rate_hz=5000.0,
                              burst=BURST)
    clock = [1000.0]  # the senders send at the times the receiver receives

    def sender_clock() -> float:
        return clock[0]

    codecs = {s: BeaconCodec(KEY, s, session=rnd.randrange(2**32), clock=sender_clock) for s in SENDERS}
    forger = BeaconCodec(bytes(32), "r1", session=2**32 - 1)
    forger.count = 2**32 - 2**20
    now = 1000.0
    signed = signed_hostile_bodies()
    spoiled = [codecs[s].encode(genuine_beacon(s, rnd, now)) for s in SENDERS for _ in range(100)]
    forged = [forger.encode(genuine_beacon("r1", rnd, now)) for _ in range(100)]
    expected: Counter[str] = Counter()
    pending: dict[str, list[tuple[bytes, Beacon]]] = {s: [] for s in SENDERS}
    accepted: dict[str, list[tuple[int, bytes]]] = {s: [] for s in SENDERS}
    high: dict[str, int] = {}
    genuine_sent = genuine_ok = hostile = 0
    flooder = BeaconCodec(KEY, "r9", session=1, clock=sender_clock)
    flood_ok = 0
    for s, codec in [*codecs.items(), ("r9", flooder)]:
        prove(verifier, codec, now, (SENDERS.get(s, "10.0.0.99"), 7070))

    def hostile_datagram() -> tuple[bytes, str]:
        kind = rnd.randrange(10)
        if kind == 0:
            return rnd.randbytes(rnd.randrange(MAX_DATAGRAM_BYTES + 1, 1500)), "oversized"
        if kind == 1:
            return rnd.randbytes(rnd.randrange(0, MAC_BYTES + 4)), "undersized"
        if kind == 2:  # a genuine beacon cut short, or with one bit flipped
            d = bytearray(rnd.choice(spoiled))
            if rnd.random() < 0.5:
                return bytes(d[: rnd.randrange(MAC_BYTES + 4, len(d))]), "bad_mac"
            d[rnd.randrange(len(d))] ^= 1 << rnd.randrange(8)
            return bytes(d), "bad_mac"
        if kind == 3:
            return rnd.randbytes(rnd.randrange(MAC_BYTES + 4, MAX_DATAGRAM_BYTES + 1)), "bad_mac"
        if kind == 4:  # well-formed, far-future counter, no key
            return rnd.choice(forged), "bad_mac"
        if kind in (5, 6):  # a member's bad encoder
            body, reason = rnd.choice(signed)
            data = sign_body(KEY, body)
            return data, ("undersized" if len(data) < MAC_BYTES + 4 else reason)
        # replay of an accepted genuine datagram (recent or old)
        s = rnd.choice(list(SENDERS))
        if not accepted[s]:
            return rnd.randbytes(MAC_BYTES + 30), "bad_mac"
        pick = accepted[s][-1] if rnd.random() < 0.5 else rnd.choice(accepted[s])
        counter, data = pick
        return data, ("too_old" if high[s] - counter >= WINDOW else "replayed")

    for step in range(N_HOSTILE):
        now += 0.0005
        clock[0] = now
        if step % 25_000 == 12_345:  # a flood of fresh, signed messages from a buggy member at one instant
            for _ in range(500):
                verifier.decode(flooder.encode(genuine_beacon("r9", rnd, now)), ("10.0.0.99", 7070), now)
                hostile += 1
            flood_ok += int(BURST)
            expected["rate_limited"] += 500 - int(BURST)  # 500 counts at once: 0.5 s ahead, fine
        data, reason = hostile_datagram()
        assert verifier.decode(data, (rnd.choice(HOSTILE_SOURCES), rnd.randrange(1, 65536)), now) is None, \
            reason
        expected[reason] += 1
        hostile += 1
        if step % 10 == 0:  # genuine traffic, delivered slightly out of order
            s = rnd.choice(list(SENDERS))
            msg = genuine_beacon(s, rnd, now)
            pending[s].append((codecs[s].encode(msg), msg))
            genuine_sent += 1
            while len(pending[s]) >= 3 or (pending[s] and rnd.random() < 0.4):
                d, m = pending[s].pop(rnd.randrange(len(pending[s])))
                out = verifier.decode(d, (SENDERS[s], 7070), now)
                assert out == received(m), (s, verifier.rejected)
                c = msgpack.unpackb(d[:-MAC_BYTES])[2]
                accepted[s].append((c, d))
                high[s] = max(high.get(s, 0), c)
                genuine_ok += 1
    for s, rest in pending.items():
        for d, m in rest:
            assert verifier.decode(d, (SENDERS[s], 7070), now) == received(m)
            genuine_ok += 1

    assert hostile >= 100_000 and genuine_ok == genuine_sent >= 10_000
    assert verifier.accepted == genuine_ok + flood_ok
    assert dict(verifier.rejected) == dict(expected)
    assert set(expected) >= {"oversized", "undersized", "bad_mac", "malformed", "bad_version", "unknown_type",
                             "bad_counter", "bad_field_count", "bad_field", "unknown_sender", "replayed",
                             "too_old", "rate_limited"}
    assert "internal_error" not in verifier.rejected
