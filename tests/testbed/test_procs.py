"""Managed processes: pids recorded while they run, stops by pid, and the difference
between a planned stop, an injected SIGKILL and a crash."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

from manetd.testbed.netns import RunRecord
from manetd.testbed.procs import ManagedProcess

SLEEP = [sys.executable, "-c", "import time; time.sleep(30)"]
IGNORE_TERM = [sys.executable, "-c",
               "import signal, sys, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
               "print('ready', flush=True); time.sleep(30)"]


def _proc(tmp_path: Path, cmd: list[str], **kw: float) -> ManagedProcess:
    rec = RunRecord(path=tmp_path / "rec.json")
    rec.save()
    return ManagedProcess(name="p", cmd=cmd, log_path=tmp_path / "p.log", record=rec, **kw)


def test_pid_recorded_while_running_and_planned_stop_is_no_crash(tmp_path: Path) -> None:
    p = _proc(tmp_path, SLEEP)
    p.start()
    try:
        assert p.alive and RunRecord.load(tmp_path / "rec.json").pids == [p.pid]
    finally:
        ex = p.stop()
    assert ex is not None and ex.sent_signal == signal.SIGTERM and not ex.crash
    assert RunRecord.load(tmp_path / "rec.json").pids == []
    assert not p.alive and p.stop() is None  # idempotent


def test_sigkill_injection_and_restart(tmp_path: Path) -> None:
    p = _proc(tmp_path, SLEEP)
    p.start()
    first = p.pid
    try:
        ex = p.kill()
        assert ex is not None and ex.returncode == -signal.SIGKILL and not ex.crash
        p.start()
        assert p.alive and p.pid != first and p.starts == 2
        assert p.started_pids == [first, p.pid]
    finally:
        p.stop()


def test_exit_nobody_asked_for_is_a_crash(tmp_path: Path) -> None:
    p = _proc(tmp_path, [sys.executable, "-c", "raise SystemExit(3)"])
    p.start()
    assert p.proc is not None
    p.proc.wait()
    ex = p.poll()
    assert ex is not None and ex.returncode == 3 and ex.crash
    assert p.poll() is None  # collected once
    assert RunRecord.load(tmp_path / "rec.json").pids == []


def test_hang_on_sigterm_is_killed_and_counts_as_a_crash(tmp_path: Path) -> None:
    p = _proc(tmp_path, IGNORE_TERM, stop_grace_s=0.5)
    p.start()
    try:
        # wait until the handler is installed (the child says so), not for a guessed time
        deadline = 100
        while "\nready" not in p.log_tail() and deadline:
            assert p.proc is not None
            try:
                p.proc.wait(timeout=0.1)
            except subprocess.TimeoutExpired:
                deadline -= 1
    finally:
        ex = p.stop()
    assert ex is not None and ex.returncode == -signal.SIGKILL and ex.crash


def test_stop_post_runs_after_every_end_before_a_restart(tmp_path: Path) -> None:
    # as systemd's ExecStopPost=: after a SIGKILL, a crash and a planned stop alike;
    # the process starts again only once it is done, and nothing of it is left
    mark = tmp_path / "ends"
    post = [sys.executable, "-c",
            f"import time; time.sleep(0.3); open({str(mark)!r}, 'a').write('x')"]
    p = _proc(tmp_path, SLEEP)
    p.stop_post = post
    p.start()
    try:
        p.kill()
        assert p.post_running and p.post is not None
        assert p.post.pid in RunRecord.load(tmp_path / "rec.json").pids
        p.start()  # waits for the stop-post command first
        assert mark.read_text() == "x" and not p.post_running
        assert p.alive and p.starts == 2
    finally:
        p.stop()
    assert mark.read_text() == "xx" and p.posts == [0, 0]
    assert RunRecord.load(tmp_path / "rec.json").pids == []
    assert len(p.started_pids) == 4  # two starts, two stop-post runs
    crashing = _proc(tmp_path, [sys.executable, "-c", "raise SystemExit(3)"])
    crashing.stop_post = post
    crashing.start()
    assert crashing.proc is not None
    crashing.proc.wait()
    ex = crashing.poll()
    assert ex is not None and ex.crash and crashing.post_running
    crashing.stop()
    assert mark.read_text() == "xxx" and crashing.posts == [0]
