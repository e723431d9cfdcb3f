"""The last word before the wheels: no blind driving, no non-finite velocity (sans-IO).

Every driver of the Brain (the daemon, the simulator and through the daemon the
testbed) passes the Brain's point velocity through :func:`guard_velocity` before it
becomes wheel speeds:

- a velocity that is not finite (a bug upstream) becomes zero, and says so
  (``non_finite``; the daemon counts it);
- a node with a laser whose latest scan is older than ``laser_stale_s`` (or that has
  none, :func:`laser_state`) does not drive blind: ``blind: stop`` halts it,
  ``blind: creep`` caps its point speed at ``creep_speed_mps``.

:class:`BlindGuard` holds the three settings; the daemon's ``control:`` section
(:class:`manetd.daemon.config_sections.ControlSection`) and a scenario's ``control:`` are one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

_isfinite = math.isfinite
_new_tuple = tuple.__new__

BlindPolicy = Literal["stop", "creep"]
LaserState = Literal["fresh", "stale", "missing"]


@dataclass(frozen=True)
class BlindGuard:
    """What a node does without a fresh laser scan (see the module docstring)."""

    laser_stale_s: float = field(default=0.5, metadata={"gt": 0.0, "le": 3600.0, "unit": "s"})
    """A scan older than this (s) is stale: the node is blind."""
    blind: BlindPolicy = "stop"
    creep_speed_mps: float = field(default=0.02, metadata={"ge": 0.0, "le": 0.1, "unit": "m/s"})
    """``blind: creep``: the largest point speed (m/s) while blind."""


class GuardedVelocity(NamedTuple):
    """The point velocity (m/s) the wheels get, and what the guard changed."""

    vx_mps: float
    vy_mps: float
    non_finite: bool
    """The Brain's velocity was not finite and was replaced by zero."""
    blind: bool
    """The node was blind: the blind policy applied."""


def laser_state(now_s: float, stamp_s: float | None, stale_s: float) -> LaserState:
    """``missing`` without a scan (``stamp_s`` None), ``stale`` when the scan taken at
    ``stamp_s`` is more than ``stale_s`` older than ``now_s`` (s, one clock), else
    ``fresh``."""
    if stamp_s is None:
        return "missing"
    return "stale" if now_s - stamp_s > stale_s else "fresh"


def guard_velocity(vx_mps: float, vy_mps: float, sees: bool, guard: BlindGuard) -> GuardedVelocity:
    """The velocity ``(vx_mps, vy_mps)`` (m/s) a node may drive: zero if it is not
    finite; if the node does not ``sees`` (a laser without a fresh scan), stopped or
    capped at the creep speed as ``guard`` says. A node without a laser sees."""
    non_finite = not (_isfinite(vx_mps) and _isfinite(vy_mps))
    if non_finite:
        vx_mps = vy_mps = 0.0
    if sees:  # every tick of every node: the tuple without the named tuple's __new__ frame
        return _new_tuple(GuardedVelocity, (vx_mps, vy_mps, non_finite, False))
    if guard.blind == "stop":
        return GuardedVelocity(0.0, 0.0, non_finite, True)
    speed = math.hypot(vx_mps, vy_mps)
    cap = guard.creep_speed_mps
    if speed > cap:
        k = cap / speed
        vx_mps, vy_mps = vx_mps * k, vy_mps * k
    return GuardedVelocity(vx_mps, vy_mps, non_finite, True)
