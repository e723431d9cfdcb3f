"""The sender: deadlines without drift, run ids, pose from the status socket (and
without it), clean stop on SIGTERM with the count."""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import signal
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.geometry import Pose
from manetd.telemetry.lossd import SO_RCVBUFFORCE
from manetd.telemetry.schedule import RateSchedule
from manetd.telemetry.sender import SenderConfig, StopFlag, main, run_sender, split_base
from manetd.telemetry.status_client import PosePoller, StatusError, parse_status_reply, query_status
from manetd.telemetry.wire import TelemetryPacket

from .conftest import CODEC, LOOPBACK, Procs

decode = CODEC.decode


def test_deadlines_come_from_the_start_not_from_the_last_send() -> None:
    sch = RateSchedule.for_rate(100.0, start_ns=1_000)
    assert sch.period_ns == 10_000_000
    assert sch.wait_ns(0, 1_000) == 0
    # a late wake-up (3 ms) does not move the next deadline
    assert sch.wait_ns(1, 10_001_000 + 3_000_000) == 0
    assert sch.wait_ns(2, 13_001_000) == 7_000_000
    assert sch.deadline_ns(6000) == 1_000 + 6000 * 10_000_000
    assert sch.resyncs == 0


def test_far_behind_reanchors_instead_of_bursting() -> None:
    sch = RateSchedule.for_rate(10.0, start_ns=0, max_lag_s=1.0)
    assert sch.wait_ns(3, 300_000_000 + 900_000_000) == 0  # 0.9 s late: catch up
    assert sch.resyncs == 0
    now = 5_000_000_000
    assert sch.wait_ns(4, now) == 0  # 4.6 s late: re-anchor here
    assert sch.resyncs == 1
    assert sch.deadline_ns(5) == now + 100_000_000


@pytest.mark.parametrize("bad", [0.0, -1.0, 1000.5, float("nan"), float("inf")])
def test_rate_out_of_range_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="rate"):
        SenderConfig(host=LOOPBACK, rate_hz=bad)


def test_base_address_forms() -> None:
    assert split_base("10.0.0.1", None) == ("10.0.0.1", 47600)
    assert split_base("10.0.0.1:5000", None) == ("10.0.0.1", 5000)
    assert split_base("base.local:5000", 6000) == ("base.local", 6000)
    assert split_base("[fd00::1]:5000", None) == ("fd00::1", 5000)
    assert split_base("fd00::1", None) == ("fd00::1", 47600)


@pytest.fixture
def receiver() -> Iterator[socket.socket]:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:  # hold a few hundred datagrams unread
            s.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, 4 << 20)
        except OSError:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        s.bind((LOOPBACK, 0))
        s.settimeout(5.0)
        yield s


def _collect(sock: socket.socket, n: int) -> list[TelemetryPacket]:
    return [decode(sock.recv(65536)) for _ in range(n)]


def test_sends_count_packets_with_consecutive_seqs(receiver: socket.socket) -> None:
    cfg = SenderConfig(host=LOOPBACK, port=receiver.getsockname()[1], rate_hz=1000, size_b=200,
                       status_socket=None, count=300, clock_synced=True)
    stop = StopFlag()
    try:
        res = run_sender(cfg, stop, CODEC, run_id=42)
    finally:
        stop.close()
    pkts = _collect(receiver, 300)
    assert res.sent == 300 and res.send_errors == 0 and res.run_id == 42
    assert [p.seq for p in pkts] == list(range(300))
    assert {p.run_id for p in pkts} == {42}
    assert all(p.size_b == 200 and p.clock_synced and p.pose is None for p in pkts)
    sends = [p.send_time_ns for p in pkts]
    assert sends == sorted(sends)


def test_each_start_draws_a_new_run_id(receiver: socket.socket) -> None:
    port = receiver.getsockname()[1]
    ids = set()
    for _ in range(3):
        stop = StopFlag()
        try:
            cfg = SenderConfig(host=LOOPBACK, port=port, status_socket=None, count=1)
            ids.add(run_sender(cfg, stop, CODEC).run_id)
        finally:
            stop.close()
    assert len(ids) == 3
    assert {p.run_id for p in _collect(receiver, 3)} == ids


def test_stop_flag_ends_a_run_promptly(receiver: socket.socket) -> None:
    cfg = SenderConfig(host=LOOPBACK, port=receiver.getsockname()[1], rate_hz=0.01, status_socket=None)
    stop = StopFlag()
    seen: list[int] = []

    def hook(p: TelemetryPacket) -> None:
        seen.append(p.seq)
        threading.Timer(0.05, stop.set).start()  # stop while it waits 100 s for packet 1

    try:
        res = run_sender(cfg, stop, CODEC, hook=hook)
    finally:
        stop.close()
    assert res.sent == 1 and seen == [0]
    assert res.elapsed_s < 50  # it did not wait for the next 100 s deadline


def test_failed_sends_use_up_their_seq(receiver: socket.socket) -> None:
    """A send the kernel refuses (no route) is a lost packet: its seq is not reused."""
    cfg = SenderConfig(host="255.255.255.255", port=9, rate_hz=1000, status_socket=None, count=5)
    stop = StopFlag()
    try:
        res = run_sender(cfg, stop, CODEC)
    finally:
        stop.close()
    assert res.sent == 0 and res.send_errors == 5 and "ermission" in res.last_error


# --- pose from the status socket ---------------------------------------------------------

@contextlib.asynccontextmanager
async def status_server(path: Path, reply: bytes, hang: bool = False):  # type: ignore[no-untyped-def]
    requests: list[bytes] = []
    release = asyncio.Event()

    async def handle(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        requests.append(await r.readline())
        if hang:
            await release.wait()
            w.close()
            return
        w.write(reply)
        await w.drain()
        w.close()

    server = await asyncio.start_unix_server(handle, path=str(path))
    try:
        yield requests
    finally:
        release.set()
        server.close()
        await server.wait_closed()


def test_status_reply_parsing() -> None:
    assert parse_status_reply(b'{"pose": {"x_m": 1, "y_m": 2.5, "theta_rad": -0.5}}\n') == Pose(1, 2.5, -0.5)
    assert parse_status_reply(b'{"role": "agent"}\n') is None
    assert parse_status_reply(b'{"pose": null}\n') is None
    for bad in (b"", b"not json", b"[1, 2]", b'{"pose": 3}', b'{"pose": {"x_m": 1, "y_m": 2}}',
                b'{"pose": {"x_m": "1", "y_m": 2, "theta_rad": 0}}',
                b'{"pose": {"x_m": NaN, "y_m": 2, "theta_rad": 0}}',
                b'{"pose": {"x_m": true, "y_m": 2, "theta_rad": 0}}', b"\xff\xfe"):
        with pytest.raises(StatusError):
            parse_status_reply(bad)


async def test_query_follows_the_contract(tmp_path: Path) -> None:
    path = tmp_path / "status.sock"
    async with status_server(path, b'{"pose": {"x_m": 3.0, "y_m": 4.0, "theta_rad": 0.1}}\n') as requests:
        pose = await asyncio.to_thread(query_status, str(path), 1.0)
    assert pose == Pose(3.0, 4.0, 0.1)
    assert requests == [b"status\n"]


async def test_poller_keeps_the_last_pose_when_the_socket_hangs_or_goes(tmp_path: Path) -> None:
    path = tmp_path / "status.sock"
    poller = PosePoller(str(path), timeout_s=0.1, max_age_s=100.0)
    await asyncio.to_thread(poller.poll_once)  # absent socket
    assert poller.failures == 1 and poller.latest() is None
    async with status_server(path, b'{"pose": {"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.0}}\n'):
        await asyncio.to_thread(poller.poll_once)
    assert poller.latest() == Pose(1.0, 2.0, 0.0)
    async with status_server(path, b"{}\n", hang=True):
        await asyncio.to_thread(poller.poll_once)  # times out after 0.1 s
    assert poller.failures == 2 and "within 0.1 s" in poller.last_error
    assert poller.latest() == Pose(1.0, 2.0, 0.0)  # last known value reused
    assert poller.latest(now_s=1e12) is None  # ... but not forever


async def test_packets_carry_the_pose_when_the_socket_answers(tmp_path: Path,
                                                               receiver: socket.socket) -> None:
    path = tmp_path / "status.sock"
    reply = json.dumps({"pose": {"x_m": -1.25, "y_m": 0.5, "theta_rad": 3.0}}).encode() + b"\n"
    async with status_server(path, reply):
        poller = PosePoller(str(path), interval_s=0.01, timeout_s=0.2)
        poller.start()
        try:
            await asyncio.to_thread(poller.poll_once)  # a first answer before sending
            cfg = SenderConfig(host=LOOPBACK, port=receiver.getsockname()[1], rate_hz=1000,
                               status_socket=str(path), count=50)
            stop = StopFlag()
            try:
                res = await asyncio.to_thread(run_sender, cfg, stop, CODEC, poller=poller)
            finally:
                stop.close()
        finally:
            await asyncio.to_thread(poller.close)
    pkts = await asyncio.to_thread(_collect, receiver, 50)
    assert res.with_pose == 50
    assert all(p.pose == Pose(-1.25, 0.5, 3.0) for p in pkts)


# --- the command ---------------------------------------------------------------------

async def test_sigterm_stops_cleanly_and_reports_the_count(procs: Procs) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind((LOOPBACK, 0))
        rx.setblocking(False)
        sender = await procs.sender(rx.getsockname()[1], "--rate", "200",
                                    "--status-socket", "/nonexistent/status.sock")
        await sender.wait_line(lambda s: "sending to" in s)
        loop = asyncio.get_running_loop()
        for _ in range(20):  # packets are flowing
            await asyncio.wait_for(loop.sock_recv(rx, 65536), 5)
        sender.signal(signal.SIGTERM)
        assert await sender.wait() == 0
        got = 20
        while True:
            try:
                rx.recv(65536)
                got += 1
            except BlockingIOError:
                break
    m = re.search(r"sent (\d+) packets", sender.lines[-1])
    assert m and int(m.group(1)) == got


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["127.0.0.1", "--rate", "5000"]) == 2
    assert "rate 5000" in capsys.readouterr().err
    assert main(["127.0.0.1", "--size", "10"]) == 2
    assert main(["127.0.0.1:0"]) == 2
