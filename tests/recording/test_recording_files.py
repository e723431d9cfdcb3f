"""Recording files: rotation at the size limit, the total limit, free space and
write failures, and a recording read back after damage (``manetd.recording``)."""

from __future__ import annotations

import json
import logging
import os
import random
from pathlib import Path

import pytest

from manetd.recording.files import RETRY_S, RecordingFiles, node_files
from manetd.recording.reader import RecordingError, read_recording
from manetd.recording.schemas import STATE
from manetd.recording.section import RecordingSection

META = {"node": "r1", "kind": "robot", "base": "base", "agent": "agent"}


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _message(i: int, rng: random.Random) -> bytes:
    # poorly compressible: a chunk grows about as its messages
    return json.dumps({"t_mono_s": i * 0.05, "tick": i, "noise": rng.getrandbits(256)}).encode()


def _write(files: RecordingFiles, clock: Clock, n: int, flush_every: int = 10, start: int = 0) -> None:
    rng = random.Random(start)
    for i in range(start, start + n):
        clock.t = i * 0.05
        files.write(STATE, 1_000_000_000 + i * 50_000_000, _message(i, rng))
        if (i + 1) % flush_every == 0:
            files.flush()


def _ticks(paths: list[Path]) -> list[int]:
    return [m["tick"] for p in paths for _, m in read_recording(p).topic(STATE)]


def test_rotation_at_the_size_limit_loses_nothing(tmp_path: Path) -> None:
    cfg = RecordingSection(dir=str(tmp_path), max_file_bytes=64 << 10, max_total_bytes=1 << 30)
    clock = Clock()
    files = RecordingFiles(cfg, "r1", META, "s1", clock=clock)
    files.open()
    _write(files, clock, 3000)
    files.close()
    paths = node_files(tmp_path, "r1")
    assert len(paths) >= 4, [p.stat().st_size for p in paths]
    assert files.files_begun == len(paths)
    # each file closes at the first flush past the limit, then gets its summary
    # (indexes of its chunks: here one per 10 messages, so about a sixth of it)
    assert all(p.stat().st_size <= 1.25 * (64 << 10) for p in paths)
    assert all(p.stat().st_size >= (64 << 10) for p in paths[:-1])
    # every file finished, each begins with the metadata, and the ticks run on
    recs = [read_recording(p) for p in paths]
    assert all(r.complete and r.damage is None for r in recs)
    assert [r.meta["file_index"] for r in recs] == [str(i + 1) for i in range(len(paths))]
    assert all(r.meta["session"] == "s1" and r.meta["node"] == "r1" for r in recs)
    assert _ticks(paths) == list(range(3000))


def test_the_oldest_files_go_when_all_take_more_than_the_total(tmp_path: Path) -> None:
    other = tmp_path / "r2-20260101T000000Z-x-0001.mcap"  # another node's: never touched
    other.write_bytes(b"x" * 100_000)
    cfg = RecordingSection(dir=str(tmp_path), max_file_bytes=64 << 10, max_total_bytes=200 << 10)
    clock = Clock()
    files = RecordingFiles(cfg, "r1", META, "s1", clock=clock)
    files.open()
    _write(files, clock, 6000)
    files.close()
    paths = node_files(tmp_path, "r1")
    assert files.files_deleted >= 3
    # after the last rotation: within the total, plus the file begun then
    assert sum(p.stat().st_size for p in paths[:-1]) <= 200 << 10
    ticks = _ticks(paths)
    assert ticks == list(range(ticks[0], 6000)), "the newest are kept, in order"
    assert other.exists()


def test_low_free_space_stops_recording_with_an_error_then_resumes(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    free = {"bytes": 10 << 30}
    cfg = RecordingSection(dir=str(tmp_path), min_free_bytes=1 << 30)
    clock = Clock()
    files = RecordingFiles(cfg, "r1", META, "s1", clock=clock, free=lambda _p: free["bytes"])
    files.open()
    _write(files, clock, 100)
    free["bytes"] = 100 << 20
    with caplog.at_level(logging.ERROR, logger="manetd.recording"):
        _write(files, clock, 100, start=100)  # the next flush sees it: stops
    assert files.state.startswith("stopped: ") and "recording.min_free_bytes" in files.state
    assert str(tmp_path) in files.state
    assert sum("min_free_bytes" in r.getMessage() for r in caplog.records) == 1, "logged once"
    assert files.lost_messages == 90
    first = node_files(tmp_path, "r1")
    assert len(first) == 1 and read_recording(first[0]).complete
    assert _ticks(first) == list(range(110))
    # space again: the next try after RETRY_S begins a new file
    free["bytes"] = 10 << 30
    start = int((clock.t + RETRY_S) / 0.05) + 1
    _write(files, clock, 50, start=start)
    files.close()
    assert files.files_begun == 2
    paths = node_files(tmp_path, "r1")
    assert len(paths) == 2 and _ticks(paths[1:])[0] > 110


def test_a_folder_that_cannot_be_made_stops_recording_and_raises_nothing(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    files = RecordingFiles(RecordingSection(dir=str(blocker / "rec")), "r1", META, "s1")
    files.open()
    assert files.state.startswith("stopped: cannot make the folder ") and str(blocker) in files.state
    files.write(STATE, 1, b"{}")
    files.flush()
    files.close()
    assert files.lost_messages == 1


def _recording(tmp_path: Path, n: int = 400) -> tuple[Path, list[int]]:
    cfg = RecordingSection(dir=str(tmp_path / "rec"))
    clock = Clock()
    files = RecordingFiles(cfg, "r1", META, "s1", clock=clock)
    files.open()
    _write(files, clock, n)
    files.close()
    [path] = node_files(tmp_path / "rec", "r1")
    return path, _ticks([path])


def test_a_file_cut_short_keeps_every_message_before_the_cut(tmp_path: Path) -> None:
    path, ticks = _recording(tmp_path)
    data = path.read_bytes()
    kept_before = -1
    for frac in (0.2, 0.5, 0.8, 0.999):
        cut = tmp_path / f"cut-{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        rec = read_recording(cut)
        got = [m["tick"] for _, m in rec.topic(STATE)]
        assert got == ticks[: len(got)], "a prefix, in order"
        assert len(got) >= kept_before and len(got) >= int(frac * len(ticks)) - 20
        kept_before = len(got)
        assert not rec.complete
        assert rec.damage is not None and str(cut) in rec.damage and "cut short" in rec.damage


def test_a_damaged_chunk_is_named_and_nothing_before_it_lost(tmp_path: Path) -> None:
    path, ticks = _recording(tmp_path)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    rec = read_recording(bad)
    got = [m["tick"] for _, m in rec.topic(STATE)]
    assert got == ticks[: len(got)] and len(got) >= len(ticks) // 2 - 20
    assert rec.damage is not None and str(bad) in rec.damage and "damaged after byte" in rec.damage


def test_a_file_that_is_no_recording_is_refused_by_name(tmp_path: Path) -> None:
    for name, content in (("empty.mcap", b""), ("text.mcap", b"hello world, not mcap"),
                          ("random.mcap", os.urandom(4096))):
        p = tmp_path / name
        p.write_bytes(content)
        with pytest.raises(RecordingError, match=str(p)):
            read_recording(p)
    with pytest.raises(RecordingError, match="cannot open"):
        read_recording(tmp_path / "missing.mcap")
