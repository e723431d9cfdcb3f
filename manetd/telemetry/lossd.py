"""``manet-lossd``: the base station's packet-loss logger.

Receives telemetry datagrams on UDP, verifies them with the telemetry key
(``--key-file``, :mod:`manetd.keys`: made by ``manetd keygen``), stores every packet with its receive time in
SQLite (WAL; see :mod:`manetd.telemetry.store` for what "written" means), commits
every ``--commit-interval`` (0.1 s), and prints one line of counts per second
(``--quiet`` for systemd). Receive times are the kernel's (``SO_TIMESTAMPNS``), so a
commit that blocks for a few ms does not distort them; the kernel's count of
datagrams dropped on a full socket buffer (``SO_RXQ_OVFL``) is shown and stored.
Each datagram's IP TTL (``IP_RECVTTL``; the hop limit over IPv6) gives the hop count
of the route it came by, stored with the packet (:mod:`manetd.telemetry.hops`: the
sender sets the TTL to 64); a TTL that cannot be one (0, above 64) is counted
(``hops_refused``) and named in the stop line, and its packet is kept without one.

Exit codes: 0 stopped by SIGTERM/SIGINT after a final commit; 2 bad arguments or key;
3 the database cannot be opened or written (the message says why, and how many
received packets were not written); 4 the UDP socket cannot be opened.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import socket
import struct
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, TextIO

from manetd.cli_common import add_version
from manetd.daemon.sdnotify import Notifier
from manetd.keys import KeyFileError, load_key
from manetd.telemetry.clocksync import clock_synced, parse_sync_choice
from manetd.telemetry.ingest import Ingest
from manetd.telemetry.sender import DEFAULT_KEY_FILE, DEFAULT_PORT
from manetd.telemetry.store import PacketStore
from manetd.telemetry.store_errors import StoreError
from manetd.telemetry.wire import TelemetryCodec

# Linux socket options (asm-generic values; not all are exported by the socket module).
SO_TIMESTAMPNS: Final = getattr(socket, "SO_TIMESTAMPNS", 35)
SO_RXQ_OVFL: Final = getattr(socket, "SO_RXQ_OVFL", 40)
SO_RCVBUFFORCE: Final = getattr(socket, "SO_RCVBUFFORCE", 33)
IP_RECVTTL: Final = getattr(socket, "IP_RECVTTL", 12)
_TIMESPEC = struct.Struct("=qq")
_U32 = struct.Struct("=I")
_INT = struct.Struct("=i")
_ANC_B: Final = (socket.CMSG_SPACE(_TIMESPEC.size) + socket.CMSG_SPACE(_U32.size)
                 + 2 * socket.CMSG_SPACE(_INT.size))
_RECV_B: Final = 65536
_DRAIN_MAX: Final = 512  # datagrams per readiness callback before yielding to the loop

EXIT_OK: Final = 0
EXIT_USAGE: Final = 2
EXIT_DB: Final = 3
EXIT_SOCKET: Final = 4


@dataclass(frozen=True, slots=True)
class LossdConfig:
    """Logger settings. Intervals in s, sizes in bytes; ``clock_synced`` None = ask the kernel."""

    db: str
    host: str = "0.0.0.0"
    port: int = DEFAULT_PORT
    commit_interval_s: float = 0.1
    live_interval_s: float = 1.0
    quiet: bool = False
    synchronous: str = "FULL"
    busy_timeout_s: float = 2.0
    max_db_bytes: int | None = None
    rcvbuf_b: int = 4 * 1024 * 1024
    clock_synced: bool | None = None

    def __post_init__(self) -> None:
        if not 0 < self.commit_interval_s <= 10:
            raise ValueError(f"commit interval {self.commit_interval_s} s out of range (0, 10]")
        if not self.live_interval_s > 0:
            raise ValueError(f"live interval {self.live_interval_s} s must be > 0")
        if not 0 <= self.port < 65536:
            raise ValueError(f"port {self.port} out of range 0..65535")
        if self.busy_timeout_s < 0:
            raise ValueError(f"busy timeout {self.busy_timeout_s} s must be >= 0")


def open_socket(host: str, port: int, rcvbuf_b: int) -> socket.socket:
    """A non-blocking UDP socket bound to ``host:port`` with kernel receive timestamps,
    the drop counter, each datagram's TTL (hop limit), and a receive buffer of
    ``rcvbuf_b`` bytes (forced when allowed)."""
    family, _, _, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM,
                                               flags=socket.AI_PASSIVE)[0]
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
        if family == socket.AF_INET6:
            sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_RECVHOPLIMIT, 1)
            with contextlib.suppress(OSError):  # IPv4 datagrams on a dual-stack socket
                sock.setsockopt(socket.IPPROTO_IP, IP_RECVTTL, 1)
        else:
            sock.setsockopt(socket.IPPROTO_IP, IP_RECVTTL, 1)
        try:
            sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, rcvbuf_b)
        except OSError:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_b)
        sock.bind(addr)
        sock.setblocking(False)
    except OSError:
        sock.close()
        raise
    return sock


def _format_addr(addr: object) -> str:
    if isinstance(addr, tuple) and len(addr) >= 2:
        host = str(addr[0])
        return f"[{host}]:{addr[1]}" if ":" in host else f"{host}:{addr[1]}"
    return str(addr)


class LossLogger:
    """The asyncio driver: socket readiness -> :class:`Ingest`; periodic commit and
    live lines. ``run`` returns an exit code."""

    def __init__(self, cfg: LossdConfig, store: PacketStore, sock: socket.socket, codec: TelemetryCodec,
                 out: TextIO = sys.stdout, err: TextIO = sys.stderr) -> None:
        self.cfg = cfg
        self.store = store
        self.sock = sock
        self.ingest = Ingest(store, codec)
        self.out = out
        self.err = err
        self.error: StoreError | None = None
        self._stop: asyncio.Event | None = None

    @property
    def local_address(self) -> str:
        return _format_addr(self.sock.getsockname())

    def on_readable(self) -> None:
        """Drain the socket (bounded), handing each datagram to :class:`Ingest`."""
        sock = self.sock
        ingest = self.ingest
        for _ in range(_DRAIN_MAX):
            try:
                data, anc, _flags, addr = sock.recvmsg(_RECV_B, _ANC_B)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:  # e.g. a queued ICMP error: not a datagram
                print(f"manet-lossd: receive error: {exc}", file=self.err)
                return
            recv_ns = 0
            ttl: int | None = None
            for level, kind, payload in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(payload) >= _TIMESPEC.size:
                    sec, nsec = _TIMESPEC.unpack_from(payload)
                    recv_ns = sec * 1_000_000_000 + nsec
                elif level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(payload) >= _U32.size:
                    self.store.socket_drops = _U32.unpack_from(payload)[0]
                elif ((level, kind) in ((socket.IPPROTO_IP, socket.IP_TTL),
                                        (socket.IPPROTO_IPV6, socket.IPV6_HOPLIMIT))
                      and len(payload) >= _INT.size):
                    ttl = _INT.unpack_from(payload)[0]
            if recv_ns == 0:
                recv_ns = time.time_ns()
            try:
                ingest.datagram(data, recv_ns, _format_addr(addr), time.monotonic(), ttl)
            except StoreError as exc:  # seeding a run read the database and failed
                self.fail(exc)
                return

    def drain(self) -> None:
        """Read every datagram already queued on the socket (before the final commit)."""
        before = -1
        while self.error is None and self.ingest.total.received + self.ingest.total.rejected != before:
            before = self.ingest.total.received + self.ingest.total.rejected
            self.on_readable()

    def fail(self, exc: StoreError) -> None:
        if self.error is None:
            self.error = exc
        if self._stop is not None:
            self._stop.set()

    def request_stop(self) -> None:
        if self._stop is not None:
            self._stop.set()

    def live_line(self, now_ns: int, span_s: float) -> str:
        c = self.ingest.take_interval()
        t = self.ingest.total
        stamp = time.strftime("%H:%M:%S", time.localtime(now_ns / 1e9))
        per = max(span_s, 1e-9)
        return (f"{stamp} rx {c.received / per:.0f}/s lost {c.lost} dup {c.duplicates} "
                f"reord {c.reordered} bad {c.rejected} badttl {self.ingest.hops_refused} "
                f"drops {self.store.socket_drops} | "
                f"total rx {t.received} lost {self.ingest.lost_total()} committed {self.store.committed} "
                f"runs {len(self.ingest.trackers)}")

    async def run(self, banner: str = "") -> int:
        """Serve until SIGTERM/SIGINT (or :meth:`request_stop`); ``banner`` is printed
        once the signal handlers and the reader are in place (then it is ready)."""
        loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(RuntimeError, ValueError):  # not the main thread: caller stops us
                loop.add_signal_handler(sig, self.request_stop)
        loop.add_reader(self.sock.fileno(), self.on_readable)
        if banner:
            print(banner, file=self.out, flush=True)
        notifier = Notifier()
        notifier.ready()
        try:
            await self._tick(loop)
        finally:
            notifier.stopping()
            notifier.close()
            loop.remove_reader(self.sock.fileno())
            if self.error is None:
                self.drain()
            for sig in (signal.SIGTERM, signal.SIGINT):
                with contextlib.suppress(RuntimeError, ValueError):
                    loop.remove_signal_handler(sig)
        return self._finish()

    async def _tick(self, loop: asyncio.AbstractEventLoop) -> None:
        assert self._stop is not None
        commit_s = self.cfg.commit_interval_s
        live_s = self.cfg.live_interval_s
        last_live = loop.time()
        next_commit = last_live + commit_s
        while not self._stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), max(0.0, next_commit - loop.time()))
            try:
                self.store.commit()
            except StoreError as exc:
                self.fail(exc)
                return
            now = loop.time()
            next_commit += commit_s
            if next_commit < now:
                next_commit = now + commit_s
            if now - last_live >= live_s:
                if not self.cfg.quiet:
                    print(self.live_line(time.time_ns(), now - last_live), file=self.out, flush=True)
                else:
                    self.ingest.take_interval()
                last_live = now

    def _finish(self) -> int:
        if self.error is None:
            try:
                self.store.end_session(time.time_ns())
            except StoreError as exc:
                self.error = exc
        t = self.ingest.total
        if self.error is not None:
            print(f"manet-lossd: error: {self.error}; {self.store.pending} received packets "
                  f"NOT written (of {t.received} this session)", file=self.err, flush=True)
            return EXIT_DB
        bad = ", ".join(f"{k} {v}" for k, v in self.ingest.rejects.items() if v) or "none"
        hops = ""
        if self.ingest.hops_refused:
            hops = (f", hop count refused for {self.ingest.hops_refused} stored packets "
                    f"(last: {self.ingest.last_hops_refusal})")
        print(f"manet-lossd: stopped; stored {self.store.committed} packets this session "
              f"({len(self.ingest.trackers)} runs), rejected {t.rejected} datagrams ({bad}), "
              f"socket drops {self.store.socket_drops}{hops}", file=self.out, flush=True)
        return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="manet-lossd",
                                description="Receive agent telemetry and log every packet to SQLite.")
    p.add_argument("--db", required=True, help="SQLite database file (created if absent)")
    p.add_argument("--listen", default="0.0.0.0", metavar="HOST", help="address to bind (default 0.0.0.0)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"UDP port (default {DEFAULT_PORT})")
    p.add_argument("--commit-interval", type=float, default=0.1, metavar="S",
                   help="commit buffered packets this often (s, default 0.1)")
    p.add_argument("--live-interval", type=float, default=1.0, metavar="S",
                   help="print counts this often (s, default 1)")
    p.add_argument("--quiet", action="store_true", help="no live counts (for systemd)")
    p.add_argument("--synchronous", default="FULL", choices=("FULL", "NORMAL"),
                   help="SQLite synchronous level (FULL: each commit fsync'ed; default)")
    p.add_argument("--busy-timeout", type=float, default=2.0, metavar="S",
                   help="how long to wait for a database locked by another writer (s)")
    p.add_argument("--max-db-bytes", type=int, default=None, metavar="BYTES",
                   help="stop with an error before the database grows past this size")
    p.add_argument("--rcvbuf", type=int, default=4 * 1024 * 1024, metavar="BYTES",
                   help="socket receive buffer (bytes, default 4 MiB)")
    p.add_argument("--clock-synced", default="auto", choices=("auto", "yes", "no"),
                   help="record this host's clock as synchronised (auto: ask the kernel)")
    p.add_argument("--key-file", default=DEFAULT_KEY_FILE, metavar="PATH",
                   help=f"the telemetry key the agent signs with (default {DEFAULT_KEY_FILE}; "
                        "make it with manetd keygen)")
    add_version(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = LossdConfig(db=args.db, host=args.listen, port=args.port,
                          commit_interval_s=args.commit_interval, live_interval_s=args.live_interval,
                          quiet=args.quiet, synchronous=args.synchronous, busy_timeout_s=args.busy_timeout,
                          max_db_bytes=args.max_db_bytes, rcvbuf_b=args.rcvbuf,
                          clock_synced=parse_sync_choice(args.clock_synced))
    except ValueError as exc:
        print(f"manet-lossd: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        codec = TelemetryCodec(load_key(args.key_file, "telemetry key"))
    except KeyFileError as exc:
        print(f"manet-lossd: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        store = PacketStore.open(cfg.db, synchronous=cfg.synchronous, busy_timeout_s=cfg.busy_timeout_s,
                                 max_bytes=cfg.max_db_bytes)
    except StoreError as exc:
        print(f"manet-lossd: error: {exc}", file=sys.stderr)
        return EXIT_DB
    with store:
        try:
            sock = open_socket(cfg.host, cfg.port, cfg.rcvbuf_b)
        except OSError as exc:
            print(f"manet-lossd: cannot listen on {cfg.host}:{cfg.port}: {exc}", file=sys.stderr)
            return EXIT_SOCKET
        with sock:
            got = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) // 2  # the kernel doubles it
            if got < cfg.rcvbuf_b:
                print(f"manet-lossd: warning: socket receive buffer is {got} bytes, asked {cfg.rcvbuf_b}; "
                      f"raise net.core.rmem_max (sysctl) so a slow commit cannot overflow it",
                      file=sys.stderr, flush=True)
            synced = cfg.clock_synced if cfg.clock_synced is not None else bool(clock_synced())
            logger = LossLogger(cfg, store, sock, codec)
            try:
                session = store.begin_session(time.time_ns(), logger.local_address, synced)
            except StoreError as exc:
                print(f"manet-lossd: error: {exc}", file=sys.stderr)
                return EXIT_DB
            banner = (f"manet-lossd: listening on {logger.local_address}, database {cfg.db} "
                      f"(session {session}, WAL, synchronous={cfg.synchronous}, "
                      f"commit every {cfg.commit_interval_s:g} s, clock synced: {'yes' if synced else 'no'})")
            return asyncio.run(logger.run(banner))


if __name__ == "__main__":
    sys.exit(main())
