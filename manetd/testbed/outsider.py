"""An outsider on the testbed's mesh: it holds no key, hears every frame, and replays,
forges and floods (the threat model's "outsider on the mesh").

It runs in a namespace of its own on the mesh bridge (:meth:`manetd.testbed.netns.Mesh.add_outsider`
makes the bridge flood every frame to it, as the air would)::

    python -m manetd.testbed.outsider --victims 10.77.0.1,10.77.0.2 --beacon-port 7070 \\
        --telemetry 10.77.0.1:47600 --rate-hz 20 --counts counts.json

It records the beacons and telemetry datagrams it hears (UDP to ``--beacon-port`` and to
the logger), then, each period, sends every victim daemon:

- ``replay``: a beacon recorded at least ``--replay-age-s`` before, to the node it was
  for (a broadcast one: to any node but its sender), from its sender's address (a raw
  socket writes the source);
- ``forged``: a beacon signed with a key of its own, from a team member's address;
- ``flood``: random bytes (16 to 600) from its own address;

and the logger: ``telemetry_replay`` (a recorded datagram again), ``telemetry_forged``
(a recorded one with another sequence number, its MAC kept or made with a key of its
own). On SIGTERM it writes how many of each it sent to whom (JSON: destination address
-> kind -> count) to ``--counts`` and exits 0.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import random
import signal
import socket
import struct
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import FrameType

from manetd.mission.messages import Beacon
from manetd.mission.role import Role
from manetd.net.beacons import BeaconCodec
from manetd.telemetry.wire import MIN_SIZE, TelemetryCodec, TelemetryPacket

ETH_P_IP = 0x0800
BROADCAST = "255.255.255.255"
"""Where broadcast beacons go (``beacons.delivery: broadcast``)."""
PACKET_OUTGOING = 4
OWN_KEY = bytes(range(90, 122))
"""The outsider's own key: not the team's, not the telemetry's."""


@dataclass
class Heard:
    """Datagrams heard on the mesh: (receive time s, source, destination, payload)."""

    beacons: collections.deque[tuple[float, str, str, bytes]] = field(
        default_factory=lambda: collections.deque(maxlen=2000))
    telemetry: collections.deque[tuple[float, bytes]] = field(
        default_factory=lambda: collections.deque(maxlen=2000))


def udp_of(frame: bytes) -> tuple[str, str, int, bytes] | None:
    """(source, destination, destination port, payload) of an IPv4/UDP packet, else None."""
    if len(frame) < 28 or frame[0] >> 4 != 4 or frame[9] != socket.IPPROTO_UDP:
        return None
    ihl = (frame[0] & 0x0F) * 4
    if len(frame) < ihl + 8:
        return None
    dport, length = struct.unpack_from("!2xHH", frame, ihl)
    return (socket.inet_ntoa(frame[12:16]), socket.inet_ntoa(frame[16:20]), dport,
            bytes(frame[ihl + 8:ihl + length]))


def ip_udp(src: str, dst: str, sport: int, dport: int, payload: bytes) -> bytes:
    """An IPv4 packet carrying ``payload`` in UDP (UDP checksum 0: none, allowed for IPv4;
    the kernel fills the IP checksum and total length)."""
    udp = struct.pack("!HHHH", sport, dport, 8 + len(payload), 0) + payload
    head = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 64, socket.IPPROTO_UDP, 0,
                       socket.inet_aton(src), socket.inet_aton(dst))
    return head + udp


class Outsider:
    """Hear, then replay, forge and flood (see the module docstring)."""

    def __init__(self, iface: str, victims: Sequence[str], beacon_port: int,
                 telemetry: tuple[str, int], rate_hz: float, replay_age_s: float, seed: int) -> None:
        self.victims = list(victims)
        self.beacon_port = beacon_port
        self.telemetry = telemetry
        self.period_s = 1.0 / rate_hz
        self.replay_age_s = replay_age_s
        self.rnd = random.Random(seed)
        self.heard = Heard()
        self.sent: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
        self.members: list[str] = []
        self.cap = socket.socket(socket.AF_PACKET, socket.SOCK_DGRAM, socket.htons(ETH_P_IP))
        self.cap.bind((iface, 0))
        self.cap.setblocking(False)
        self.raw = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.forger = BeaconCodec(OWN_KEY, "base")
        self.tele_forger = TelemetryCodec(OWN_KEY)
        self.stop = False

    def listen(self) -> None:
        """Take every frame queued on the capture socket."""
        now = time.monotonic()
        while True:
            try:
                frame, addr = self.cap.recvfrom(65536)
            except BlockingIOError:
                return
            if addr[2] == PACKET_OUTGOING:
                continue
            pkt = udp_of(frame)
            if pkt is None:
                continue
            src, dst, dport, payload = pkt
            if dport == self.beacon_port and (dst in self.victims or dst == BROADCAST):
                self.heard.beacons.append((now, src, dst, payload))
                if src not in self.members:
                    self.members.append(src)
            elif (dst, dport) == self.telemetry:
                self.heard.telemetry.append((now, payload))

    def _spoof(self, src: str, dst: str, dport: int, payload: bytes, kind: str) -> None:
        try:
            self.raw.sendto(ip_udp(src, dst, self.rnd.randrange(1024, 65536), dport, payload), (dst, 0))
            self.sent[dst][kind] += 1
        except OSError:
            self.sent[dst][f"{kind}_send_error"] += 1

    def _old(self, heard_s: Sequence[float]) -> list[int]:
        """Indices of what was heard at least ``replay_age_s`` ago (times ``heard_s``)."""
        now = time.monotonic()
        return [i for i, t in enumerate(heard_s) if now - t >= self.replay_age_s]

    def strike(self) -> None:
        """One period's datagrams to every victim and to the logger."""
        beacons = list(self.heard.beacons)
        old = self._old([b[0] for b in beacons])
        for dst in self.victims:
            mine = [i for i in old if beacons[i][2] == dst or (beacons[i][2] == BROADCAST
                                                                 and beacons[i][1] != dst)]
            if mine:
                _, src, _, payload = beacons[self.rnd.choice(mine)]
                self._spoof(src, dst, self.beacon_port, payload, "replay")
            others = [m for m in self.members if m != dst]  # the kernel drops its own address
            if others:
                b = Beacon("base", time.time(), self.rnd.uniform(-50, 50), 0.0, 0.0, 0.0, 0.0,
                           Role.ON_PATH, True, None, None, None, None)
                self._spoof(self.rnd.choice(others), dst, self.beacon_port, self.forger.encode(b), "forged")
            junk = self.rnd.randbytes(self.rnd.randrange(16, 600))
            try:
                self.udp.sendto(junk, (dst, self.beacon_port))
                self.sent[dst]["flood"] += 1
            except OSError:
                self.sent[dst]["flood_send_error"] += 1
        tele = list(self.heard.telemetry)
        told = self._old([t[0] for t in tele])
        if told:
            payload = tele[self.rnd.choice(told)][1]
            self._send(payload, "telemetry_replay")
            d = bytearray(payload)
            if len(d) >= MIN_SIZE:
                struct.pack_into("!Q", d, 16, self.rnd.randrange(0, 2**62))
                self._send(bytes(d), "telemetry_forged")
                run_id = struct.unpack_from("!Q", d, 8)[0]
                self._send(self.tele_forger.encode(TelemetryPacket(run_id, self.rnd.randrange(0, 10**6), 0)),
                           "telemetry_forged")

    def _send(self, payload: bytes, kind: str) -> None:
        host, port = self.telemetry
        try:
            self.udp.sendto(payload, (host, port))
            self.sent[host][kind] += 1
        except OSError:
            self.sent[host][f"{kind}_send_error"] += 1

    def run(self) -> None:
        next_s = time.monotonic()
        while not self.stop:
            self.listen()
            now = time.monotonic()
            if now >= next_s:
                self.strike()
                next_s += self.period_s
                if next_s < now:
                    next_s = now + self.period_s
            time.sleep(min(0.01, max(0.0, next_s - time.monotonic())))
        self.listen()

    def counts(self) -> dict[str, dict[str, int]]:
        return {dst: dict(c) for dst, c in self.sent.items()}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="outsider", description=__doc__.splitlines()[0])
    p.add_argument("--iface", default="mesh0")
    p.add_argument("--victims", required=True, help="daemons' addresses, comma-separated")
    p.add_argument("--beacon-port", type=int, required=True)
    p.add_argument("--telemetry", required=True, metavar="HOST:PORT", help="the logger")
    p.add_argument("--rate-hz", type=float, default=20.0, help="strikes per second")
    p.add_argument("--replay-age-s", type=float, default=2.0, help="replay only what is this old")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--counts", required=True, help="JSON file written at exit")
    args = p.parse_args(argv)
    host, _, port = args.telemetry.rpartition(":")
    out = Outsider(args.iface, args.victims.split(","), args.beacon_port, (host, int(port)),
                   args.rate_hz, args.replay_age_s, args.seed)

    def on_term(signum: int, frame: FrameType | None) -> None:
        out.stop = True

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    out.run()
    tmp = args.counts + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump({"sent": out.counts(), "heard": {"beacons": len(out.heard.beacons),
                                                   "telemetry": len(out.heard.telemetry)}}, f)
    os.replace(tmp, args.counts)
    print(f"outsider: sent {json.dumps(out.counts())}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
