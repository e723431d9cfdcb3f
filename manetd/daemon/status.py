"""The daemon's status socket: the contract and its Unix stream server.

Contract (the telemetry sender and ``manetd status`` use it): a client connects to
the socket (default ``/run/manetd/status.sock``), sends ``status\\n``; the server
answers one JSON object followed by ``\\n`` and closes the connection.

A slow or hostile client cannot hold the daemon, nor a crowd of them starve a
genuine poll or delay the control tick (:class:`StatusServer`): the request line is
limited to :data:`MAX_REQUEST_BYTES`, it must arrive within ``request_timeout_s``,
the answer must be taken within ``write_timeout_s``, at most ``max_clients``
connections hold a slot (the oldest silent one makes room for a newcomer), accepts
are paced, and the answer is built at most once per control tick. Every refusal is
counted by reason in :attr:`StatusServer.rejected`.

The clients (:mod:`manetd.daemon.status_query`: ``query_status``,
``async_query_status``, ``parse_answer``) raise only :class:`StatusError`, whatever the
answer holds (numbers too large, nesting too deep, bytes that are not UTF-8).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import socket
import stat
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULT_STATUS_SOCKET = "/run/manetd/status.sock"
"""Where the daemon serves its status (``status.socket``) and its clients ask."""
MAX_REQUEST_BYTES = 64
"""Longest accepted request line (bytes, newline included)."""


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


@dataclass(eq=False)
class _Client:
    """One accepted connection: what it sent so far, or what is left to send it."""

    sock: socket.socket
    since_s: float
    request: bytes = b""
    pending: memoryview | None = None  # answer not yet taken (writing), None while reading
    counts_as_served: bool = False
    timer: asyncio.TimerHandle | None = None


class StatusServer:
    """Serves ``snapshot()`` (a JSON-ready mapping) on a Unix stream socket at ``path``.

    It cannot be monopolised, and it cannot delay the event loop's other work (the
    control tick) by more than a few short callbacks:

    - ``max_clients`` slots. A connection that has not sent its request yet is
      *silent*; when every slot is taken, the oldest silent client is dropped
      (``silent_dropped``) to make room, so silent clients that reconnect at once
      only push each other out. A client that asked is never dropped for another;
      with every slot writing, a newcomer is refused (``too_many_clients``).
    - A request that is already there when the connection is accepted (as from
      every genuine client) is answered at once, in the same callback.
    - Time limits per client: ``request_timeout_s`` (s) to send the request,
      ``write_timeout_s`` (s) to take the answer.
    - Connections are accepted at most ``accepts_per_wake`` per loop wake-up and
      ``max_accepts_per_s`` per second (further ones wait in the kernel's backlog),
      so a connect/close flood costs the loop a bounded share of its time.
    - The answer is encoded once per ``version()`` (the daemon passes its count of
      finished ticks: at most one snapshot per tick, whatever the number of
      requests); without ``version`` it is built for every request.

    Every refusal is counted by reason in :attr:`rejected`.
    """

    def __init__(
        self,
        path: str | Path,
        snapshot: Callable[[], Mapping[str, Any]],
        request_timeout_s: float = 1.0,
        write_timeout_s: float = 1.0,
        max_clients: int = 8,
        mode: int = 0o660,
        *,
        version: Callable[[], int] | None = None,
        accepts_per_wake: int = 4,
        max_accepts_per_s: float = 1000.0,
    ) -> None:
        self.path = Path(path)
        self._snapshot = snapshot
        self._version = version
        self.request_timeout_s = request_timeout_s
        self.write_timeout_s = write_timeout_s
        self.max_clients = max_clients
        self.mode = mode
        self.accepts_per_wake = accepts_per_wake
        self.max_accepts_per_s = max_accepts_per_s
        self._listener: socket.socket | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._clients: dict[socket.socket, _Client] = {}  # in arrival order
        self._tokens = float(accepts_per_wake)
        self._tokens_at_s = 0.0
        self._resume: asyncio.TimerHandle | None = None
        self._cached: tuple[int, bytes] | None = None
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
        lsock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        try:
            lsock.bind(str(self.path))
            os.chmod(self.path, self.mode)
            lsock.listen(max(16, 4 * self.max_clients))
            lsock.setblocking(False)
        except OSError as exc:
            lsock.close()
            raise StatusError(f"{self.path}: cannot listen: {exc.strerror or exc}") from exc
        self._loop = asyncio.get_running_loop()
        self._listener = lsock
        self._tokens_at_s = self._loop.time()
        self._loop.add_reader(lsock, self._on_acceptable)

    async def close(self) -> None:
        """Stop listening, drop the clients, remove the socket file; idempotent."""
        lsock, self._listener = self._listener, None
        if self._resume is not None:
            self._resume.cancel()
            self._resume = None
        if lsock is not None and self._loop is not None:
            self._loop.remove_reader(lsock)
            lsock.close()
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
        for c in list(self._clients.values()):
            self._drop(c)

    # -- accepting ---------------------------------------------------------------------

    def _on_acceptable(self) -> None:
        loop, lsock = self._loop, self._listener
        if loop is None or lsock is None:
            return
        now = loop.time()
        self._tokens = min(float(self.accepts_per_wake),
                           self._tokens + (now - self._tokens_at_s) * self.max_accepts_per_s)
        self._tokens_at_s = now
        for _ in range(self.accepts_per_wake):
            if self._tokens < 1.0:
                loop.remove_reader(lsock)  # the rest waits in the backlog
                self._resume = loop.call_later((1.0 - self._tokens) / self.max_accepts_per_s,
                                               self._resume_accepting)
                return
            try:
                sock, _ = lsock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.rejected["accept_error"] += 1
                return
            self._tokens -= 1.0
            self._admit(sock, now)

    def _resume_accepting(self) -> None:
        self._resume = None
        if self._loop is not None and self._listener is not None:
            self._loop.add_reader(self._listener, self._on_acceptable)

    def _admit(self, sock: socket.socket, now: float) -> None:
        assert self._loop is not None
        sock.setblocking(False)
        if len(self._clients) >= self.max_clients:
            silent = next((c for c in self._clients.values() if c.pending is None), None)
            if silent is None:
                self.rejected["too_many_clients"] += 1
                sock.close()
                return
            self.rejected["silent_dropped"] += 1
            self._drop(silent)
        c = _Client(sock, now)
        self._clients[sock] = c
        c.timer = self._loop.call_later(self.request_timeout_s, self._timed_out, c, "request_timeout")
        self._loop.add_reader(sock, self._on_readable, c)
        self._on_readable(c)  # a genuine client's request is usually there already

    # -- one client --------------------------------------------------------------------

    def _on_readable(self, c: _Client) -> None:
        if c.pending is not None or c.sock not in self._clients:
            return
        try:
            data = c.sock.recv(MAX_REQUEST_BYTES + 1 - len(c.request))
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._refuse(c, "connection_error")
            return
        if not data:
            self._refuse(c, "bad_request" if c.request else "empty_request")
            return
        c.request += data
        line, newline, _ = c.request.partition(b"\n")
        if not newline:
            if len(c.request) >= MAX_REQUEST_BYTES:
                self._refuse(c, "request_too_long")
            return
        if len(line) + 1 > MAX_REQUEST_BYTES:
            self._refuse(c, "request_too_long")
        elif line.strip() != b"status":
            self.rejected["bad_request"] += 1
            self._answer(c, encode_answer({"error": "send 'status\\n'"}), served=False)
        else:
            self._answer(c, self._status_answer(), served=True)

    def _status_answer(self) -> bytes:
        version = self._version() if self._version is not None else None
        if version is not None and self._cached is not None and self._cached[0] == version:
            return self._cached[1]
        try:
            answer = encode_answer(self._snapshot())
        except Exception as exc:  # a status bug must not break the socket
            self.rejected["snapshot_error"] += 1
            return encode_answer({"error": f"snapshot failed: {type(exc).__name__}"})
        if version is not None:
            self._cached = (version, answer)
        return answer

    def _answer(self, c: _Client, answer: bytes, served: bool) -> None:
        assert self._loop is not None
        self._loop.remove_reader(c.sock)
        if c.timer is not None:
            c.timer.cancel()
        c.pending = memoryview(answer)
        c.counts_as_served = served
        c.timer = self._loop.call_later(self.write_timeout_s, self._timed_out, c, "write_timeout")
        if self._on_writable(c):
            self._loop.add_writer(c.sock, self._on_writable, c)

    def _on_writable(self, c: _Client) -> bool:
        """Send what the socket takes; True while some of the answer is left."""
        assert c.pending is not None
        try:
            sent = c.sock.send(c.pending)
        except (BlockingIOError, InterruptedError):
            return True
        except OSError:
            self._refuse(c, "connection_error")
            return False
        c.pending = c.pending[sent:]
        if len(c.pending):
            return True
        if c.counts_as_served:
            self.served += 1
        self._drop(c)
        return False

    def _timed_out(self, c: _Client, reason: str) -> None:
        c.timer = None
        self._refuse(c, reason)

    def _refuse(self, c: _Client, reason: str) -> None:
        self.rejected[reason] += 1
        self._drop(c)

    def _drop(self, c: _Client) -> None:
        if self._clients.pop(c.sock, None) is None:
            return
        if c.timer is not None:
            c.timer.cancel()
        if self._loop is not None:
            self._loop.remove_reader(c.sock)
            self._loop.remove_writer(c.sock)
        c.sock.close()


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
