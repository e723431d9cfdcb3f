"""NSB with obstacle avoidance (laser obstacles) and collision avoidance (other robots).

The same rule as :func:`manetd.control.nsb.nsb_with_avoidance`, with two sets of
settings: laser obstacles (points or segments) use ``wall_threshold_m`` /
``wall_d_safe_m``, other robots (their beacon positions, as point obstacles) use
``robot_threshold_m`` / ``robot_d_safe_m``. An obstacle closer than its threshold
that the current velocity moves towards gets an avoidance task at top priority,
most critical first (smallest ``distance - d_safe``); velocity is recomputed until
no new obstacle activates. Plain floats only: this runs on every tick.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from manetd.control.nsb import nsb
from manetd.control.tasks import Task, avoidance_task
from manetd.geometry import Obstacle
from manetd.mission.params import BrainParams

_hypot = math.hypot


def compose_velocity(
    px: float, py: float, tasks: Sequence[Task], walls: Sequence[Obstacle],
    robots: Iterable[Obstacle], params: BrainParams,
) -> tuple[float, float, int]:
    """Point velocity ``(vx, vy)`` (m/s, not saturated) of ``tasks`` for a robot at
    ``(px, py)`` (m), and how many avoidance tasks were active."""
    vx, vy = nsb(tasks)
    near: list[tuple[float, float, float, Obstacle, float]] = []
    wt = params.wall_threshold_m
    ws = params.wall_d_safe_m
    for ob in walls:
        qx, qy = ob.closest_point(px, py)
        rx = px - qx
        ry = py - qy
        d = _hypot(rx, ry)
        if d < wt:
            near.append((d - ws, rx, ry, ob, ws))
    rt = params.robot_threshold_m
    rs = params.robot_d_safe_m
    rt2 = rt * rt
    for ob in robots:
        rx = px - ob.x1_m
        ry = py - ob.y1_m
        d2 = rx * rx + ry * ry
        if d2 < rt2:
            near.append((math.sqrt(d2) - rs, rx, ry, ob, rs))
    if not near:
        return vx, vy, 0
    near.sort(key=lambda n: n[0])
    active = [False] * len(near)
    gain = params.avoid_gain_per_s
    count = 0
    for _ in range(len(near)):
        new = False
        for k, (_m, rx, ry, _ob, _s) in enumerate(near):
            if not active[k] and (rx != 0.0 or ry != 0.0) and rx * vx + ry * vy < 0.0:
                active[k] = True
                new = True
        if not new:
            break
        stack = [avoidance_task(px, py, ob, s, gain, "avoid")
                 for k, (_m, _rx, _ry, ob, s) in enumerate(near) if active[k]]
        count = len(stack)
        stack.extend(tasks)
        vx, vy = nsb(stack)
    return vx, vy, count
