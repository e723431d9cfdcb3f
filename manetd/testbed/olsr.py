"""olsrd in each testbed namespace, from the shipped ``configs/olsrd.conf``.

The robots' configuration is used as it is, templated only for what differs in a
namespace: the interface name (``mesh0``), and the timers of the scenario's
``routing:`` section (``HelloInterval``, ``HelloValidityTime``, ``TcInterval``,
``TcValidityTime``), which the simulator's routing model uses too. Routes
(``RtProto``, ``RtTable``), link quality (``LinkQualityLevel 2``, etx_ff) and the
jsoninfo plugin (``127.0.0.1:9090``: each namespace has its own loopback) stay as
shipped; the daemon's routing view and link figures are read from the same values
(:mod:`manetd.sim.olsrconf` reads and templates the file). olsrd takes the address
of its interface (every node's mesh address, so a one-hop neighbour has gateway ==
destination) and keeps its lock file beside its configuration
(``<conf>-ipv4.lock``), one per node.

olsrd is built from source where no package exists (``tools/install-sysdeps``);
:func:`olsrd_path` names the binary and how to get it when it is missing.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from manetd.testbed.netns import TestbedError

SHIPPED_CONF = Path(__file__).resolve().parents[2] / "configs" / "olsrd.conf"
"""The robots' olsrd configuration (in a source checkout), the template unless a
scenario's ``routing.daemon_config`` names another."""
SEARCH_PATH = ("/usr/local/sbin", "/usr/sbin", "/sbin")
"""Where olsrd is looked for besides ``PATH`` (install-sysdeps installs it in the first)."""
INSTALL_HINT = ("run tools/install-sysdeps as root: it builds olsrd and its jsoninfo plugin "
                "from ../shared/third_party/olsrd into /usr/local, or install the "
                "distribution's olsrd package")


def olsrd_path() -> str:
    """Path of the olsrd binary; :class:`TestbedError` naming it and how to build it."""
    found = shutil.which("olsrd") or shutil.which("olsrd", path=":".join(SEARCH_PATH))
    if found is None:
        raise TestbedError(f"olsrd is not installed (no olsrd on PATH nor in {', '.join(SEARCH_PATH)}); "
                           + INSTALL_HINT)
    return found


def olsrd_command(conf: Path) -> list[str]:
    """olsrd in the foreground (our pid stays olsrd's) on configuration ``conf``."""
    return [olsrd_path(), "-f", str(conf), "-nofork"]
