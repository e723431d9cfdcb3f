"""What a babeld configuration says to the routing model (a pure function of its text):
:func:`model_fields`, the timers of the link-state model that stands for babeld 1.12
with ``type wireless`` links and no metric smoothing (as the testbed runs it).

babeld has no neighbour validity time. It keeps a 16-hello reachability register per
neighbour; a hello counts as missed 0.7 hello intervals after it was due
(:data:`HELLO_SLACK`), seen at its neighbour check, which runs every 1.5 hello
intervals (:data:`CHECK_WAIT`: half that on average). A loss-free wireless link costs
256, 341, 512, 1024 after 0, 1, 2, 3 hellos missed, and a route is replaced only by a
strictly cheaper one: a dead direct link costs more than a loss-free two-hop path
(512) at the third miss (:data:`MISSES_TO_SWITCH`). The two-hop route is not feasible
yet (the relay's metric for it, 256, is not below what this node advertised), so babeld
takes it only once the destination's sequence number has risen, about 1.3 hello
intervals later (:data:`SEQNO_WAIT`, measured with 1 s hellos in the testbed). The
model's neighbour hold is the sum: ``(3 + 0.7 + 0.75 + 1.3) x hello-interval``. Routes
(the model's TCs) are sent every ``update-interval`` and held
``max(6 x update-interval, 15 s)`` (babeld's route hold). On loss-free links the metric
is a hop count (256 a hop).

Only the ``interface`` line's (else the ``default`` line's) ``hello-interval`` and
``update-interval`` are read; babeld's defaults (4 s hellos on wireless links, updates
every 4 hello intervals) apply to what it does not give. Errors are
:class:`BabelConfError` naming the key.
"""

from __future__ import annotations

import re
from typing import Any

HELLO_SLACK = 0.7
"""Hello intervals after a hello was due before babeld counts it as missed."""
MISSES_TO_SWITCH = 3
"""Hellos missed before a dead loss-free direct link costs more than a two-hop path."""
CHECK_WAIT = 0.75
"""Mean wait (hello intervals) for babeld's neighbour check, every 1.5 intervals."""
SEQNO_WAIT = 1.3
"""Hello intervals from the third miss until the two-hop route is feasible and taken
(median of ten cuts in the testbed with 1 s hellos: 0.1-1.7 s)."""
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
    return {"hello_interval_s": hello, "hello_jitter_s": 0.1 * hello,
            "neighbour_hold_s": (MISSES_TO_SWITCH + HELLO_SLACK + CHECK_WAIT + SEQNO_WAIT) * hello,
            "tc_interval_s": update, "topology_hold_s": max(6.0 * update, ROUTE_HOLD_MIN_S),
            "metric": "hop_count", "hellos_to_detect": 1, "daemon": "babeld"}
