"""The daemon's status socket: a Unix stream server and its client.

Contract (the telemetry sender and ``manetd status`` use it): a client connects to
the socket (default ``/run/manetd/status.sock``), sends ``status\\n``; the server
answers one JSON object followed by ``\\n`` and closes the connection.

A slow or hostile client cannot hold the daemon: the request line is limited to
:data:`MAX_REQUEST_BYTES`, it must arrive within ``request_timeout_s``, the answer
must be taken within ``write_timeout_s``, and at most ``max_clients`` connections are
served at once (more are closed at once). Every refusal is counted by reason in
:attr:`StatusServer.rejected`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import socket
import stat
import time
from collections import Counter
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

MAX_REQUEST_BYTES = 64
"""Longest accepted request line (bytes, newline included)."""
MAX_ANSWER_BYTES = 1 << 20
"""Longest answer a client accepts (bytes)."""
REQUEST = b"status\n"


class StatusError(Exception):
    """The status socket could not be reached or answered wrongly."""


def _jsonable(value: Any) -> Any:
    """Replace non-finite floats (not JSON) by None, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        items = sorted(value) if isinstance(value, set | frozenset) else value
        return [_jsonable(v) for v in items]
    return value


def encode_answer(snapshot: Mapping[str, Any]) -> bytes:
    """One JSON object (non-finite floats as null) followed by a newline."""
    return json.dumps(_jsonable(snapshot), separators=(",", ":"), default=str).encode() + b"\n"


class StatusServer:
    """Serves ``snapshot()`` (a JSON-ready mapping) on a Unix stream socket at ``path``.

    ``request_timeout_s`` / ``write_timeout_s``: time (s) a client has to send its
    request / take the answer; ``max_clients``: concurrent connections served.
    """

    def __init__(
        self,
        path: str | Path,
        snapshot: Callable[[], Mapping[str, Any]],
        request_timeout_s: float = 1.0,
        write_timeout_s: float = 1.0,
        max_clients: int = 8,
        mode: int = 0o660,
    ) -> None:
        self.path = Path(path)
        self._snapshot = snapshot
        self.request_timeout_s = request_timeout_s
        self.write_timeout_s = write_timeout_s
        self.max_clients = max_clients
        self.mode = mode
        self._server: asyncio.Server | None = None
        self._clients: dict[asyncio.Task[None], asyncio.StreamWriter] = {}
        self.served = 0
        self.rejected: Counter[str] = Counter()

    async def start(self) -> None:
        """Bind and listen. A stale socket file left by a dead daemon is replaced;
        a live one (another daemon answers) or a :func:`socket_path_problem` is an error."""
        problem = socket_path_problem(self.path)
        if problem is not None:
            raise StatusError(problem)
        _remove_stale_socket(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._server = await asyncio.start_unix_server(
            self._on_client, path=str(self.path), limit=MAX_REQUEST_BYTES)
        os.chmod(self.path, self.mode)

    async def close(self) -> None:
        """Stop listening, drop the clients, remove the socket file; idempotent."""
        server, self._server = self._server, None
        if server is not None:
            server.close()
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
        # abort the clients' connections: their handlers end by themselves (a
        # cancelled handler task makes asyncio's stream callback log an error)
        for writer in list(self._clients.values()):
            writer.transport.abort()
        if self._clients:
            await asyncio.wait(list(self._clients), timeout=1.0)
        if server is not None:
            await server.wait_closed()

    async def _on_client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is None or len(self._clients) >= self.max_clients or self._server is None:
            self.rejected["too_many_clients"] += 1
            writer.close()
            return
        self._clients[task] = writer
        try:
            await self._serve(reader, writer)
        finally:
            self._clients.pop(task, None)
            writer.close()
            with contextlib.suppress(Exception):
                async with asyncio.timeout(self.write_timeout_s):
                    await writer.wait_closed()

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            async with asyncio.timeout(self.request_timeout_s):
                line = await reader.readline()
        except TimeoutError:
            self.rejected["request_timeout"] += 1
            return
        except (asyncio.LimitOverrunError, ValueError):
            self.rejected["request_too_long"] += 1
            return
        except OSError:
            self.rejected["connection_error"] += 1
            return
        if line.strip() != b"status":
            self.rejected["bad_request" if line else "empty_request"] += 1
            with contextlib.suppress(OSError):
                writer.write(encode_answer({"error": "send 'status\\n'"}))
            return
        try:
            answer = encode_answer(self._snapshot())
        except Exception as exc:  # a status bug must not break the socket
            self.rejected["snapshot_error"] += 1
            answer = encode_answer({"error": f"snapshot failed: {type(exc).__name__}"})
        try:
            writer.write(answer)
            async with asyncio.timeout(self.write_timeout_s):
                await writer.drain()
        except TimeoutError:
            self.rejected["write_timeout"] += 1
            writer.transport.abort()
            return
        except OSError:
            self.rejected["connection_error"] += 1
            return
        self.served += 1


MAX_SOCKET_PATH_BYTES = 107
"""Longest Unix socket path (``sun_path`` holds 108 bytes with the final NUL)."""


def socket_path_problem(path: Path) -> str | None:
    """Why :meth:`StatusServer.start` could not bind ``path``, found without touching
    it (``manetd check-config`` asks too): too long, not a socket, or a folder on
    the way that is not one. None when it can. Permissions are the daemon user's
    and not checked."""
    size = len(os.fsencode(path))
    if size > MAX_SOCKET_PATH_BYTES:
        return (f"{path}: {size} bytes, longer than a Unix socket path may be "
                f"({MAX_SOCKET_PATH_BYTES}); choose a shorter path")
    for p in (path, *path.parents):
        try:
            st = p.lstat() if p == path else p.stat()
        except (FileNotFoundError, NotADirectoryError):
            continue  # the daemon makes the missing folders; or a file on the way, found above
        except OSError as exc:
            return f"{p}: {exc.strerror}; choose another path"
        if p == path and not stat.S_ISSOCK(st.st_mode):
            return f"{path}: exists and is not a socket; remove it or choose another path"
        if p != path and not stat.S_ISDIR(st.st_mode):
            return f"{p}: is not a folder, the socket cannot be made under it; choose another path"
        return None
    return None


def _remove_stale_socket(path: Path) -> None:
    try:
        st = path.lstat()
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(st.st_mode):
        return  # refused by socket_path_problem
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    probe.settimeout(0.2)
    try:
        probe.connect(str(path))
    except OSError:
        path.unlink()  # nobody listens: left by a dead daemon
        return
    finally:
        probe.close()
    raise StatusError(f"{path}: another daemon is serving this socket; stop it or choose another path")


def query_status(path: str | Path, timeout_s: float = 2.0) -> dict[str, Any]:
    """Ask the daemon at ``path`` for its status (blocking, at most ``timeout_s`` s in all).

    Raises :class:`StatusError` when the socket is missing, refuses, times out, or
    the answer is not one JSON object.
    """
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
    sock.settimeout(timeout_s)
    deadline = time.monotonic() + timeout_s
    chunks: list[bytes] = []
    size = 0
    try:
        sock.connect(str(path))
        sock.sendall(REQUEST)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            sock.settimeout(left)  # the whole exchange, not each read, is bounded
            chunk = sock.recv(65536)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
            if size > MAX_ANSWER_BYTES:
                raise StatusError(f"{path}: answer longer than {MAX_ANSWER_BYTES} bytes")
    except FileNotFoundError as exc:
        raise StatusError(f"{path}: no status socket (is manetd running?)") from exc
    except ConnectionRefusedError as exc:
        raise StatusError(f"{path}: connection refused (daemon not running?)") from exc
    except TimeoutError as exc:
        raise StatusError(f"{path}: no answer within {timeout_s} s") from exc
    except OSError as exc:
        raise StatusError(f"{path}: {exc.strerror or exc}") from exc
    finally:
        sock.close()
    return parse_answer(b"".join(chunks), str(path))


async def async_query_status(path: str | Path, timeout_s: float = 2.0) -> dict[str, Any]:
    """:func:`query_status` for code running in an event loop."""
    try:
        async with asyncio.timeout(timeout_s):
            reader, writer = await asyncio.open_unix_connection(str(path))
    except FileNotFoundError as exc:
        raise StatusError(f"{path}: no status socket (is manetd running?)") from exc
    except (OSError, TimeoutError) as exc:
        raise StatusError(f"{path}: cannot connect: {exc}") from exc
    try:
        writer.write(REQUEST)
        async with asyncio.timeout(timeout_s):
            data = await _read_to_eof(reader)
    except (OSError, TimeoutError) as exc:
        raise StatusError(f"{path}: no answer within {timeout_s} s") from exc
    finally:
        writer.close()
        with contextlib.suppress(Exception):
            await writer.wait_closed()
    if len(data) > MAX_ANSWER_BYTES:
        raise StatusError(f"{path}: answer longer than {MAX_ANSWER_BYTES} bytes")
    return parse_answer(data, str(path))


async def _read_to_eof(reader: asyncio.StreamReader) -> bytes:
    chunks: list[bytes] = []
    size = 0
    while size <= MAX_ANSWER_BYTES:
        chunk = await reader.read(65536)
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    return b"".join(chunks)


def parse_answer(data: bytes, source: str = "status") -> dict[str, Any]:
    """Decode one answer: a JSON object and a newline."""
    if not data.endswith(b"\n"):
        raise StatusError(f"{source}: truncated answer ({len(data)} bytes, no newline)")
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StatusError(f"{source}: answer is not JSON: {exc}") from exc
    if not isinstance(obj, dict):
        raise StatusError(f"{source}: answer is not a JSON object")
    return obj
