"""The clients of the daemon's status socket (:mod:`manetd.daemon.status`: the contract):
send ``status\\n``, read one JSON object. :func:`query_status`,
:func:`async_query_status` and :func:`parse_answer` raise only
:class:`~manetd.daemon.status.StatusError`, whatever the answer holds (numbers too
large, nesting too deep, bytes that are not UTF-8, more than :data:`MAX_ANSWER_BYTES`).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import socket
import struct
import time
from pathlib import Path
from typing import Any

from manetd.daemon.status import StatusError

MAX_ANSWER_BYTES = 1 << 20
"""Longest answer a client accepts (bytes)."""
REQUEST = b"status\n"


MAX_ANSWER_DEPTH = 32
"""Deepest nesting of arrays and objects an answer may have (the daemon's is 4)."""
MAX_NUMBER_DIGITS = 20
"""Longest integer an answer may hold (digits; a 64-bit counter has at most 20)."""


class StatusAnswerError(StatusError):
    """The status socket answered, but not with a usable status object."""


def query_status(path: str | Path, timeout_s: float = 2.0) -> dict[str, Any]:
    """Ask the daemon at ``path`` for its status (blocking, at most ``timeout_s`` s in all).

    Raises :class:`StatusError` when the socket is missing, refuses, times out, or
    the answer is not one JSON object.
    """
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
    deadline = time.monotonic() + timeout_s
    chunks: list[bytes] = []
    size = 0
    try:
        # a blocking connect bounded by SO_SNDTIMEO: with the server's backlog full it
        # waits its turn in the kernel's queue (a socket timeout would fail at once)
        whole, frac = divmod(max(timeout_s, 1e-3), 1.0)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO,
                        struct.pack("ll", int(whole), int(frac * 1e6)))
        sock.connect(str(path))
        sock.settimeout(max(deadline - time.monotonic(), 1e-3))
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
    except (TimeoutError, BlockingIOError) as exc:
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
    """Decode one answer: a JSON object and a newline. Raises only
    :class:`StatusAnswerError`: truncated, not JSON, not an object, an integer longer
    than :data:`MAX_NUMBER_DIGITS` digits, nesting deeper than :data:`MAX_ANSWER_DEPTH`."""
    if not data.endswith(b"\n"):
        raise StatusAnswerError(f"{source}: truncated answer ({len(data)} bytes, no newline)")
    try:
        obj = json.loads(data, parse_int=_bounded_int)
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        raise StatusAnswerError(f"{source}: answer is not JSON: {exc}") from exc
    except RecursionError as exc:
        raise StatusAnswerError(f"{source}: answer nested deeper than {MAX_ANSWER_DEPTH}") from exc
    if not isinstance(obj, dict):
        raise StatusAnswerError(f"{source}: answer is not a JSON object")
    if _depth(obj) > MAX_ANSWER_DEPTH:
        raise StatusAnswerError(f"{source}: answer nested deeper than {MAX_ANSWER_DEPTH}")
    return obj


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_NUMBER_DIGITS:
        raise ValueError(f"an integer of {len(text)} digits (at most {MAX_NUMBER_DIGITS})")
    return int(text)


def _depth(obj: Any) -> int:
    """Nesting depth of decoded JSON (1 for a flat object), without recursion."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        item, d = stack.pop()
        deepest = max(deepest, d)
        if d > MAX_ANSWER_DEPTH:
            break
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else ()
        stack.extend((c, d + 1) for c in children if isinstance(c, dict | list))
    return deepest
