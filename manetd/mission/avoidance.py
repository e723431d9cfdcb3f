"""NSB with obstacle avoidance (laser obstacles) and collision avoidance (other robots).

The same rule as :func:`manetd.control.nsb.nsb_with_avoidance`, with two sets of
settings: laser obstacles (points or segments) use ``wall_threshold_m`` /
``wall_d_safe_m``, other robots (their beacon positions, as point obstacles) use
``robot_threshold_m`` / ``robot_d_safe_m``. An obstacle closer than its threshold
that the current velocity moves towards gets an avoidance task at top priority,
most critical first (smallest ``distance - d_safe``); velocity is recomputed until
no new obstacle activates. The tasks are those of
:func:`manetd.control.tasks.avoidance_task` (sigma = distance to the closest point,
J = unit vector from it to the robot, e = Lambda (d_safe - sigma)), built from the
closest point found here. Plain floats only: this runs on every tick.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from manetd.control.nsb import nsb
from manetd.control.tasks import Task
from manetd.geometry import Obstacle
from manetd.mission.params import BrainParams


def compose_velocity(
    px: float, py: float, tasks: Sequence[Task], walls: Sequence[Obstacle],
    robots: Iterable[tuple[float, float]], params: BrainParams,
) -> tuple[float, float, Sequence[Task]]:
    """Point velocity ``(vx, vy)`` (m/s, not saturated) of ``tasks`` for a robot at
    ``(px, py)`` (m) among laser obstacles ``walls`` and other robots at ``robots``
    (m), and the task stack that gave it (active avoidance tasks first)."""
    vx, vy = nsb(tasks)
    near: list[tuple[float, float, float, float, float]] = []  # margin, r, d, d_safe
    wt = params.wall_threshold_m
    wt2 = wt * wt
    ws = params.wall_d_safe_m
    for ob in walls:
        x1 = ob.x1_m
        y1 = ob.y1_m
        dx = ob.x2_m - x1
        dy = ob.y2_m - y1
        ll = dx * dx + dy * dy
        if ll > 0.0:
            t = ((px - x1) * dx + (py - y1) * dy) / ll
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            rx = px - x1 - t * dx
            ry = py - y1 - t * dy
        else:
            rx = px - x1
            ry = py - y1
        d2 = rx * rx + ry * ry
        if 0.0 < d2 < wt2:  # on the obstacle: no direction away from it
            d = math.sqrt(d2)
            near.append((d - ws, rx, ry, d, ws))
    rt = params.robot_threshold_m
    rs = params.robot_d_safe_m
    rt2 = rt * rt
    for x, y in robots:
        rx = px - x
        ry = py - y
        d2 = rx * rx + ry * ry
        if 0.0 < d2 < rt2:
            d = math.sqrt(d2)
            near.append((d - rs, rx, ry, d, rs))
    if not near:
        return vx, vy, tasks
    near.sort(key=lambda n: n[0])
    active = [False] * len(near)
    gain = params.avoid_gain_per_s
    stack: Sequence[Task] = tasks
    for _ in range(len(near)):
        new = False
        for k, (_m, rx, ry, _d, _s) in enumerate(near):
            if not active[k] and rx * vx + ry * vy < 0.0:
                active[k] = True
                new = True
        if not new:
            break
        # avoidance_task's sigma, J and e, from the closest point already found
        top = [Task(((rx / d, ry / d),), (gain * (s - d),), "avoid")
               for k, (_m, rx, ry, d, s) in enumerate(near) if active[k]]
        top.extend(tasks)
        stack = top
        vx, vy = nsb(stack)
    return vx, vy, stack
