"""Beacons on the wire: size, encode+sign and verify+decode time.

References measured in the same run on the same beacon: plain ``msgpack.packb`` /
``unpackb`` of its field list (no validation, no MAC, float64 everywhere) and
``json`` of its field dict. Targets: beacon <= 100 bytes, also with a link report
on 5 neighbours; times are
reported with their ratio to the msgpack reference.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from collections.abc import Iterator

import msgpack
from tables import Table, median_time_s

from manetd.mission.messages import Beacon
from manetd.mission.role import Role
from manetd.net.beacons import BeaconCodec
from manetd.net.beacons_fresh import ChallengeReply
from manetd.net.beacons_verify import BeaconVerifier

KEY = bytes(range(32))
TEAM = ["base", "r1", "r2", "r3", "r4", "r5", "agent"]
REPEAT = 3000
WARMUP = 300


def _beacon(sender: str = "r2", names: tuple[str, str, str, str] = ("r1", "r3", "r1", "r3")) -> Beacon:
    return Beacon(sender, 1765000123.456789, 12.345, -3.21, 1.2345, 0.15, -0.05, Role.ON_PATH, True, *names)


def run() -> list[Table]:
    msg = _beacon()
    codec = BeaconCodec(KEY, "r2", session=0xFFFF_FFFF, clock=lambda: 0.0)  # counts 1, 2, 3: 1 ms each
    datagram = codec.encode(msg)
    fields = [getattr(msg, f.name) for f in dataclasses.fields(msg)]
    fields_plain = [1, 1, codec.counter, *[int(v) if isinstance(v, Role) else v for v in fields]]
    plain = msgpack.packb(fields_plain)
    as_json = json.dumps({f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)}).encode()
    long_names = _beacon("robot-north-07", ("base-station", "agent-rover", "base-station", "agent-rover"))
    long_codec = BeaconCodec(KEY, "robot-north-07", session=0xFFFF_FFFF)
    long_size = len(long_codec.encode(long_names))
    reporting = dataclasses.replace(msg, seq=77, lq_ids=("r1", "r3", "r4", "base", "agent"),
                                    lq_rx=(100, 97, 64, 88, 31))
    report_size = len(BeaconCodec(KEY, "r2", session=0xFFFF_FFFF).encode(reporting))

    size = Table("beacons: size on the wire (one Beacon, 2-character names)")
    size.add("signed beacon", len(datagram), "B", "<= 100 B", len(datagram) <= 100, fmt="d")
    size.add("  of which MAC", 16, "B", "", None, fmt="d")
    size.add("signed beacon reporting on 5 neighbours", report_size, "B", "<= 100 B", report_size <= 100,
             fmt="d")
    size.add("reference: plain msgpack, no MAC", len(plain), "B", "", None, fmt="d")
    size.add("reference: json", len(as_json), "B", "", None, fmt="d")
    size.add("beacon with 11-14 character names", long_size, "B", "", None, fmt="d")

    encode_s = median_time_s(lambda: codec.encode(msg), REPEAT, WARMUP)
    pack_s = median_time_s(lambda: msgpack.packb(fields_plain), REPEAT, WARMUP)

    n = REPEAT + WARMUP
    verifier = BeaconVerifier(KEY, TEAM, self_id="base", rate_hz=1e9, burst=1e9)
    verifier.decode(codec.encode(msg), ("10.0.0.2", 7070), 0.0)  # a new session: challenged, answered
    ((_, challenge),) = verifier.take_outbox()
    verifier.decode(codec.encode(ChallengeReply("r2", "base", challenge.nonce)), ("10.0.0.2", 7070), 0.0)
    fresh = [codec.encode(msg) for _ in range(n)]
    ticks = itertools.count(0.001, 0.001)  # received as they were sent, one a millisecond
    it: Iterator[bytes] = iter(fresh)
    src = ("10.0.0.2", 7070)
    decode_s = median_time_s(lambda: verifier.decode(next(it), src, next(ticks)), REPEAT, WARMUP)
    assert verifier.accepted == n, verifier.rejected
    unpack_s = median_time_s(lambda: msgpack.unpackb(plain), REPEAT, WARMUP)
    json_s = median_time_s(lambda: json.loads(as_json), REPEAT, WARMUP)

    forged = bytearray(datagram)
    forged[-1] ^= 1
    bad = bytes(forged)
    bad_mac_s = median_time_s(lambda: verifier.decode(bad, ("10.0.0.66", 7070), 0.0), REPEAT, WARMUP)
    replay_s = median_time_s(lambda: verifier.decode(fresh[-1], ("10.0.0.2", 7070), 0.0), REPEAT, WARMUP)

    times = Table("beacons: time per message (median, one core)")
    times.add("encode + sign", encode_s * 1e6, "us")
    times.add("reference: msgpack.packb of the fields", pack_s * 1e6, "us")
    times.add("  ratio", encode_s / pack_s, "x")
    times.add("verify + decode (fresh counter)", decode_s * 1e6, "us")
    times.add("reference: msgpack.unpackb of the fields", unpack_s * 1e6, "us")
    times.add("  ratio", decode_s / unpack_s, "x")
    times.add("reference: json.loads of the fields", json_s * 1e6, "us")
    times.add("reject: bad MAC", bad_mac_s * 1e6, "us")
    times.add("reject: replay", replay_s * 1e6, "us")
    times.add("10 Hz beacons from 5 neighbours: CPU", 50 * decode_s * 100, "% of a core")
    return [size, times]
