"""Per neighbour, what each source says of the link: the table of ``manetd links``
and the ``links`` key of the daemon's status (pure functions of a status answer).

Each row (:func:`neighbour_links`) gives, for one neighbour:

- ``distance_m``: from this node's pose to the neighbour's last beaconed position
  (m; None when no beacon of it is fresh);
- ``beacon``: the beacon-measured link (``rx`` = d_r, ``tx`` = d_f, ``quality`` =
  d_f * d_r, ``etx``; :mod:`manetd.mission.linkquality`), None without a fresh beacon;
- ``routing``: the routing daemon's own figures, ``daemon`` named: olsrd's ``lq``,
  ``nlq``, ``etx`` (jsoninfo ``/links``) or babeld's ``rxcost``, ``txcost``, ``cost``
  (its local interface); None when the daemon gave none for it;
- ``signal_dbm``: the radio's level (nl80211), None where there is none.

Neighbours are those with a fresh beacon and those the routing daemon lists, in name
order. :func:`routing_state` says whether the daemon's figures are coming in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

ROUTING_FIELDS = {"olsrd": ("lq", "nlq", "etx"), "babeld": ("rxcost", "txcost", "cost")}
"""The figures each routing daemon gives of a link (``LinkObservation`` fields)."""


def _num(v: Any) -> float | None:
    return float(v) if type(v) in (int, float) and math.isfinite(v) else None


def neighbour_links(pose: Mapping[str, Any], brain: Mapping[str, Any], daemon: str) -> list[dict[str, Any]]:
    """The rows for a node at ``pose`` (``x_m``, ``y_m``) from its Brain's snapshot
    (``neighbours`` with beacon positions and figures, ``link_obs``) under routing
    daemon ``daemon`` (``olsrd`` or ``babeld``). Entries that are not what a snapshot
    holds are left out, never raised on."""
    x, y = _num(pose.get("x_m")), _num(pose.get("y_m"))
    beacons: dict[str, Mapping[str, Any]] = {}
    for n in brain.get("neighbours") or ():
        if isinstance(n, Mapping) and isinstance(n.get("id"), str):
            beacons[n["id"]] = n
    obs_all = brain.get("link_obs") or {}
    obs_all = obs_all if isinstance(obs_all, Mapping) else {}
    fields = ROUTING_FIELDS.get(daemon, ())
    rows = []
    for node in sorted(set(beacons) | {k for k in obs_all if isinstance(k, str)}):
        b = beacons.get(node)
        obs = obs_all.get(node)
        obs = obs if isinstance(obs, Mapping) else {}
        distance = None
        beacon = None
        if b is not None:
            bx, by = _num(b.get("x_m")), _num(b.get("y_m"))
            if x is not None and y is not None and bx is not None and by is not None:
                distance = math.hypot(bx - x, by - y)
            rx, tx = _num(b.get("rx")), _num(b.get("tx"))
            quality = _num(b.get("quality"))
            beacon = {"rx": rx, "tx": tx, "quality": quality, "etx": _num(b.get("etx"))}
        routing = None
        if any(obs.get(f) is not None for f in fields):
            routing = {"daemon": daemon, **{f: _num(obs.get(f)) for f in fields}}
        rows.append({"id": node, "distance_m": distance, "beacon": beacon, "routing": routing,
                     "signal_dbm": _num(obs.get("signal_dbm"))})
    return rows


def routing_state(parts_links: Mapping[str, Any] | None) -> str:
    """One line on the routing daemon's figures from the status's ``parts.links``:
    which daemon, whether its last poll answered, failures by reason."""
    source = (parts_links or {}).get("source")
    if parts_links is None or source in (None, "none"):
        return "no routing daemon figures (mesh.link_quality.source: none)"
    errors = parts_links.get("errors") or {}
    failed = ", ".join(f"{k} {v}" for k, v in sorted(errors.items())) if isinstance(errors, Mapping) else ""
    state = parts_links.get("daemon", "unknown")
    line = f"{source}: {state}" if state == "ok" else \
        f"{source}: {state} (control goes on with the beacon-measured quality)"
    return line + (f"; failed polls: {failed}" if failed else "")
