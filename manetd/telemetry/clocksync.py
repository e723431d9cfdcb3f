"""Is this host's wall clock synchronised (NTP, chrony, PTP)? Asked of the kernel.

``adjtimex(2)`` with ``modes = 0`` only reads; it returns the clock state, and
``TIME_ERROR`` (5) means the kernel considers the clock unsynchronised
(``STA_UNSYNC`` set: no time daemon has disciplined it). One-way latencies are only
meaningful when both ends answer True.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from typing import Final

TIME_ERROR: Final = 5
_TIMEX_BUFFER_B: Final = 512  # larger than struct timex (208 bytes on 64-bit Linux)


def clock_synced() -> bool | None:
    """True when the kernel says the clock is synchronised, False when not, None when
    the question cannot be asked here (no libc, no adjtimex, a refused call)."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        adjtimex = libc.adjtimex
    except (OSError, AttributeError):
        return None
    buf = ctypes.create_string_buffer(_TIMEX_BUFFER_B)  # modes = 0: read only
    state = int(adjtimex(buf))
    if state < 0:
        return None
    return state != TIME_ERROR


def parse_sync_choice(text: str) -> bool | None:
    """``auto`` -> None (ask the kernel), ``yes``/``no`` -> True/False; ``ValueError`` if other."""
    value = text.strip().lower()
    if value == "auto":
        return None
    if value in ("yes", "true", "1"):
        return True
    if value in ("no", "false", "0"):
        return False
    raise ValueError(f"clock sync choice {text!r} is not auto, yes or no")
