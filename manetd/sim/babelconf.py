"""What a babeld configuration says to the routing model (a pure function of its text):
:func:`model_fields`, the timers of the model that stands for babeld 1.12 with
``type wireless`` links and no metric smoothing (as the testbed runs it): ``metric:
babel`` (:mod:`manetd.sim.babel_routing`).

babeld has no neighbour validity time: its link costs follow its 16-hello registers
and route selection decides when a silent link is left (:mod:`manetd.sim.babel`,
:mod:`manetd.sim.babel_routes`). The model's ``neighbour_hold_s`` is the longest a
neighbour entry lives with no hello, ``(16 + 0.7) x hello-interval`` (its register
empties); routes (the model's TCs) are sent every ``update-interval`` and held
``max(6 x update-interval, 15 s)`` (babeld's route hold). Hellos and updates come
``roughly`` an interval apart: within +-25 % (``hello_jitter_s``).

Only the ``interface`` line's (else the ``default`` line's) ``hello-interval`` and
``update-interval`` are read; babeld's defaults (4 s hellos on wireless links, updates
every 4 hello intervals) apply to what it does not give. Errors are
:class:`BabelConfError` naming the key.
"""

from __future__ import annotations

import re
from typing import Any

from manetd.sim.babel import HELLO_SLACK

REGISTER_HELLOS = 16
"""Hellos in babeld's reachability register: a neighbour silent for as many is dropped."""
JITTER = 0.25
"""babeld's ``roughly``: intervals drawn within +-25 %."""
DEFAULT_HELLO_S = 4.0
"""babeld's hello interval on a wireless interface when the file gives none (s)."""
ROUTE_HOLD_MIN_S = 15.0
"""Shortest time babeld holds a route it was sent (s)."""


class BabelConfError(ValueError):
    """A configuration the model cannot read; ``str()`` names the key."""


def _seconds(line: str, key: str) -> float | None:
    found = re.findall(rf"(?:^|\s){key}\s+(\S+)", line)
    if not found:
        return None
    try:
        s = float(found[-1])
    except ValueError:
        raise BabelConfError(f"babeld.conf: {key} {found[-1]!r} is not a number of seconds") from None
    if not 0.0 < s <= 600.0:
        raise BabelConfError(f"babeld.conf: {key} {found[-1]} s is out of (0, 600]")
    return s


def model_fields(text: str) -> dict[str, Any]:
    """The routing model's timers (s) and metric for the babeld configuration ``text``."""
    lines = [ln.split("#", 1)[0].strip() for ln in text.splitlines()]
    interfaces = [ln for ln in lines if ln.startswith("interface ")]
    if len(interfaces) > 1:
        raise BabelConfError(f"babeld.conf: expected at most one interface line, found {len(interfaces)}")
    default = [ln for ln in lines if ln.startswith("default ")]
    pick = interfaces + default

    def timer(key: str) -> float | None:
        for ln in pick:
            s = _seconds(ln, key)
            if s is not None:
                return s
        return None

    hello = timer("hello-interval") or DEFAULT_HELLO_S
    update = timer("update-interval") or 4.0 * hello
    return {"hello_interval_s": hello, "hello_jitter_s": JITTER * hello,
            "neighbour_hold_s": (REGISTER_HELLOS + HELLO_SLACK) * hello,
            "tc_interval_s": update, "topology_hold_s": max(6.0 * update, ROUTE_HOLD_MIN_S),
            "metric": "babel", "hellos_to_detect": 1, "daemon": "babeld"}
