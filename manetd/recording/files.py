"""One node's recording files: MCAP, rotated, bounded, checked for free space.

:class:`RecordingFiles` is used by one thread (the recorder's writer). Files are
named ``NODE-YYYYmmddTHHMMSSZ-SESSION-NNNN.mcap`` (UTC time the file was begun,
``SESSION`` a random id per daemon start, ``NNNN`` the file's number in it), so
that their names sort in time order. A file is written where it stays (no rename):
what reached it before a crash is readable.

- Messages go into zstd-compressed MCAP chunks; :meth:`RecordingFiles.flush` ends
  the chunk in hand and hands it to the kernel, so a process killed (SIGKILL)
  loses only what came after the last flush. The recorder flushes every
  ``flush_interval_s`` (<= 1 s).
- Rotation: the file in hand is finished (summary and footer) and the next begun
  once it holds ``max_file_bytes`` or spans ``max_file_s``.
- ``max_total_bytes``: after each rotation the oldest of this node's files in the
  folder are deleted while all of them together take more (never the file in hand).
- ``min_free_bytes``: checked before a file is begun and at every flush; below it
  the file in hand is finished, recording stops and an error is logged once; it is
  checked again every :data:`RETRY_S` and recording resumes in a new file.
- A write that fails (``OSError``: full disk, read-only or missing folder, I/O
  error) stops recording the same way, logged with the file's path. Nothing is
  raised to the caller: the daemon's control never depends on its recording.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from manetd.recording.schemas import CHANNELS, METADATA, PROFILE
from manetd.recording.section import RecordingSection

log = logging.getLogger("manetd.recording")

RETRY_S = 10.0
"""After recording stopped (free space, a failed write), the next try is this late (s)."""
LIBRARY = "manetd"


def free_bytes(path: str) -> int:
    """Bytes an unprivileged process may still write on the file system of ``path``."""
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize


def node_files(folder: Path, node: str) -> list[Path]:
    """This node's recording files in ``folder``, oldest first."""
    return sorted(p for p in folder.glob(f"{node}-*.mcap") if p.is_file())


class _File:
    """One open MCAP file with the channels of :data:`CHANNELS` registered."""

    def __init__(self, path: Path, metadata: Mapping[str, str], opened_mono_s: float,
                 channels: Mapping[str, Mapping[str, Any]]) -> None:
        self.path = path
        self.stream: IO[bytes] = open(path, "xb")  # noqa: SIM115 (closed by finish)
        try:
            self.writer = Writer(self.stream, compression=CompressionType.ZSTD,
                                 chunk_size=1 << 30)  # chunks end at flush(), not by size
            self.writer.start(profile=PROFILE, library=LIBRARY)
            self.writer.add_metadata(METADATA, dict(metadata))
            self.channels: dict[str, int] = {}
            for topic, schema in channels.items():
                sid = self.writer.register_schema(schema["title"], SchemaEncoding.JSONSchema,
                                                  json.dumps(schema).encode())
                self.channels[topic] = self.writer.register_channel(topic, MessageEncoding.JSON, sid)
        except BaseException:
            self.stream.close()
            raise
        self.opened_mono_s = opened_mono_s
        self.messages = 0

    def add(self, topic: str, log_time_ns: int, data: bytes) -> None:
        self.writer.add_message(self.channels[topic], log_time_ns, data, log_time_ns, self.messages)
        self.messages += 1

    def flush(self) -> None:
        # mcap 1.2's Writer ends a chunk only by size or at finish(); its own chunk
        # end (name-mangled, mcap pinned ==1.2.*) puts what we have on disk now
        self.writer._Writer__finalize_chunk()  # type: ignore[attr-defined]
        self.stream.flush()

    @property
    def size(self) -> int:
        return self.stream.tell()

    def finish(self) -> None:
        try:
            self.writer.finish()  # type: ignore[no-untyped-call]
        finally:
            self.stream.close()


class RecordingFiles:
    """The recording of node ``node`` under ``cfg`` (see the module docstring).

    ``metadata``: the ``manetd`` metadata record each file begins with (the
    session id is added). ``clock`` (monotonic, s), ``free`` (free bytes of a
    folder) and ``wall`` (UTC now) are replaceable for tests. ``channels``: topic ->
    JSON schema of the messages (default: a daemon's, :data:`CHANNELS`).
    """

    def __init__(self, cfg: RecordingSection, node: str, metadata: Mapping[str, str], session: str,
                 clock: Callable[[], float] = time.monotonic,
                 free: Callable[[str], int] = free_bytes,
                 wall: Callable[[], datetime] = lambda: datetime.now(UTC),
                 channels: Mapping[str, Mapping[str, Any]] = CHANNELS) -> None:
        self.cfg = cfg
        self.node = node
        self.session = session
        self.metadata = {**metadata, "session": session}
        self.folder = Path(cfg.dir)
        self._clock, self._free, self._wall = clock, free, wall
        self.channels = channels
        self._file: _File | None = None
        self._index = 0
        self._retry_at = -1.0
        self.state = "starting"
        """``recording``, or why not (``stopped: ...``), for the status."""
        self.files_begun = 0
        self.files_deleted = 0
        self.messages = 0
        self.lost_messages = 0
        self.failures = 0

    @property
    def current(self) -> Path | None:
        return self._file.path if self._file is not None else None

    def open(self) -> None:
        """Make the folder and begin the first file (or say why not)."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self._stop(f"cannot make the folder {self.folder}: {exc.strerror or exc}")
            return
        self._begin()

    def _begin(self) -> None:
        now = self._clock()
        try:
            free = self._free(str(self.folder))
        except OSError as exc:
            self._stop(f"cannot read the free space of {self.folder}: {exc.strerror or exc}")
            return
        if free < self.cfg.min_free_bytes:
            self._stop(f"{free} bytes free in {self.folder}, below recording.min_free_bytes "
                       f"{self.cfg.min_free_bytes}")
            return
        self._index += 1
        stamp = self._wall().strftime("%Y%m%dT%H%M%SZ")
        path = self.folder / f"{self.node}-{stamp}-{self.session}-{self._index:04d}.mcap"
        try:
            self._file = _File(path, {**self.metadata, "file_index": str(self._index)}, now,
                               self.channels)
        except OSError as exc:
            self._stop(f"cannot create {path}: {exc.strerror or exc}")
            return
        self.files_begun += 1
        if self.state != "recording":
            log.info("recording to %s", path)
        self.state = "recording"
        self._prune()

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Add one message (JSON bytes) on ``topic``; counted as lost while stopped."""
        f = self._file
        if f is None:
            self.lost_messages += 1
            return
        try:
            f.add(topic, log_time_ns, data)
            self.messages += 1
        except OSError as exc:
            self.lost_messages += 1
            self._fail(f"writing {f.path}: {exc.strerror or exc}")

    def flush(self) -> None:
        """Put the chunk in hand on disk; rotate, check free space, or retry after a stop."""
        f = self._file
        now = self._clock()
        if f is None:
            if self.state != "closed" and self._retry_at >= 0 and now >= self._retry_at:
                self._begin()
            return
        try:
            f.flush()
            free = self._free(str(self.folder))
        except OSError as exc:
            self._fail(f"writing {f.path}: {exc.strerror or exc}")
            return
        if free < self.cfg.min_free_bytes:
            self._end_file()
            self._stop(f"{free} bytes free in {self.folder}, below recording.min_free_bytes "
                       f"{self.cfg.min_free_bytes}")
        elif f.size >= self.cfg.max_file_bytes or now - f.opened_mono_s >= self.cfg.max_file_s:
            self._end_file()
            self._begin()

    def close(self) -> None:
        """Finish the file in hand (summary and footer); nothing more is written."""
        self._end_file()
        self.state = "closed"

    def _end_file(self) -> None:
        f, self._file = self._file, None
        if f is None:
            return
        try:
            f.finish()
        except OSError as exc:
            self.failures += 1
            log.error("recording: finishing %s: %s (what was flushed before is kept)",
                      f.path, exc.strerror or exc)

    def _fail(self, why: str) -> None:
        self.failures += 1
        f, self._file = self._file, None
        if f is not None:
            with contextlib.suppress(OSError):
                f.stream.close()
        self._stop(why)

    def _stop(self, why: str) -> None:
        state = f"stopped: {why}"
        if state != self.state:
            log.error("recording %s (retrying every %.0f s; control goes on)", state, RETRY_S)
        self.state = state
        self._retry_at = self._clock() + RETRY_S

    def _prune(self) -> None:
        files = node_files(self.folder, self.node)
        sizes = {}
        for p in files:
            try:
                sizes[p] = p.stat().st_size
            except OSError:
                continue
        total = sum(sizes.values())
        current = self.current
        for p in files:
            if total <= self.cfg.max_total_bytes:
                break
            if p == current or p not in sizes:
                continue
            try:
                p.unlink()
            except OSError as exc:
                log.warning("recording: cannot delete %s to stay within max_total_bytes: %s",
                            p, exc.strerror or exc)
                continue
            total -= sizes[p]
            self.files_deleted += 1
            log.info("recording: deleted %s (this node's recordings above max_total_bytes %d)",
                     p, self.cfg.max_total_bytes)

    def snapshot(self) -> dict[str, Any]:
        return {"state": self.state, "file": str(self.current) if self.current else None,
                "file_bytes": self._file.size if self._file is not None else 0,
                "files_begun": self.files_begun, "files_deleted": self.files_deleted,
                "messages": self.messages, "lost_messages": self.lost_messages,
                "failures": self.failures}
