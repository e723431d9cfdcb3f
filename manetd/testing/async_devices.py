"""The device drivers' blocking calls and reader threads, delivered into an asyncio
loop, for tests that drive a fake device from the loop (the daemon has adapters of
its own: :mod:`manetd.daemon.wiring`)."""

from __future__ import annotations

import asyncio
import contextlib

from manetd.geometry import Pose
from manetd.hw.khepera import KheperaDriver
from manetd.hw.urg import UrgDriver
from manetd.hw.urg_records import Scan


class AsyncUrg:
    """Scans of a :class:`UrgDriver` delivered into an asyncio loop.

    ``start()`` (in the loop) runs the driver's reader thread; each scan is put into
    a small queue with ``call_soon_threadsafe`` (the oldest dropped when full: the
    latest scan matters). ``await next_scan(timeout_s)``; ``await async_close()``.
    """

    def __init__(self, driver: UrgDriver, maxsize: int = 2) -> None:
        self.driver = driver
        self.latest: Scan | None = None
        self._queue: asyncio.Queue[Scan] = asyncio.Queue(maxsize=maxsize)
        self._loop: asyncio.AbstractEventLoop | None = None

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self.driver.start(self._from_thread)

    def _from_thread(self, scan: Scan) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self._put, scan)

    def _put(self, scan: Scan) -> None:
        self.latest = scan
        if self._queue.full():
            self._queue.get_nowait()
        self._queue.put_nowait(scan)

    async def next_scan(self, timeout_s: float) -> Scan:
        """The next scan; raises ``TimeoutError`` after ``timeout_s`` (s)."""
        return await asyncio.wait_for(self._queue.get(), timeout_s)

    async def async_close(self) -> None:
        """Stop the thread and close the port, off the loop (idempotent)."""
        await asyncio.to_thread(self.driver.close)


class AsyncKhepera:
    """:class:`KheperaDriver` calls run off the event loop (``asyncio.to_thread``)."""

    def __init__(self, driver: KheperaDriver) -> None:
        self.driver = driver

    async def async_set_speeds(self, left_mps: float, right_mps: float) -> tuple[int, int]:
        return await asyncio.to_thread(self.driver.set_speeds, left_mps, right_mps)

    async def async_update_odometry(self) -> Pose:
        return await asyncio.to_thread(self.driver.update_odometry)

    async def async_close(self) -> None:
        await asyncio.to_thread(self.driver.close)
