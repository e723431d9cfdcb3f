"""Serve a fake device on a pty until Ctrl-C: ``python -m manetd.hw.fakes urg|khepera``.

Prints the port to give the driver (a stable symlink, ``--link-dir`` chooses its
folder), then serves until SIGINT/SIGTERM. For bring-up rehearsals and the testbed::

    python -m manetd.hw.fakes urg --link-dir /tmp/dev &    # prints /tmp/dev/urg0
    manetd laser /tmp/dev/urg0 --scans 3
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from collections.abc import Sequence

from manetd.hw.ptydevice import PtyDevice


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m manetd.hw.fakes",
        description="Serve a fake URG laser or Khepera III on a pseudo-terminal until Ctrl-C "
                    "(prints the device path to open).")
    parser.add_argument("device", choices=["urg", "khepera"])
    parser.add_argument("--link-dir", help="folder of the port symlink (default: a new temp folder)")
    parser.add_argument("--old-firmware", action="store_true",
                        help="URG: power up in SCIP 1.1; Khepera: firmware 2 units")
    args = parser.parse_args(argv)
    if args.link_dir:
        os.makedirs(args.link_dir, exist_ok=True)
    dev: PtyDevice
    if args.device == "urg":
        from manetd.hw.fake_urg import FakeUrg
        dev = FakeUrg(old_firmware=args.old_firmware, link_dir=args.link_dir)
    else:
        from manetd.hw.fake_khepera import FakeKhepera
        dev = FakeKhepera(firmware=(2, 0) if args.old_firmware else (3, 0), link_dir=args.link_dir)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    print(dev.port, flush=True)
    try:
        done.wait()
    finally:
        dev.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
