"""The port a bring-up command talks to: the PORT argument, or an in-process fake."""

from __future__ import annotations

import sys
from collections.abc import Callable

from manetd.hw.ptydevice import PtyDevice


def port_or_fake(port: str | None, fake: bool, make_fake: Callable[[], PtyDevice],
                 prog: str) -> tuple[str, PtyDevice | None] | None:
    """``(port, fake device or None)``; with ``fake`` the device is started here and
    the caller closes it. None (after printing why, for exit status 2) without a port."""
    if fake:
        dev = make_fake()
        return dev.port, dev
    if not port:
        print(f"{prog}: give a PORT (or --fake)", file=sys.stderr)
        return None
    return port, None
