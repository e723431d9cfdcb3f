"""Hokuyo URG driver over pyserial (device path, pty, ``socket://``, ``spy://``).

Synchronous core (tests drive it directly): :meth:`UrgDriver.connect` does what mature
drivers do (QT and drain, SCIP 1.1 -> ``SCIP2.0``, TM mode -> ``TM2``, VV, PP, BM),
:meth:`UrgDriver.start_streaming` sends MD over the PP steps (never a hard-coded
682), :meth:`UrgDriver.poll` reads what arrived and returns the decoded scans.
Bad replies (checksum, garbage, short or over-long scans, repeated timestamps,
error statuses) are dropped one by one, counted in :class:`~manetd.hw.urg_records.UrgStats` and logged;
the stream is back in sync at the next reply.

Threaded use: :meth:`UrgDriver.start` runs a reader thread that connects, streams,
restarts streaming after a stall and reconnects with backoff when the device goes
away, handing each :class:`~manetd.hw.urg_records.Scan` to a callback (the daemon's
:class:`manetd.daemon.devices.UrgLaser` keeps the latest for the control tick).
"""

from __future__ import annotations

import contextlib
import logging
import math
import termios
import threading
import time
from collections.abc import Callable

import numpy as np
import serial

from manetd.hw import scip, scip_commands, scip_scans
from manetd.hw.porterror import open_port
from manetd.hw.scip import FloatArray
from manetd.hw.urg_config import UrgConfig
from manetd.hw.urg_records import Scan, UrgInfo, UrgStats

_log = logging.getLogger(__name__)


class UrgError(Exception):
    """The sensor cannot be used: port error, no reply, error status at connect."""


class UrgDriver:
    """Driver of one URG on ``url`` (anything :func:`serial.serial_for_url` opens)."""

    def __init__(self, url: str, config: UrgConfig | None = None, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.url = url
        self.config = config or UrgConfig()
        self.clock = clock
        self.stats = UrgStats()
        self.info: UrgInfo | None = None
        self._port: serial.SerialBase | None = None
        self._framer = scip_commands.ReplyFramer()
        self._decoder = scip_scans.ScanDecoder()
        self._pending: list[tuple[bytes, float]] = []
        self._unwrap = scip_scans.TimestampUnwrapper()
        self._clockmap = scip_scans.ClockMapper()
        self._last_ts: int | None = None
        self._seq = 0
        self._angles: FloatArray | None = None
        self._stream_echo: scip_scans.ScanEcho | None = None
        self._io_lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.connected = threading.Event()

    # -- synchronous core ---------------------------------------------------------

    def open(self) -> None:
        """Open the port (no traffic yet)."""
        self._close_port()
        self._port = open_port(self.url, self.config.baudrate, self.config.read_timeout_s,
                               self.config.command_timeout_s, UrgError)
        self._framer.clear()
        self._pending.clear()

    def connect(self) -> UrgInfo:
        """Open the port and bring the sensor to a known state; returns its info."""
        with self._io_lock:
            self.open()
            legacy = tm = False
            replies = self._qt_and_drain()
            statuses = {r.status for r in replies if r.echo == b"QT"}
            if "E" in statuses:  # SCIP 1.1 sensor
                legacy = True
                _log.info("%s: SCIP 1.1 sensor, switching to SCIP 2.0", self.url)
                self._command_any(b"SCIP2.0")
                self._qt_and_drain()
            elif "0E" in statuses:  # left in time adjust mode
                tm = True
                _log.info("%s: sensor in time adjust mode, sending TM2", self.url)
                self._command_any(b"TM2")
                self._qt_and_drain()
            elif not statuses:
                raise UrgError(f"{self.url}: no reply to QT (not a SCIP sensor, or stalled)")
            version = scip_commands.parse_info(self.command(b"VV"))
            raw_pp = scip_commands.parse_info(self.command(b"PP"))
            params = scip_commands.parse_params(raw_pp)
            bm = self.command(b"BM")
            if bm.status not in ("00", "02"):
                raise UrgError(f"{self.url}: BM: {scip.status_meaning('BM', bm.status)}")
            self.info = UrgInfo(version=version, params=params, raw_params=raw_pp,
                                legacy_switched=legacy, left_time_mode=tm)
            self._unwrap.reset()
            self._clockmap.reset()
            self._last_ts = None
            self.stats.connects += 1
            return self.info

    def command(self, line: bytes, timeout_s: float | None = None) -> scip_commands.Reply:
        """Send request ``line`` (without LF) and return the reply whose echo matches;
        other replies (stale scans, noise) are skipped, at most
        ``max_skipped_replies`` of them. Raises :class:`UrgError` on timeout."""
        with self._io_lock:
            self._write(line + b"\n")
            deadline = self.clock() + (timeout_s or self.config.command_timeout_s)
            skipped = 0
            while True:
                for block, _ in self._take_blocks():
                    try:
                        reply = scip_commands.parse_reply(block)
                    except scip.ScipError:
                        reply = None
                    if reply is not None and reply.echo == line:
                        return reply
                    skipped += 1
                    self.stats.skipped_replies += 1
                    if skipped > self.config.max_skipped_replies:
                        raise UrgError(f"{self.url}: {line!r}: no matching reply in {skipped}")
                if self.clock() >= deadline:
                    raise UrgError(f"{self.url}: {line!r}: no reply within the timeout")
                self._read_some()

    def _command_any(self, line: bytes) -> scip_commands.Reply | None:
        try:
            return self.command(line)
        except UrgError as exc:
            _log.warning("%s", exc)
            return None

    def _qt_and_drain(self) -> list[scip_commands.Reply]:
        """Send QT, then read until quiet; the replies seen (the sensor may have been
        streaming; QT can arrive mid-scan)."""
        self._write(b"QT\n")
        out: list[scip_commands.Reply] = []
        start = last = self.clock()
        while True:
            got = self._read_some()
            now = self.clock()
            if got:
                last = now
            for block, _ in self._take_blocks():
                with contextlib.suppress(scip.ScipError):
                    out.append(scip_commands.parse_reply(block))
            if now - last >= self.config.drain_quiet_s or now - start >= self.config.drain_max_s:
                break
        self._framer.clear()
        return out

    def start_streaming(self) -> None:
        """MD over the configured steps (default: PP AMIN..AMAX), until QT."""
        if self.info is None:
            raise UrgError("connect() first")
        p = self.info.params
        c = self.config
        start = p.amin if c.start_step is None else c.start_step
        end = p.amax if c.end_step is None else c.end_step
        req = scip_commands.md_command(start, end, c.cluster, c.interval, 0)
        self._stream_echo = self._decoder.expect(req.rstrip(b"\n"))
        self._angles = p.angles_rad(start, end, c.cluster)
        reply = self.command(req.rstrip(b"\n"))
        if reply.status != "00":
            raise UrgError(f"{self.url}: MD: {scip.status_meaning('MD', reply.status)}")

    def poll(self) -> list[Scan]:
        """Read what arrived (waits at most ``read_timeout_s``) and decode it."""
        with self._io_lock:
            self._read_some()
            return [s for s in (self.handle_block(b, t) for b, t in self._take_blocks())
                    if s is not None]

    def handle_block(self, block: bytes, host_time_s: float) -> Scan | None:
        """Decode one reply block received at ``host_time_s`` (s); ``None`` if it is
        not a good scan of the running stream (counted)."""
        want = self._stream_echo
        if want is None:
            self.stats.skipped_replies += 1
            return None
        try:
            if self._decoder.matches(block):
                raw = self._decoder.decode_block(block)  # the fast path: a scan of ours
            else:
                try:
                    reply = scip_commands.parse_reply(block)
                except scip.ScipError as exc:
                    return self._bad("garbage_replies", exc)
                if not reply.echo.startswith(want.command.encode()):
                    self.stats.skipped_replies += 1
                    return None
                if reply.status == "00":
                    return None  # the MD acknowledgement
                raw = self._decoder.decode(reply)
        except scip.ScipChecksumError as exc:
            return self._bad("checksum_errors", exc)
        except scip.ScipStatusError as exc:
            return self._bad("status_errors", exc)
        except scip.ScipError as exc:
            return self._bad("bad_scans", exc)
        if not raw.echo.same_request(want):
            return self._bad("garbage_replies", UrgError(f"echo of another request: {raw.echo}"))
        if raw.timestamp_ms == self._last_ts:
            return self._bad("repeated_timestamps", UrgError(f"repeated timestamp {raw.timestamp_ms}"))
        self._last_ts = raw.timestamp_ms
        assert self.info is not None and self._angles is not None
        dmin_mm = round(self.info.params.dmin_m * 1000.0)
        v = raw.values
        err = v < dmin_mm
        ranges = np.where(err, np.nan, v / 1000.0)
        codes = np.where(err, v, -1)
        sensor_s = self._unwrap.unwrap(raw.timestamp_ms)
        host_s = self._clockmap.map(sensor_s, host_time_s)
        self._seq += 1
        self.stats.scans += 1
        return Scan(seq=self._seq, timestamp_ms=raw.timestamp_ms, sensor_time_s=sensor_s,
                    host_time_s=host_s, ranges_m=ranges, error_codes=codes,
                    angles_rad=self._angles)

    def _bad(self, counter: str, exc: Exception) -> Scan | None:
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        self.stats.last_error = str(exc)
        _log.warning("%s: dropped reply: %s", self.url, exc)
        return None

    def close(self) -> None:
        """Stop the reader thread, send QT (best effort) and close the port. Idempotent."""
        self.stop()
        with self._io_lock:
            self._send_qt()
            self._close_port()

    def _close_port(self) -> None:
        port, self._port = self._port, None
        self.connected.clear()
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError, termios.error):
                port.close()

    def _write(self, data: bytes) -> None:
        if self._port is None:
            raise UrgError(f"{self.url}: not open")
        try:
            self._port.write(data)
        except (serial.SerialException, OSError, termios.error) as exc:
            raise UrgError(f"{self.url}: write failed: {exc}") from exc

    def _read_some(self) -> int:
        """Read what is there (or wait up to ``read_timeout_s`` for one byte) into the
        framer; returns the byte count."""
        if self._port is None:
            raise UrgError(f"{self.url}: not open")
        try:
            data = self._port.read(max(1, self._port.in_waiting))
        except (serial.SerialException, OSError, TypeError, termios.error) as exc:
            raise UrgError(f"{self.url}: read failed: {exc}") from exc
        if data:
            now = self.clock()
            before = self._framer.discarded_bytes
            self._pending.extend((b, now) for b in self._framer.feed(data))
            if self._framer.discarded_bytes != before:
                self.stats.garbage_replies += 1
        return len(data)

    def _take_blocks(self) -> list[tuple[bytes, float]]:
        out, self._pending = self._pending, []
        return out

    # -- threaded use -------------------------------------------------------------

    def start(self, on_scan: Callable[[Scan], None],
              on_state: Callable[[str], None] | None = None) -> None:
        """Run the reader thread: connect, stream, hand each scan to ``on_scan`` (on
        the reader thread), restart after a stall, reconnect with backoff.
        ``on_state`` gets ``"connected"``, ``"disconnected"``, ``"stalled"``,
        ``"connect_failed"`` (then it waits the backoff and tries again)."""
        if self._thread is not None:
            raise RuntimeError("already started")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(on_scan, on_state),
                                        name=f"urg-{self.url}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the reader thread and wait for it (idempotent)."""
        self._stop.set()
        t, self._thread = self._thread, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=5.0)

    def _run(self, on_scan: Callable[[Scan], None],
             on_state: Callable[[str], None] | None) -> None:
        backoff = self.config.backoff_initial_s

        def state(s: str) -> None:
            if on_state is not None:
                on_state(s)

        failures = 0
        failing_since_s = 0.0
        while not self._stop.is_set():
            try:
                self.connect()
                self.start_streaming()
            except UrgError as exc:
                self.stats.last_error = str(exc)
                if failures == 0:
                    failing_since_s = self.clock()
                failures += 1
                self._log_connect_failure(failures, self.clock() - failing_since_s, exc)
                self._close_port()
                state("connect_failed")
                if self._stop.wait(backoff):
                    break
                backoff = min(backoff * 2.0, self.config.backoff_max_s)
                continue
            backoff = self.config.backoff_initial_s
            self.connected.set()
            _log.info("%s: connected, streaming%s", self.url,
                      f" (after {failures} failed tries in "
                      f"{self.clock() - failing_since_s:.1f} s)" if failures else "")
            failures = 0
            state("connected")
            last_scan = self.clock()
            try:
                while not self._stop.is_set():
                    for s in self.poll():
                        last_scan = self.clock()
                        on_scan(s)
                    if self.clock() - last_scan > self.config.stall_timeout_s:
                        self.stats.stalls += 1
                        _log.warning("%s: no scan for %.2f s, restarting", self.url,
                                     self.config.stall_timeout_s)
                        state("stalled")
                        break
            except UrgError as exc:
                self.stats.disconnects += 1
                self.stats.last_error = str(exc)
                _log.warning("%s (reconnecting)", exc)
                state("disconnected")
            if self._stop.is_set():
                self._send_qt()  # leave the sensor quiet, as on close()
            self._close_port()
        self._close_port()

    def _log_connect_failure(self, failures: int, failing_s: float, exc: UrgError) -> None:
        """The first failure to connect at WARNING; then at WARNING only the 10th,
        100th, 1000th... (how long it has been failing), the others at DEBUG: a laser
        that is not there does not fill the log with one line per retry."""
        retry = f"retrying every {self.config.backoff_max_s:g} s at most"
        if failures == 1:
            _log.warning("%s (%s)", exc, retry)
        elif 10 ** round(math.log10(failures)) == failures:
            _log.warning("%s: still not connected after %d tries in %.0f s (%s; next note after "
                         "%d tries)", exc, failures, failing_s, retry, failures * 10)
        else:
            _log.debug("%s (try %d)", exc, failures)

    def _send_qt(self) -> None:
        port = self._port
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError, termios.error):
                port.write(b"QT\n")
                port.flush()
