"""Fixtures for the telemetry tests: loggers and senders as subprocesses, a lossy UDP
proxy. Everything on 127.0.0.1 with ephemeral ports; every process started here is
killed by its pid at teardown, also when the test fails."""

from __future__ import annotations

import asyncio
import contextlib
import re
import signal
import socket
import sys
import typing
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from manetd.telemetry.lossd import SO_RCVBUFFORCE
from manetd.telemetry.wire import TelemetryCodec, header_seq

LOOPBACK = "127.0.0.1"
KEY = bytes(range(200, 232))
"""The telemetry key of the tests (:func:`write_key` puts it in a file under the rule)."""
CODEC = TelemetryCodec(KEY)


def write_key(path: Path, key: bytes = KEY) -> Path:
    """``key`` as hex in ``path``, mode 0640 (the key-file rule)."""
    path.write_text(key.hex() + "\n")
    path.chmod(0o640)
    return path
LINE_TIMEOUT_S = 20.0
_COMMITTED = re.compile(r"committed (\d+)")


def free_udp_port() -> int:
    """An ephemeral UDP port on loopback that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


class Proc:
    """A subprocess whose stdout lines we await; stderr collected at exit."""

    def __init__(self, proc: asyncio.subprocess.Process, name: str) -> None:
        self.proc = proc
        self.name = name
        self.lines: list[str] = []
        self.stderr = ""

    @property
    def pid(self) -> int:
        return self.proc.pid

    async def readline(self) -> str | None:
        assert self.proc.stdout is not None
        raw = await asyncio.wait_for(self.proc.stdout.readline(), LINE_TIMEOUT_S)
        if not raw:
            return None
        line = raw.decode().rstrip("\n")
        self.lines.append(line)
        return line

    async def wait_line(self, pred: Callable[[str], bool]) -> str:
        """The first new stdout line for which ``pred`` holds (fails at EOF)."""
        while True:
            line = await self.readline()
            if line is None:
                await self.wait()
                raise AssertionError(f"{self.name} ended (rc {self.proc.returncode}) without the "
                                     f"expected line; stdout {self.lines[-5:]}, stderr {self.stderr!r}")
            if pred(line):
                return line

    async def wait(self, timeout_s: float = LINE_TIMEOUT_S) -> int:
        out, err = await asyncio.wait_for(self.proc.communicate(), timeout_s)
        self.lines += out.decode().splitlines()
        self.stderr += err.decode()
        assert self.proc.returncode is not None
        return self.proc.returncode

    def signal(self, sig: int) -> None:
        if self.proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(sig)

    async def stop(self) -> int:
        self.signal(signal.SIGTERM)
        return await self.wait()

    def committed(self) -> int:
        """The committed count in the last live line seen (0 before any)."""
        for line in reversed(self.lines):
            m = _COMMITTED.search(line)
            if m:
                return int(m.group(1))
        return 0


@dataclass
class Procs:
    key_file: Path
    started: list[Proc] = field(default_factory=list)

    async def start(self, module: str, *args: str, name: str = "") -> Proc:
        return await self.start_argv([sys.executable, "-m", module, *args], name or module)

    async def start_argv(self, argv: list[str], name: str) -> Proc:
        proc = await asyncio.create_subprocess_exec(
            *argv, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
        p = Proc(proc, name)
        self.started.append(p)
        return p

    async def lossd(self, db: Path, port: int, *extra: str) -> Proc:
        """A logger on 127.0.0.1:``port``, live lines every 50 ms; returns once it listens."""
        p = await self.start("manetd.telemetry.lossd", "--db", str(db), "--listen", LOOPBACK,
                             "--port", str(port), "--commit-interval", "0.05",
                             "--live-interval", "0.05", "--key-file", str(self.key_file), *extra,
                             name="lossd")
        await p.wait_line(lambda s: s.startswith("manet-lossd: listening"))
        return p

    async def sender(self, port: int, *extra: str) -> Proc:
        return await self.start("manetd.telemetry.sender", f"{LOOPBACK}:{port}",
                                "--status-socket", "", "--key-file", str(self.key_file), *extra,
                                name="sender")

    async def cleanup(self) -> None:
        for p in self.started:
            if p.proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    p.proc.kill()
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(p.proc.communicate(), 10)


@pytest.fixture
async def procs(tmp_path: Path) -> AsyncIterator[Procs]:
    ps = Procs(write_key(tmp_path / "telemetry.key"))
    try:
        yield ps
    finally:
        await ps.cleanup()


class LossyProxy(asyncio.DatagramProtocol):
    """Forwards telemetry datagrams to ``target``, dropping, duplicating and delaying
    (reordering) chosen sequence numbers.

    ``drop``: never forwarded; ``dup``: forwarded twice; ``delay[s] = k``: packet
    ``s`` is held until packet ``k`` (> s) has been forwarded, then forwarded;
    ``drop_if(datagram)``: true for a datagram not to forward (``dropped`` lists their
    sequence numbers). ``forwarded`` lists the sequence numbers in the order they
    were sent on.
    """

    def __init__(self, target: tuple[str, int], drop: set[int] = frozenset(),  # type: ignore[assignment]
                 dup: set[int] = frozenset(), delay: dict[int, int] | None = None,  # type: ignore[assignment]
                 drop_if: Callable[[bytes], bool] | None = None) -> None:
        self.target = target
        self.drop_if = drop_if
        self.dropped: list[int] = []
        self.drop = set(drop)
        self.dup = set(dup)
        self.delay = dict(delay or {})
        self.held: dict[int, list[tuple[int, bytes]]] = {}
        self.forwarded: list[int] = []
        self.received = 0
        self.transport: asyncio.DatagramTransport | None = None
        self.done = asyncio.Event()
        self.expect: int | None = None
        self.sample: bytes | None = None
        """The first datagram received (what anyone on the path sees)."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = typing.cast(asyncio.DatagramTransport, transport)

    def _send(self, seq: int, data: bytes) -> None:
        assert self.transport is not None
        self.transport.sendto(data, self.target)
        self.forwarded.append(seq)
        for s, d in self.held.pop(seq, []):
            self._send(s, d)

    def datagram_received(self, data: bytes, addr: tuple[str | object, int]) -> None:
        self.received += 1
        if self.sample is None:
            self.sample = data
        seq = header_seq(data)
        if seq is None:
            seq = -1
        if seq in self.drop:
            pass
        elif self.drop_if is not None and self.drop_if(data):
            self.dropped.append(seq)
        elif seq in self.delay:
            self.held.setdefault(self.delay[seq], []).append((seq, data))
        else:
            self._send(seq, data)
            if seq in self.dup:
                self._send(seq, data)
        if self.expect is not None and self.received >= self.expect:
            self.done.set()


async def start_proxy(target_port: int, **kw: object) -> tuple[LossyProxy, int]:
    loop = asyncio.get_running_loop()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:  # a loaded test host may not run the proxy for a while: hold seconds of traffic
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, 8 << 20)
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    sock.bind((LOOPBACK, 0))
    transport, proto = await loop.create_datagram_endpoint(
        lambda: LossyProxy((LOOPBACK, target_port), **kw),  # type: ignore[arg-type]
        sock=sock)
    return proto, int(transport.get_extra_info("sockname")[1])
