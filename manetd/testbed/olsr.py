"""olsrd in each testbed namespace, from the shipped ``configs/olsrd.conf``.

The robots' configuration is used as it is, templated only for what differs in a
namespace: the interface name (``mesh0``), and the timers of the scenario's
``routing:`` section (``HelloInterval``, ``HelloValidityTime``, ``TcInterval``,
``TcValidityTime``), which the simulator's routing model uses too. Routes
(``RtProto``, ``RtTable``), link quality (``LinkQualityLevel 2``, etx_ff) and the
jsoninfo plugin (``127.0.0.1:9090``: each namespace has its own loopback) stay as
shipped; the daemon's routing view and link figures are read from the same values
(:func:`olsrd_routing`). olsrd takes the address of its interface (every node's
mesh address, so a one-hop neighbour has gateway == destination) and keeps its lock
file beside its configuration (``<conf>-ipv4.lock``), one per node.

olsrd is built from source where no package exists (``tools/install-sysdeps``);
:func:`olsrd_path` names the binary and how to get it when it is missing.
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from manetd.sim.routing import RoutingTimers
from manetd.testbed.netns import TestbedError

SHIPPED_CONF = Path(__file__).resolve().parents[2] / "configs" / "olsrd.conf"
"""The robots' olsrd configuration (in a source checkout)."""
SEARCH_PATH = ("/usr/local/sbin", "/usr/sbin", "/sbin")
"""Where olsrd is looked for besides ``PATH`` (install-sysdeps installs it in the first)."""
INSTALL_HINT = ("run tools/install-sysdeps as root: it builds olsrd and its jsoninfo plugin "
                "from ../shared/third_party/olsrd into /usr/local, or install the "
                "distribution's olsrd package")
TIMER_KEYS = {"HelloInterval": "hello_interval_s", "HelloValidityTime": "neighbour_hold_s",
              "TcInterval": "tc_interval_s", "TcValidityTime": "topology_hold_s"}
"""olsrd.conf interface keys -> the scenario's ``routing:`` keys they are templated from."""


def olsrd_path() -> str:
    """Path of the olsrd binary; :class:`TestbedError` naming it and how to build it."""
    found = shutil.which("olsrd") or shutil.which("olsrd", path=":".join(SEARCH_PATH))
    if found is None:
        raise TestbedError(f"olsrd is not installed (no olsrd on PATH nor in {', '.join(SEARCH_PATH)}); "
                           + INSTALL_HINT)
    return found


def _value(text: str, key: str) -> str:
    """The value of the one line ``key VALUE`` (quotes removed); TestbedError otherwise."""
    found = re.findall(rf"^[ \t]*{key}[ \t]+(\S+)", text, re.MULTILINE)
    if len(found) != 1:
        raise TestbedError(f"olsrd.conf: expected one {key} line, found {len(found)}")
    return str(found[0]).strip('"')


@dataclass(frozen=True)
class OlsrdRouting:
    """What a node's manetd reads of its olsrd: the kernel table and protocol of its
    routes and jsoninfo's ``HOST:PORT``."""

    table: int
    protocol: int
    jsoninfo: str


def olsrd_routing(text: str) -> OlsrdRouting:
    """``RtTable``, ``RtProto`` and jsoninfo's port and accepted address from an
    olsrd.conf; TestbedError naming what is missing."""
    block = re.search(r'LoadPlugin\s+"olsrd_jsoninfo[^"]*"\s*\{([^}]*)\}', text)
    if block is None:
        raise TestbedError("olsrd.conf: no LoadPlugin \"olsrd_jsoninfo...\" block")
    params = dict(re.findall(r'PlParam\s+"([^"]+)"\s+"([^"]*)"', block.group(1)))

    def number(key: str, value: str) -> int:
        if not value.isdigit():
            raise TestbedError(f"olsrd.conf: {key} {value!r} is not a number")
        return int(value)

    port = number('jsoninfo PlParam "port"', params.get("port", "9090"))
    return OlsrdRouting(table=number("RtTable", _value(text, "RtTable")),
                        protocol=number("RtProto", _value(text, "RtProto")),
                        jsoninfo=f"{params.get('accept', '127.0.0.1')}:{port}")


def olsrd_config(text: str, interface: str, timers: RoutingTimers,
                 hello_interval_s: float | None = None) -> str:
    """The shipped configuration ``text`` for one namespace: its one ``Interface``
    block renamed to ``interface`` and the timers set from ``timers`` (s);
    ``hello_interval_s`` overrides ``HelloInterval``. TestbedError when the file does
    not have exactly one interface block and one line of each timer."""
    names = re.findall(r'^[ \t]*Interface[ \t]+"[^"]*"', text, re.MULTILINE)
    if len(names) != 1:
        raise TestbedError(f"olsrd.conf: expected one Interface block, found {len(names)}")
    out = re.sub(r'^([ \t]*Interface[ \t]+)"[^"]*"', rf'\g<1>"{interface}"', text, flags=re.MULTILINE)
    for key, attr in TIMER_KEYS.items():
        _value(out, key)
        seconds = getattr(timers, attr)
        if key == "HelloInterval" and hello_interval_s is not None:
            seconds = hello_interval_s
        out = re.sub(rf"^([ \t]*{key}[ \t]+)\S+", rf"\g<1>{seconds:g}", out, flags=re.MULTILINE)
    return out


def olsrd_command(conf: Path) -> list[str]:
    """olsrd in the foreground (our pid stays olsrd's) on configuration ``conf``."""
    return [olsrd_path(), "-f", str(conf), "-nofork"]
