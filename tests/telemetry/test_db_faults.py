"""A database that cannot be written: a clear error and a non-zero exit, never silent loss.

Locked (another writer holds the write lock), full (``--max-db-bytes``, and a real
full tmpfs), read-only (a read-only mount). The tmpfs cases run the logger in a
private mount namespace (``unshare -m``, root only) and skip elsewhere."""

from __future__ import annotations

import os
import shlex
import shutil
import socket
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from manetd.telemetry.lossd import EXIT_DB
from manetd.telemetry.store import PacketStore
from manetd.telemetry.wire import TelemetryPacket

from .conftest import CODEC, LOOPBACK, Proc, Procs, free_udp_port

encode = CODEC.encode


def _send(port: int, seqs: range, run_id: int = 11) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for q in seqs:
            s.sendto(encode(TelemetryPacket(run_id=run_id, seq=q, send_time_ns=q)), (LOOPBACK, port))


def _stored(db: Path) -> int:
    with PacketStore.open_readonly(db) as store:
        return sum(r.rows for r in store.runs())


async def _fill_until_exit(p: Proc, port: int, chunk: int) -> int:
    """Send ``chunk`` packets per commit until the logger stops; returns packets sent."""
    k = 0
    while True:
        _send(port, range(k * chunk, (k + 1) * chunk))
        k += 1
        target = k * chunk
        line = await p.readline()
        while line is not None and p.committed() < target:
            line = await p.readline()
        if line is None or k > 1000:
            return k * chunk


def _can_unshare() -> bool:
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    r = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                       capture_output=True, timeout=10)
    return r.returncode == 0


needs_unshare = pytest.mark.skipif(not _can_unshare(), reason="needs root and unshare -m (mount namespace)")


async def test_locked_at_start_is_an_error(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    PacketStore.open(db).close()
    holder = sqlite3.connect(db, isolation_level=None)
    try:
        holder.execute("BEGIN IMMEDIATE")
        p = await procs.start("manetd.telemetry.lossd", "--db", str(db), "--listen", LOOPBACK,
                              "--port", str(free_udp_port()), "--busy-timeout", "0.1",
                              "--key-file", str(procs.key_file))
        assert await p.wait() == EXIT_DB
    finally:
        holder.close()
    assert "locked by another writer" in p.stderr and str(db) in p.stderr


async def test_locked_mid_run_stops_and_says_how_many_were_not_written(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    port = free_udp_port()
    lossd = await procs.lossd(db, port, "--busy-timeout", "0.1")
    _send(port, range(100))
    await lossd.wait_line(lambda s: lossd.committed() >= 100)
    holder = sqlite3.connect(db, isolation_level=None)
    try:
        holder.execute("BEGIN IMMEDIATE")
        _send(port, range(100, 150))
        assert await lossd.wait() == EXIT_DB
    finally:
        holder.close()
    assert "locked by another writer" in lossd.stderr
    assert "50 received packets NOT written" in lossd.stderr
    assert _stored(db) == 100


async def test_size_limit_reached_is_an_error(procs: Procs, tmp_path: Path) -> None:
    db = tmp_path / "t.db"
    port = free_udp_port()
    lossd = await procs.lossd(db, port, "--max-db-bytes", "65536")
    sent = await _fill_until_exit(lossd, port, 200)
    assert await lossd.wait() == EXIT_DB
    assert "disk is full (or the --max-db-bytes limit is reached)" in lossd.stderr
    stored = _stored(db)
    assert 0 < stored < sent
    assert lossd.committed() <= stored  # what it acknowledged is there
    assert "received packets NOT written" in lossd.stderr


def _in_tmpfs(mnt: Path, before: str, after: str) -> list[str]:
    lossd = [sys.executable, "-m", "manetd.telemetry.lossd", *shlex.split(after)]
    script = (f"mount -t tmpfs -o size=160k tmpfs {shlex.quote(str(mnt))} && {before} "
              f"exec {shlex.join(lossd)}")
    return ["unshare", "-m", "sh", "-c", script]


@needs_unshare
async def test_full_file_system_is_an_error(procs: Procs, tmp_path: Path) -> None:
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    port = free_udp_port()
    args = (f"--db {mnt}/t.db --listen {LOOPBACK} --port {port} --commit-interval 0.05 --live-interval 0.05 "
            f"--key-file {procs.key_file}")
    p = await procs.start_argv(_in_tmpfs(mnt, "", args), "lossd-tmpfs")
    await p.wait_line(lambda s: s.startswith("manet-lossd: listening"))
    await _fill_until_exit(p, port, 1000)
    assert await p.wait() == EXIT_DB
    assert "disk is full" in p.stderr and "NOT written" in p.stderr


@needs_unshare
async def test_read_only_file_system_is_an_error(procs: Procs, tmp_path: Path) -> None:
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    code = f"from manetd.telemetry.store import PacketStore; PacketStore.open({str(mnt / 't.db')!r}).close()"
    make_db = (f"{shlex.join([sys.executable, '-c', code])} "
               f"&& mount -o remount,ro {shlex.quote(str(mnt))} &&")
    args = f"--db {mnt}/t.db --listen {LOOPBACK} --port {free_udp_port()} --key-file {procs.key_file}"
    p = await procs.start_argv(_in_tmpfs(mnt, make_db, args), "lossd-ro")
    assert await p.wait() == EXIT_DB
    assert "read-only" in p.stderr, p.stderr
