"""What a babeld configuration says to the routing model (a pure function of its text):
:func:`model_fields`, the timers and metric smoothing of the model that stands for
babeld 1.12 with ``type wireless`` links: ``metric: babel``
(:mod:`manetd.sim.babel_routing`); and :func:`smoothing_for_radio`, the
``smoothing-half-life`` the testbed gives babeld for a scenario's radio where the
scenario sets none (:func:`with_smoothing`, which the simulator applies too).

babeld has no neighbour validity time: its link costs follow its 16-hello registers
and route selection decides when a silent link is left (:mod:`manetd.sim.babel`,
:mod:`manetd.sim.babel_routes`). The model's ``neighbour_hold_s`` is the longest a
neighbour entry lives with no hello, ``(16 + 0.7) x hello-interval`` (its register
empties); routes (the model's TCs) are sent every ``update-interval`` and held
``max(6 x update-interval, 15 s)`` (babeld's route hold). Hellos and updates come
``roughly`` an interval apart: within +-25 % (``hello_jitter_s``).

Only the ``interface`` line's (else the ``default`` line's) ``hello-interval`` and
``update-interval`` and a ``smoothing-half-life`` line are read; babeld's defaults (4 s
hellos on wireless links, updates every 4 hello intervals) apply to the timers it does
not give. Without a ``smoothing-half-life`` line the fields leave the half-life unset
(the model then smooths as the testbed's babeld does: not at all when the timers are
used as they are, the radio's :func:`smoothing_for_radio` in a scenario run). Errors are
:class:`BabelConfError` naming the key.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any, Protocol

from manetd.sim.babel import HELLO_SLACK
from manetd.sim.routing_timers import RoutingTimers

REGISTER_HELLOS = 16
"""Hellos in babeld's reachability register: a neighbour silent for as many is dropped."""
JITTER = 0.25
"""babeld's ``roughly``: intervals drawn within +-25 %."""
DEFAULT_HELLO_S = 4.0
"""babeld's hello interval on a wireless interface when the file gives none (s)."""
ROUTE_HOLD_MIN_S = 15.0
"""Shortest time babeld holds a route it was sent (s)."""
DEFAULT_SMOOTHING_S = 4.0
"""babeld's default ``smoothing-half-life`` (s)."""


def smoothing_for_radio(model: str, loss_probability: float) -> float:
    """The ``smoothing-half-life`` (s) for links of a scenario's radio (its ``model``
    and ``loss_probability``), which the testbed gives babeld and the model follows.

    Hard edges (the disk radio without frame loss: a link delivers every frame or
    none): 0, no metric smoothing, so a route whose link stopped carrying hellos
    is replaced as soon as its cost rises (about 1 s with 0.2 s hellos instead of 2 s;
    measured in ``tests/testbed``); there is no flapping edge to damp. Links with a
    transitional region (the log-distance and shadowing radios, a lossy disk): babeld's
    default, since every hello's fading moves the costs of near-equal routes and
    without smoothing babeld switches between them at each one (``corridor_realistic``
    with 0: the agent's first hop changed 40 times in its first 320 s, 8 times in the
    simulator's olsrd model, which has etx_ff's hysteresis).
    """
    hard_edges = model == "disk" and loss_probability == 0.0
    return 0.0 if hard_edges else DEFAULT_SMOOTHING_S


class Radio(Protocol):
    """What :func:`with_smoothing` reads of a scenario's radio (``RadioSpec``)."""

    @property
    def model(self) -> str: ...
    @property
    def loss_probability(self) -> float: ...


def with_smoothing(timers: RoutingTimers, radio: Radio) -> RoutingTimers:
    """``timers`` with its ``smoothing_half_life_s`` set, when unset, for ``radio``
    (:func:`smoothing_for_radio`): what the testbed gives babeld and the simulator's
    model for babeld runs with."""
    if timers.smoothing_half_life_s is not None:
        return timers
    half_life = smoothing_for_radio(radio.model, radio.loss_probability)
    return dataclasses.replace(timers, smoothing_half_life_s=half_life)


class BabelConfError(ValueError):
    """A configuration the model cannot read; ``str()`` names the key."""


def _seconds(line: str, key: str, zero: bool = False) -> float | None:
    found = re.findall(rf"(?:^|\s){key}\s+(\S+)", line)
    if not found:
        return None
    try:
        s = float(found[-1])
    except ValueError:
        raise BabelConfError(f"babeld.conf: {key} {found[-1]!r} is not a number of seconds") from None
    if s < 0.0 or (s == 0.0 and not zero) or s > 600.0:
        raise BabelConfError(f"babeld.conf: {key} {found[-1]} s is out of {'[' if zero else '('}0, 600]")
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

    smoothing = [ln for ln in lines if ln.startswith("smoothing-half-life")]
    half_life = _seconds(smoothing[-1], "smoothing-half-life", zero=True) if smoothing else None
    hello = timer("hello-interval") or DEFAULT_HELLO_S
    update = timer("update-interval") or 4.0 * hello
    fields: dict[str, Any] = {} if half_life is None else {"smoothing_half_life_s": half_life}
    return fields | {"hello_interval_s": hello, "hello_jitter_s": JITTER * hello,
            "neighbour_hold_s": (REGISTER_HELLOS + HELLO_SLACK) * hello,
            "tc_interval_s": update, "topology_hold_s": max(6.0 * update, ROUTE_HOLD_MIN_S),
            "metric": "babel", "hellos_to_detect": 1, "daemon": "babeld"}
