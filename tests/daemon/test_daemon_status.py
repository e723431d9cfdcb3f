"""The status socket: one JSON answer per request; slow, hostile and many clients
are cut off and counted without holding the event loop."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import socket
from pathlib import Path
from typing import Any

import pytest

from manetd.daemon.status import MAX_REQUEST_BYTES, StatusError, StatusServer
from manetd.daemon.status_query import async_query_status, parse_answer, query_status


async def _raw(path: Path, data: bytes) -> bytes:
    """Send ``data``, read to the end; a connection the server cut (reset, or closed
    before the request went out) reads as b""."""
    reader, writer = await asyncio.open_unix_connection(str(path))
    try:
        writer.write(data)
        await writer.drain()
        return await reader.read()
    except (ConnectionResetError, BrokenPipeError):
        return b""
    finally:
        writer.close()
        with contextlib.suppress(ConnectionResetError, BrokenPipeError):
            await writer.wait_closed()


async def _heartbeat(stop: asyncio.Event, beats: list[float]) -> None:
    loop = asyncio.get_running_loop()
    while not stop.is_set():
        beats.append(loop.time())
        await asyncio.sleep(0.01)


async def test_answers_one_json_object_then_closes(short_tmp: Path) -> None:
    snap: dict[str, Any] = {"pose": {"x_m": 1.5, "y_m": -2.0, "theta_rad": 0.1}, "role": "on_path",
                            "bad": float("nan"), "far": float("inf"), "set": frozenset({"b", "a"})}
    srv = StatusServer(short_tmp / "s.sock", lambda: snap)
    await srv.start()
    try:
        raw = await _raw(srv.path, b"status\n")
        assert raw.endswith(b"\n") and raw.count(b"\n") == 1
        obj = json.loads(raw)
        assert obj["pose"] == {"x_m": 1.5, "y_m": -2.0, "theta_rad": 0.1}
        assert obj["bad"] is None and obj["far"] is None and obj["set"] == ["a", "b"]
        assert await async_query_status(srv.path) == obj
        assert await asyncio.to_thread(query_status, srv.path) == obj
        assert srv.served == 3
        assert oct(srv.path.stat().st_mode & 0o777) == oct(0o660)
    finally:
        await srv.close()
        await srv.close()
    assert not srv.path.exists()


async def test_hostile_requests_are_refused_and_counted(short_tmp: Path) -> None:
    srv = StatusServer(short_tmp / "s.sock", lambda: {"ok": True}, request_timeout_s=0.2)
    await srv.start()
    try:
        assert json.loads(await _raw(srv.path, b"gimme\n"))["error"].startswith("send 'status")
        assert await _raw(srv.path, b"s" * (MAX_REQUEST_BYTES * 4) + b"\n") == b""
        assert await _raw(srv.path, b"") == b""  # connect, send nothing, wait: timed out
        assert await _raw(srv.path, b"\xff\xfe\n") != b""
        assert srv.rejected == {"bad_request": 2, "request_too_long": 1, "request_timeout": 1}
        assert srv.served == 0
        assert json.loads(await _raw(srv.path, b"status\n")) == {"ok": True}  # still serving
    finally:
        await srv.close()


async def test_slow_clients_do_not_hold_the_loop(short_tmp: Path) -> None:
    big = {"blob": "x" * (1 << 20)}  # 1 MB: more than the socket buffers hold
    srv = StatusServer(short_tmp / "s.sock", lambda: big, request_timeout_s=0.3, write_timeout_s=0.3,
                       max_clients=2)
    await srv.start()
    stop = asyncio.Event()
    beats: list[float] = []
    hb = asyncio.create_task(_heartbeat(stop, beats))
    socks = []
    try:
        # two clients that ask and never read, a third one over the limit
        for _ in range(2):
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.setblocking(False)
            await asyncio.get_running_loop().sock_connect(s, str(srv.path))
            s.send(b"status\n")
            socks.append(s)
        await asyncio.sleep(0.05)
        assert await _raw(srv.path, b"status\n") == b""  # refused: too many clients
        while srv.rejected["write_timeout"] < 2:
            await asyncio.sleep(0.05)
    finally:
        stop.set()
        await hb
        for s in socks:
            s.close()
        await srv.close()
    assert srv.rejected["too_many_clients"] == 1
    gaps = [b - a for a, b in itertools.pairwise(beats)]
    assert max(gaps) < 0.15  # the loop kept running all along


async def test_a_failing_snapshot_answers_an_error(short_tmp: Path) -> None:
    def boom() -> dict[str, Any]:
        raise RuntimeError("bug")

    srv = StatusServer(short_tmp / "s.sock", boom)
    await srv.start()
    try:
        assert json.loads(await _raw(srv.path, b"status\n")) == {"error": "snapshot failed: RuntimeError"}
        assert srv.rejected["snapshot_error"] == 1
    finally:
        await srv.close()


async def test_stale_socket_replaced_live_one_or_other_file_refused(short_tmp: Path) -> None:
    path = short_tmp / "s.sock"
    dead = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    dead.bind(str(path))
    dead.close()  # the file stays, nobody listens
    first = StatusServer(path, lambda: {"n": 1})
    await first.start()
    try:
        assert (await async_query_status(path))["n"] == 1
        second = StatusServer(path, lambda: {"n": 2})
        with pytest.raises(StatusError, match="another daemon"):
            await second.start()
        assert (await async_query_status(path))["n"] == 1
    finally:
        await first.close()
    other = short_tmp / "plain"
    other.write_text("not a socket")
    with pytest.raises(StatusError, match="not a socket"):
        await StatusServer(other, dict).start()
    assert other.read_text() == "not a socket"


def test_client_errors(short_tmp: Path) -> None:
    with pytest.raises(StatusError, match="no status socket"):
        query_status(short_tmp / "missing.sock", 0.5)
    with pytest.raises(StatusError, match="truncated"):
        parse_answer(b'{"a": 1}')
    with pytest.raises(StatusError, match="not JSON"):
        parse_answer(b"{nope\n")
    with pytest.raises(StatusError, match="not a JSON object"):
        parse_answer(b"[1, 2]\n")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(short_tmp / "mute.sock"))
    listener.listen(1)
    try:
        with pytest.raises(StatusError, match="no answer within"):
            query_status(short_tmp / "mute.sock", 0.2)  # accepts (backlog), never answers
    finally:
        listener.close()
