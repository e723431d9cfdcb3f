"""Beacon counter starts that grow across restarts, even when the clock goes back.

:class:`~manetd.net.beacons.BeaconCodec` needs each process's first counter to be
above every counter an earlier process of the same node sent. The wall clock in
microseconds (the codec's default) does that when the clock is sane; a robot
without RTC or NTP may boot in 1970. :func:`next_counter_start` also remembers the
last start in a file (the unit's ``StateDirectory``) and returns at least
``last + step``: ``step`` (2^40) is more messages than a process sends in its life
(at 1000 messages/s, 35 years), and leaves 2^24 restarts in the 64-bit counter.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from manetd.net.beacons import counter_start_from_clock

log = logging.getLogger(__name__)

STEP = 2**40
"""Least increase of the counter start between two processes."""


def next_counter_start(path: str | os.PathLike[str], wall_time_s: float, *, step: int = STEP) -> int:
    """Counter start for a process started at ``wall_time_s`` (s since the epoch), saved in ``path``.

    ``max(wall clock in us, last start + step)``. A missing file means a first
    start; an unreadable or corrupt one is logged and ignored (the clock decides).
    A failure to save is logged: the value is still returned.
    """
    p = Path(path)
    start = counter_start_from_clock(wall_time_s)
    try:
        last = int(p.read_text(encoding="ascii").strip())
        if not 0 <= last < 2**64:
            raise ValueError(f"{last} is outside [0, 2^64)")
        start = max(start, last + step)
    except FileNotFoundError:
        pass
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        log.warning("%s: cannot use the saved beacon counter (%s): starting from the clock", p, exc)
    tmp = p.with_name(p.name + ".tmp")
    try:
        with open(tmp, "w", encoding="ascii") as f:
            f.write(f"{start}\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
        dir_fd = os.open(p.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError as exc:
        log.warning("%s: cannot save the beacon counter start (%s): a restart with a clock behind "
                    "this one would not be accepted by the neighbours until they restart", p, exc)
    return start
