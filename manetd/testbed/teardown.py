"""Tearing a testbed run down: the processes of a run still alive
(:func:`leftover_pids`), SIGTERM/SIGHUP turned into the Ctrl-C path
(:func:`install_signal_teardown`).
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from pathlib import Path


def leftover_pids(pids: list[int]) -> list[int]:
    """Those of ``pids`` that still exist (zombies of other parents excepted)."""
    import os

    alive = []
    for pid in pids:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            continue
        except PermissionError:
            pass
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            if stat.rsplit(")", 1)[1].split()[0] == "Z":
                continue
        except OSError:
            continue
        alive.append(pid)
    return alive


def install_signal_teardown() -> Callable[[], None]:
    """SIGTERM/SIGHUP raise KeyboardInterrupt in the main thread (so try/finally tears
    down, as on Ctrl-C); returns a function that restores the old handlers."""
    def handler(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGHUP)}

    def restore() -> None:
        for s, h in old.items():
            signal.signal(s, h)
    return restore
