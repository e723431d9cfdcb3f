"""``manet-telemetry``: the agent's fixed-rate UDP telemetry sender.

Sends one datagram (see :mod:`manetd.telemetry.wire`), signed with the telemetry
key (``--key-file``, :mod:`manetd.keys`: made by ``manetd keygen``), per period to the base, on
deadlines from the start time (no drift; see :mod:`manetd.telemetry.schedule`), up
to 1000 Hz. Every start draws a new random 64-bit run id; sequence numbers start at
0. The agent's pose comes from the local manetd status socket, polled in a separate
thread (:class:`~manetd.telemetry.status_client.PosePoller`), so a slow or absent
socket never slows the send rate. SIGTERM/SIGINT stop it cleanly; it then prints how
many packets it sent.

A failed ``sendto`` (no route to the base: the mesh is broken) still consumes its
sequence number, so the base counts that packet as lost, which it is.

Every datagram leaves with the IP TTL :data:`~manetd.telemetry.hops.SENT_TTL` (64),
set explicitly rather than left to the system default, so that the base logger can
tell the route's hop count from the TTL it arrives with
(:mod:`manetd.telemetry.hops`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import secrets
import select
import signal
import socket
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Final

from manetd.cli_common import add_version
from manetd.daemon.status import DEFAULT_STATUS_SOCKET
from manetd.keys import KeyFileError, load_key
from manetd.telemetry.clocksync import clock_synced, parse_sync_choice
from manetd.telemetry.hops import SENT_TTL
from manetd.telemetry.schedule import RateSchedule
from manetd.telemetry.seqtrack import MAX_RATE_HZ
from manetd.telemetry.status_client import PosePoller
from manetd.telemetry.wire import MAX_SIZE, MIN_SIZE, TelemetryCodec, TelemetryPacket, run_id_hex

DEFAULT_PORT: Final = 47600
DEFAULT_KEY_FILE: Final = "/etc/manetd/telemetry.key"


@dataclass(frozen=True, slots=True)
class SenderConfig:
    """What the sender does.

    ``host``/``port``: the base logger's address; ``rate_hz``: packets per second
    (0 < rate <= 1000 Hz); ``size_b``: datagram size (bytes, >= 60, padded);
    ``status_socket``: manetd status socket path, None for no pose;
    ``pose_interval_s``/``pose_timeout_s``/``pose_max_age_s``: pose poll period,
    query timeout, and how long (s) a last known pose is reused;
    ``count``/``duration_s``: stop after that many packets / seconds (None: run
    until a signal); ``clock_synced``: override the kernel's answer (None: ask it).
    """

    host: str
    port: int = DEFAULT_PORT
    rate_hz: float = 10.0
    size_b: int = MIN_SIZE
    status_socket: str | None = DEFAULT_STATUS_SOCKET
    pose_interval_s: float = 0.5
    pose_timeout_s: float = 0.2
    pose_max_age_s: float = 5.0
    count: int | None = None
    duration_s: float | None = None
    clock_synced: bool | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= MAX_RATE_HZ):
            raise ValueError(f"rate {self.rate_hz} Hz out of range (0, {MAX_RATE_HZ:g}]")
        if not MIN_SIZE <= self.size_b <= MAX_SIZE:
            raise ValueError(f"size {self.size_b} bytes out of range [{MIN_SIZE}, {MAX_SIZE}]")
        if not 0 < self.port < 65536:
            raise ValueError(f"port {self.port} out of range 1..65535")
        if self.count is not None and self.count < 0:
            raise ValueError(f"count {self.count} must be >= 0")
        if self.duration_s is not None and not self.duration_s >= 0:
            raise ValueError(f"duration {self.duration_s} s must be >= 0")
        if not (self.pose_interval_s > 0 and self.pose_timeout_s > 0 and self.pose_max_age_s >= 0):
            raise ValueError("pose interval and timeout must be > 0 s, max age >= 0 s")


@dataclass(frozen=True, slots=True)
class SendResult:
    """How a run went: ``sent`` = packets handed to the kernel, ``send_errors`` =
    sends the kernel refused (their sequence numbers are used up), ``elapsed_s``
    from first deadline to stop (s), ``resyncs`` = schedule re-anchorings."""

    run_id: int
    sent: int
    send_errors: int
    elapsed_s: float
    resyncs: int
    with_pose: int
    last_error: str


class StopFlag:
    """A stop request that also wakes a ``select`` (a self-pipe). Safe to ``set`` from
    a signal handler; ``close`` is idempotent."""

    def __init__(self) -> None:
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)
        self._set = False

    def set(self) -> None:
        self._set = True
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self._w, b"x")

    def is_set(self) -> bool:
        return self._set

    def fileno(self) -> int:
        return self._r

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to ``timeout_s`` (s) or until set; returns :meth:`is_set`."""
        if not self._set and timeout_s > 0:
            select.select([self._r], [], [], timeout_s)
        return self._set

    def close(self) -> None:
        for fd in (self._r, self._w):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._r = self._w = -1


def resolve(host: str, port: int) -> tuple[int, tuple[str, int] | tuple[str, int, int, int]]:
    """Address family and socket address of ``host:port`` for UDP (``OSError`` if unknown)."""
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    family, _, _, _, addr = infos[0]
    return int(family), addr  # type: ignore[return-value]


def set_sent_ttl(sock: socket.socket, family: int, ttl: int = SENT_TTL) -> None:
    """Put ``ttl`` on every datagram ``sock`` sends (IPv4 TTL or IPv6 hop limit)."""
    if family == socket.AF_INET6:
        sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_UNICAST_HOPS, ttl)
    else:
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_TTL, ttl)


def run_sender(cfg: SenderConfig, stop: StopFlag, codec: TelemetryCodec, *, run_id: int | None = None,
               poller: PosePoller | None = None,
               hook: Callable[[TelemetryPacket], None] | None = None) -> SendResult:
    """Send until ``stop`` is set, ``cfg.count`` packets are sent or ``cfg.duration_s``
    has passed, each signed by ``codec``. ``poller`` (already started, or None) supplies
    the pose; ``hook`` sees every packet before it is sent."""
    rid = secrets.randbits(64) if run_id is None else run_id
    family, addr = resolve(cfg.host, cfg.port)
    synced = cfg.clock_synced if cfg.clock_synced is not None else bool(clock_synced())
    sync_every = max(1, round(cfg.rate_hz))
    sent = errors = with_pose = 0
    last_error = ""
    clock = time.monotonic_ns
    with socket.socket(family, socket.SOCK_DGRAM) as sock:
        set_sent_ttl(sock, family)
        start = clock()
        sched = RateSchedule.for_rate(cfg.rate_hz, start)
        end_ns = None if cfg.duration_s is None else start + round(cfg.duration_s * 1e9)
        seq = 0
        while not stop.is_set():
            if cfg.count is not None and seq >= cfg.count:
                break
            now = clock()
            wait = sched.wait_ns(seq, now)
            if end_ns is not None and now + wait >= end_ns:
                break
            if wait > 0 and stop.wait(wait / 1e9):
                break
            if cfg.clock_synced is None and seq % sync_every == 0:
                synced = bool(clock_synced())
            pose = poller.latest() if poller is not None else None
            pkt = TelemetryPacket(run_id=rid, seq=seq, send_time_ns=time.time_ns(), pose=pose,
                                  clock_synced=synced, size_b=cfg.size_b)
            if hook is not None:
                hook(pkt)
            try:
                sock.sendto(codec.encode(pkt), addr)
                sent += 1
                with_pose += pose is not None
            except OSError as exc:
                errors += 1
                last_error = str(exc)
            seq += 1
        elapsed = (clock() - start) / 1e9
    return SendResult(run_id=rid, sent=sent, send_errors=errors, elapsed_s=elapsed,
                      resyncs=sched.resyncs, with_pose=with_pose, last_error=last_error)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="manet-telemetry",
                                description="Send fixed-rate UDP telemetry from the agent to the base.")
    p.add_argument("base", help="base logger address: HOST or HOST:PORT (IPv6 as [ADDR]:PORT)")
    p.add_argument("--port", type=int, default=None, help=f"base UDP port (default {DEFAULT_PORT})")
    p.add_argument("--rate", type=float, default=10.0, metavar="HZ",
                   help="packets per second, up to 1000 (default 10)")
    p.add_argument("--size", type=int, default=MIN_SIZE, metavar="BYTES",
                   help=f"datagram size with padding, {MIN_SIZE}..{MAX_SIZE} (default {MIN_SIZE})")
    p.add_argument("--status-socket", default=DEFAULT_STATUS_SOCKET, metavar="PATH",
                   help=f"manetd status socket for the pose (default {DEFAULT_STATUS_SOCKET}); '' for none")
    p.add_argument("--pose-interval", type=float, default=0.5, metavar="S", help="pose poll period (s)")
    p.add_argument("--pose-timeout", type=float, default=0.2, metavar="S", help="pose query timeout (s)")
    p.add_argument("--pose-max-age", type=float, default=5.0, metavar="S",
                   help="reuse the last known pose for this long (s)")
    p.add_argument("--count", type=int, default=None, help="stop after this many packets")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after this many seconds")
    p.add_argument("--clock-synced", default="auto", choices=("auto", "yes", "no"),
                   help="flag packets as sent with a synchronised clock (auto: ask the kernel)")
    p.add_argument("--quiet", action="store_true", help="print only the final count")
    p.add_argument("--key-file", default=DEFAULT_KEY_FILE, metavar="PATH",
                   help=f"the telemetry key to sign with, the base logger's (default {DEFAULT_KEY_FILE}; "
                        "make it with manetd keygen)")
    add_version(p)
    return p


def split_base(base: str, port: int | None) -> tuple[str, int]:
    """``HOST``, ``HOST:PORT``, ``[V6]:PORT`` or bare ``V6`` -> (host, port)."""
    if base.startswith("["):
        host, _, rest = base[1:].partition("]")
        if rest.startswith(":"):
            return host, int(rest[1:]) if port is None else port
        return host, DEFAULT_PORT if port is None else port
    if base.count(":") == 1:
        host, _, p = base.partition(":")
        return host, int(p) if port is None else port
    return base, DEFAULT_PORT if port is None else port


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        host, port = split_base(args.base, args.port)
        cfg = SenderConfig(host=host, port=port, rate_hz=args.rate, size_b=args.size,
                           status_socket=args.status_socket or None,
                           pose_interval_s=args.pose_interval, pose_timeout_s=args.pose_timeout,
                           pose_max_age_s=args.pose_max_age, count=args.count,
                           duration_s=args.duration, clock_synced=parse_sync_choice(args.clock_synced))
        resolve(cfg.host, cfg.port)
        codec = TelemetryCodec(load_key(args.key_file, "telemetry key"))
    except (ValueError, OSError, KeyFileError) as exc:
        print(f"manet-telemetry: {exc}", file=sys.stderr)
        return 2
    stop = StopFlag()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    poller = None
    if cfg.status_socket:
        poller = PosePoller(cfg.status_socket, interval_s=cfg.pose_interval_s,
                            timeout_s=cfg.pose_timeout_s, max_age_s=cfg.pose_max_age_s)
        poller.start()
    rid = secrets.randbits(64)
    if not args.quiet:
        print(f"manet-telemetry: run {run_id_hex(rid)} sending to {cfg.host}:{cfg.port} "
              f"at {cfg.rate_hz:g} Hz, {cfg.size_b} bytes", flush=True)
    try:
        res = run_sender(cfg, stop, codec, run_id=rid, poller=poller)
    except OSError as exc:
        print(f"manet-telemetry: {exc}", file=sys.stderr)
        return 1
    finally:
        if poller is not None:
            poller.close()
        for s, h in old.items():
            signal.signal(s, h)
        stop.close()
    rate = res.sent / res.elapsed_s if res.elapsed_s > 0 else 0.0
    msg = (f"manet-telemetry: run {run_id_hex(res.run_id)} sent {res.sent} packets in "
           f"{res.elapsed_s:.3f} s ({rate:.2f} Hz), {res.send_errors} send errors, "
           f"{res.with_pose} with pose, {res.resyncs} schedule resyncs")
    if res.last_error:
        msg += f"; last send error: {res.last_error}"
    if poller is not None:
        msg += (f"; pose polls {poller.queries}, {poller.failures} failed "
                f"({poller.bad_answers} bad answers)")
        if poller.last_error:
            msg += f", last: {poller.last_error}"
    print(msg, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
