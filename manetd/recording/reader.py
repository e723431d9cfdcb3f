"""A node's recording read back (:func:`read_recording`), damage named.

The file is read front to back (MCAP's stream reader, CRCs checked), so that a
file without its summary (a daemon killed, a host that lost power) is read as
far as it goes. Reading stops at the first record that is cut short or damaged;
every message before it is kept and :attr:`Recording.damage` says, naming the
file, at which byte and why. A file that is not a recording of ``manetd`` at all
raises :class:`RecordingError`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Channel, Footer, Message, Metadata
from mcap.stream_reader import CRCValidationError, StreamReader

from manetd.recording.schemas import METADATA

RECORD_SIZE_LIMIT = 64 << 20
"""The largest record read (bytes): a damaged length field is not an allocation."""


class RecordingError(Exception):
    """The file is not a readable recording (message names the file and why)."""


@dataclass
class Recording:
    """One file: its ``manetd`` metadata and its messages by topic, in file order
    (each ``(log_time_ns, message)``). ``complete``: the file ends with its footer.
    ``damage``: where reading stopped before the end, and why (None: it did not)."""

    path: Path
    meta: dict[str, str]
    messages: dict[str, list[tuple[int, dict[str, Any]]]] = field(default_factory=dict)
    complete: bool = False
    damage: str | None = None
    bad_messages: int = 0

    @property
    def node(self) -> str:
        return self.meta.get("node", "")

    def topic(self, name: str) -> list[tuple[int, dict[str, Any]]]:
        return self.messages.get(name, [])


class _Counting:
    """A binary file that knows how far it has been read."""

    def __init__(self, f: Any) -> None:
        self._f = f
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        b: bytes = self._f.read(n)
        self.pos += len(b)
        return b

    def readable(self) -> bool:
        return True


def read_recording(path: str | Path) -> Recording:
    """Read one recording file (see the module docstring)."""
    p = Path(path)
    try:
        f = open(p, "rb")  # noqa: SIM115
    except OSError as exc:
        raise RecordingError(f"{p}: cannot open: {exc.strerror or exc}") from exc
    with f:
        size = p.stat().st_size
        src = _Counting(f)
        reader = StreamReader(src, validate_crcs=True,  # type: ignore[arg-type]
                              record_size_limit=RECORD_SIZE_LIMIT)
        rec = Recording(p, {})
        channels: dict[int, str] = {}
        good_end = 0  # the end of the last record read whole (bytes)
        try:
            for r in reader.records:
                _take(rec, channels, r)
                good_end = src.pos
        except Exception as exc:  # McapError, struct.error, zstd and CRC errors
            if good_end == 0:
                raise RecordingError(f"{p}: not an MCAP recording ({_why(exc)})") from exc
            if src.pos >= size and not isinstance(exc, CRCValidationError):
                rec.damage = (f"{p}: cut short after byte {good_end} of {size}, before its footer "
                              f"(the recorder was killed, or the copy is incomplete); the "
                              f"{_count(rec)} messages before are kept")
            else:
                rec.damage = (f"{p}: damaged after byte {good_end} of {size} ({_why(exc)}); "
                              f"the {_count(rec)} messages before are kept")
    if not rec.meta:
        raise RecordingError(f"{p}: no '{METADATA}' metadata record: not a manetd recording")
    return rec


def _why(exc: Exception) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _count(rec: Recording) -> int:
    return sum(len(v) for v in rec.messages.values())


def _take(rec: Recording, channels: dict[int, str], r: Any) -> None:
    if isinstance(r, Channel):
        channels[r.id] = r.topic
    elif isinstance(r, Metadata) and r.name == METADATA and not rec.meta:
        rec.meta = dict(r.metadata)
    elif isinstance(r, Message):
        topic = channels.get(r.channel_id)
        try:
            data = json.loads(r.data)
        except ValueError:
            data = None
        if topic is None or not isinstance(data, dict):
            rec.bad_messages += 1
            return
        rec.messages.setdefault(topic, []).append((r.log_time, data))
    elif isinstance(r, Footer):
        rec.complete = True


def read_recordings(paths: Iterable[str | Path]) -> Iterator[Recording]:
    """Every file of ``paths``; a folder stands for the ``*.mcap`` files under it."""
    for p in expand(paths):
        yield read_recording(p)


def expand(paths: Iterable[str | Path]) -> Sequence[Path]:
    """Files of ``paths``, a folder giving the ``*.mcap`` files under it in path order."""
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        out.extend(sorted(p.rglob("*.mcap")) if p.is_dir() else [p])
    return out
