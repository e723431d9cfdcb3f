"""The port a bring-up command talks to (the PORT argument, or an in-process fake),
and the driver on it, closed whatever the command's body does."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Protocol, TypeVar

from manetd.hw.ptydevice import PtyDevice


class Closable(Protocol):
    def close(self) -> None: ...


D = TypeVar("D", bound=Closable)


def run_on_port(port: str | None, fake: bool, make_fake: Callable[[], PtyDevice],
                make_driver: Callable[[str], D], body: Callable[[D], int], prog: str) -> int:
    """The exit status of ``body`` run on a driver (``make_driver``) of ``port``, or,
    with ``fake``, of a fake device started here. The driver, then the fake, are
    closed after ``body`` returns or raises. 2, after printing why, without a port."""
    dev: PtyDevice | None = None
    if fake:
        dev = make_fake()
        port = dev.port
    elif not port:
        print(f"{prog}: give a PORT (or --fake)", file=sys.stderr)
        return 2
    try:
        d = make_driver(port)
        try:
            return body(d)
        finally:
            d.close()
    finally:
        if dev is not None:
            dev.close()
