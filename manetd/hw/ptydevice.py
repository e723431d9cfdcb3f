"""A fake serial device on the master side of a real pseudo-terminal.

:class:`PtyDevice` opens a pty pair (``os.openpty``, both ends raw), runs one thread
that reads request lines from the master side and answers them, and keeps a stable
symlink to the slave side, as udev does for a USB serial device. Drivers are given
:attr:`PtyDevice.port` (the symlink) and open it with pyserial like a real port.

Faults shared by every fake device:

- :meth:`inject` writes raw bytes (garbage) to the wire at once;
- :meth:`stall` stops answering (input is read and dropped) until :meth:`resume`;
- :meth:`disappear` closes the pty pair and removes the symlink: a driver holding
  the port sees an I/O error, as on a USB unplug; :meth:`reappear` opens a NEW pty
  pair (usually at a new ``/dev/pts/N``) and points the same symlink at it.

Subclasses implement :meth:`handle_line` (one request line, without line end) and
may implement :meth:`on_tick` (periodic output such as laser streaming).
:meth:`close` is idempotent and joins the thread.
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import tempfile
import threading
import time
import tty
from collections import deque
from collections.abc import Callable

#: Longest request line (bytes) a fake keeps; longer input is dropped up to the next LF.
MAX_LINE_BYTES = 256

_log = logging.getLogger(__name__)


class PtyDevice:
    """Base of the fake devices; see the module docstring."""

    def __init__(self, name: str, *, link_dir: str | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._own_dir = link_dir is None
        self._dir = tempfile.mkdtemp(prefix="manetd-fake-") if link_dir is None else link_dir
        self._link = os.path.join(self._dir, name)
        self._lock = threading.RLock()
        self._calls: list[tuple[Callable[[], None], threading.Event]] = []
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        self._master = -1
        self._slave = -1
        self._slave_path = ""
        self._inbuf = bytearray()
        self._stalled = False
        self._closed = False
        self.dropped_bytes = 0
        #: The last request lines received (without line end), oldest first.
        self.requests: deque[bytes] = deque(maxlen=1000)
        self._req_cond = threading.Condition()
        self._open_pty()
        self._thread = threading.Thread(target=self._run, name=f"fake-{name}", daemon=True)
        self._thread.start()

    # -- public -------------------------------------------------------------------

    @property
    def port(self) -> str:
        """Stable path (a symlink) of the device for the driver; absent while gone."""
        return self._link

    @property
    def present(self) -> bool:
        return self._master >= 0

    def inject(self, data: bytes) -> None:
        """Write ``data`` to the wire now, as the device would (garbage, noise)."""
        self._call(lambda: self.send(data))

    def stall(self) -> None:
        """Stop answering and streaming until :meth:`resume`."""
        with self._lock:
            self._stalled = True

    def resume(self) -> None:
        with self._lock:
            self._stalled = False
        self._wake()

    def wait_request(self, pred: Callable[[bytes], bool], timeout_s: float) -> bool:
        """Wait until a request line for which ``pred`` holds has been answered (or
        was already); ``False`` after ``timeout_s`` (s)."""
        with self._req_cond:
            return self._req_cond.wait_for(lambda: any(pred(r) for r in self.requests), timeout_s)

    @property
    def stalled(self) -> bool:
        return self._stalled

    def disappear(self) -> None:
        """Unplug: close the pty pair and remove the symlink (driver gets EIO)."""
        self._call(self._close_pty)

    def reappear(self) -> None:
        """Plug back: a new pty pair behind the same symlink; device state reset."""
        def again() -> None:
            if self._master < 0:
                self._open_pty()
                self.on_reset()
        self._call(again)

    def close(self) -> None:
        """Stop the thread, close the pty pair, remove the symlink (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._wake()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._close_pty()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self._own_dir:
            with contextlib.suppress(OSError):
                os.rmdir(self._dir)

    def __enter__(self) -> PtyDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- for subclasses (called on the device thread) ------------------------------

    def handle_line(self, line: bytes) -> None:
        """Answer one request ``line`` (no line end). Runs on the device thread."""
        raise NotImplementedError

    def on_tick(self, now: float) -> float | None:
        """Periodic work at ``now`` (s); returns the next time it wants a tick."""
        return None

    def on_reset(self) -> None:
        """Device state after power-up (called on :meth:`reappear`)."""

    def send(self, data: bytes) -> None:
        """Write ``data`` on the master side; what does not fit within 0.2 s is
        dropped (counted in :attr:`dropped_bytes`), as a device whose host stopped
        reading would lose it."""
        fd = self._master
        if fd < 0 or not data:
            return
        view = memoryview(data)
        deadline = time.monotonic() + 0.2
        while view:
            try:
                n = os.write(fd, view)
                view = view[n:]
            except BlockingIOError:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                select.select([], [fd], [], left)
            except OSError:
                break
        self.dropped_bytes += len(view)

    # -- internals ----------------------------------------------------------------

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_path = os.ttyname(slave)
        self._inbuf.clear()
        tmp = self._link + ".new"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(self._slave_path, tmp)
        os.replace(tmp, self._link)

    def _close_pty(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self._link)
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1
        self._slave_path = ""

    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    def _call(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the device thread and wait for it (fd changes happen there)."""
        done = threading.Event()
        with self._lock:
            if self._closed:
                return
            self._calls.append((fn, done))
        self._wake()
        if not done.wait(timeout=5.0):
            raise TimeoutError("fake device thread did not answer")

    def _run(self) -> None:
        next_tick: float | None = self.clock()
        while not self._closed:
            now = self.clock()
            timeout = 0.2 if next_tick is None else max(0.0, min(0.2, next_tick - now))
            fds = [self._wake_r] + ([self._master] if self._master >= 0 else [])
            try:
                ready, _, _ = select.select(fds, [], [], timeout)
            except (OSError, ValueError):
                ready = []
            if self._wake_r in ready:
                with contextlib.suppress(OSError):
                    os.read(self._wake_r, 4096)
            with self._lock:
                calls, self._calls = self._calls, []
            for fn, done in calls:
                try:
                    fn()
                finally:
                    done.set()
            if self._closed:
                break
            if self._master >= 0 and self._master in ready:
                self._read_master()
                next_tick = None  # a request may change what is due (e.g. MD)
            now = self.clock()
            if self._master >= 0 and not self._stalled:
                if next_tick is None or now >= next_tick:
                    try:
                        next_tick = self.on_tick(now)
                    except Exception:
                        _log.exception("fake device tick failed")
                        next_tick = now + 0.1
            else:
                next_tick = now + 0.05

    def _read_master(self) -> None:
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return  # EIO: no slave side open at the moment
        if self._stalled:
            return
        self._inbuf += data
        while True:
            i = self._inbuf.find(b"\n")
            j = self._inbuf.find(b"\r")
            cut = i if j < 0 else j if i < 0 else min(i, j)
            if cut < 0:
                break
            line = bytes(self._inbuf[:cut])
            del self._inbuf[:cut + 1]
            if line:
                try:
                    self.handle_line(line[:MAX_LINE_BYTES])
                except Exception:
                    _log.exception("fake device failed on %r", line[:40])
                with self._req_cond:
                    self.requests.append(line[:MAX_LINE_BYTES])
                    self._req_cond.notify_all()
        if len(self._inbuf) > MAX_LINE_BYTES:
            self._inbuf.clear()
