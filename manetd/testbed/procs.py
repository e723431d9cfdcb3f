"""The processes of a testbed run: started with :class:`subprocess.Popen` (inside a
node's namespace), recorded by pid in the run record before anything else can go
wrong, logs into the run directory, stopped by pid (SIGTERM, wait, SIGKILL).

Every end of a process is kept in :attr:`ManagedProcess.exits` with whether we
asked for it, so a run can tell a crash (an exit nobody asked for, or a non-zero
status after SIGTERM) from a planned stop or an injected SIGKILL.

``stop_post``: a command run after every end of the process, however it ended, as
systemd runs ``ExecStopPost=`` (``manetd stop-wheels`` for a daemon that drives
wheels); it is started as soon as the end is collected, its output goes to the
same log, and the process starts again only once it is done
(:attr:`ManagedProcess.post_running`).
"""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from manetd.testbed.netns import RunRecord, ns_cmd


@dataclass(frozen=True)
class Exit:
    """One end of a process: its status (negative: killed by that signal) and the
    signal we sent it (None: nobody asked it to end)."""

    returncode: int
    sent_signal: int | None

    @property
    def crash(self) -> bool:
        """An exit nobody asked for, or a SIGTERM answered by a failure status."""
        if self.sent_signal is None:
            return True
        if self.sent_signal == signal.SIGKILL:
            return False
        return self.returncode not in (0, -signal.SIGTERM)


@dataclass
class ManagedProcess:
    """One of our processes, restartable; ``ns`` None runs it in our own namespace."""

    name: str
    cmd: list[str]
    log_path: Path
    record: RunRecord
    ns: str | None = None
    env: dict[str, str] | None = None
    stop_grace_s: float = 5.0
    stop_post: list[str] | None = None
    post_timeout_s: float = 5.0
    """How long a ``stop_post`` command may take (systemd's ``TimeoutStopSec=``)."""
    proc: subprocess.Popen[bytes] | None = None
    post: subprocess.Popen[bytes] | None = None
    posts: list[int] = field(default_factory=list)
    """Exit status of every ``stop_post`` run, in order."""
    exits: list[Exit] = field(default_factory=list)
    starts: int = 0
    started_pids: list[int] = field(default_factory=list)
    """Every pid this process ever had (for leftover checks)."""
    _sent: int | None = None

    def start(self) -> None:
        """Start it (a no-op when it runs); output appended to :attr:`log_path`."""
        if self.alive:
            return
        self.poll()
        self.wait_post()
        self.proc = self._spawn(self.cmd, f"start {self.starts + 1}")
        self._sent = None
        self.starts += 1

    def _spawn(self, cmd: list[str], what: str) -> subprocess.Popen[bytes]:
        argv: Sequence[str] = ns_cmd(self.ns, cmd) if self.ns else cmd
        env = None if self.env is None else {**os.environ, **self.env}
        with self.log_path.open("ab") as log:
            log.write(f"--- {what}: {' '.join(argv)}\n".encode())
            log.flush()
            proc = subprocess.Popen(list(argv), stdin=subprocess.DEVNULL, stdout=log,
                                    stderr=subprocess.STDOUT, env=env, start_new_session=True)
        self.started_pids.append(proc.pid)
        self.record.pids.append(proc.pid)
        self.record.save()
        return proc

    @property
    def post_running(self) -> bool:
        """Whether the ``stop_post`` command of the last end still runs."""
        if self.post is None:
            return False
        if self.post.poll() is None:
            return True
        self._reap_post()
        return False

    def _reap_post(self) -> None:
        post, self.post = self.post, None
        assert post is not None and post.returncode is not None
        self.posts.append(post.returncode)
        if post.pid in self.record.pids:
            self.record.pids.remove(post.pid)
            self.record.save()

    def wait_post(self) -> None:
        """Wait for the ``stop_post`` command (SIGKILL past :attr:`post_timeout_s`)."""
        if self.post is None:
            return
        try:
            self.post.wait(timeout=self.post_timeout_s)
        except subprocess.TimeoutExpired:
            self.post.kill()
            self.post.wait()
        self._reap_post()

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def poll(self) -> Exit | None:
        """Collect an exit that happened (once); None while it runs or when collected."""
        if self.proc is None or self.proc.poll() is None:
            return None
        ex = Exit(self.proc.returncode, self._sent)
        self.exits.append(ex)
        self._forget()
        if self.stop_post is not None:
            self.wait_post()
            self.post = self._spawn(self.stop_post, f"stop-post after exit {ex.returncode}")
        return ex

    def _forget(self) -> None:
        assert self.proc is not None
        if self.proc.pid in self.record.pids:
            self.record.pids.remove(self.proc.pid)
            self.record.save()
        self.proc = None

    def signal(self, signum: int) -> None:
        """Send ``signum`` to our process (by pid), remembered for :attr:`exits`."""
        if self.alive:
            assert self.proc is not None
            self._sent = signum
            self.proc.send_signal(signum)

    def kill(self) -> Exit | None:
        """SIGKILL and reap (a fault injection)."""
        if not self.alive:
            return self.poll()
        self.signal(signal.SIGKILL)
        assert self.proc is not None
        self.proc.wait()
        return self.poll()

    def stop(self) -> Exit | None:
        """SIGTERM, wait up to :attr:`stop_grace_s`, then SIGKILL; reaped, and so is its
        ``stop_post`` command. Idempotent."""
        if not self.alive:
            ex = self.poll()
            self.wait_post()
            return ex
        assert self.proc is not None
        self.signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=self.stop_grace_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()  # hung on SIGTERM: recorded as a crash (status -9 after SIGTERM)
            self.proc.wait()
        ex = self.poll()
        self.wait_post()
        return ex

    def restart(self) -> None:
        self.stop()
        self.start()

    def log_tail(self, n_bytes: int = 2000) -> str:
        try:
            data = self.log_path.read_bytes()
        except OSError:
            return ""
        return data[-n_bytes:].decode(errors="replace")
