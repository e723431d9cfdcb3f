"""The logger command: systemd readiness, quiet mode, a port already taken."""

from __future__ import annotations

import asyncio
import os
import socket
import sys
from pathlib import Path

from manetd.telemetry.lossd import EXIT_SOCKET
from manetd.telemetry.wire import TelemetryPacket

from .conftest import CODEC, LOOPBACK, Procs, free_udp_port, write_key

encode = CODEC.encode


async def test_notifies_systemd_when_ready_and_when_stopping(tmp_path: Path) -> None:
    path = tmp_path / "notify.sock"
    key = write_key(tmp_path / "telemetry.key")
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as notify:
        notify.bind(str(path))
        notify.setblocking(False)
        port = free_udp_port()
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "manetd.telemetry.lossd", "--db", str(tmp_path / "t.db"),
            "--listen", LOOPBACK, "--port", str(port), "--quiet", "--key-file", str(key),
            env={**os.environ, "NOTIFY_SOCKET": str(path)},
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
        try:
            loop = asyncio.get_running_loop()
            ready = await asyncio.wait_for(loop.sock_recv(notify, 4096), 20)
            assert ready == b"READY=1"
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # it serves once ready
                s.sendto(encode(TelemetryPacket(run_id=3, seq=0, send_time_ns=0)), (LOOPBACK, port))
            proc.terminate()
            out, err = await asyncio.wait_for(proc.communicate(), 20)
            assert await asyncio.wait_for(loop.sock_recv(notify, 4096), 5) == b"STOPPING=1"
        finally:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
    assert proc.returncode == 0, err
    lines = out.decode().splitlines()
    # quiet: the start and stop lines only, no live counts
    assert len(lines) == 2 and lines[0].startswith("manet-lossd: listening")
    assert "stored 1 packets" in lines[1]


async def test_port_in_use_exits_4(procs: Procs, tmp_path: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind((LOOPBACK, 0))
        p = await procs.start("manetd.telemetry.lossd", "--db", str(tmp_path / "t.db"), "--listen",
                              LOOPBACK, "--port", str(taken.getsockname()[1]),
                              "--key-file", str(procs.key_file))
        assert await p.wait() == EXIT_SOCKET
    assert "cannot listen" in p.stderr and "in use" in p.stderr


async def test_bad_arguments_exit_2(procs: Procs, tmp_path: Path) -> None:
    p = await procs.start("manetd.telemetry.lossd", "--db", str(tmp_path / "t.db"), "--commit-interval", "0")
    assert await p.wait() == 2
    assert "commit interval" in p.stderr
