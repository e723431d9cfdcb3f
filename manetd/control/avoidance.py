"""Obstacle avoidance on top of the NSB priority stack (:mod:`manetd.control.nsb`; SI
units): for each obstacle closer than :attr:`AvoidanceParams.threshold_m` an avoidance
task (:func:`manetd.control.tasks.avoidance_task`) that goes above the mission's tasks
when the mission's velocity would close on it; :func:`nsb_with_avoidance_stack` is the
form the Brain calls every tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from manetd.control.nsb import RCOND, nsb
from manetd.control.tasks import Task, _task_unchecked
from manetd.geometry import Obstacle

_hypot = math.hypot


@dataclass(frozen=True, slots=True)
class AvoidanceParams:
    """Obstacle avoidance settings.

    Attributes
    ----------
    threshold_m:
        An obstacle closer than this (m, closest point) may activate its task.
    d_safe_m:
        Desired distance (m) sigma_d of an active avoidance task.
    gain_per_s:
        Gain Lambda (1/s) of the avoidance tasks.
    """

    threshold_m: float = field(default=0.3, metadata={"gt": 0.0, "doc": "m"})
    d_safe_m: float = field(default=0.15, metadata={"ge": 0.0, "doc": "m"})
    gain_per_s: float = field(default=2.0, metadata={"gt": 0.0, "doc": "1/s"})

    def __post_init__(self) -> None:
        checks = (
            ("threshold_m", self.threshold_m, self.threshold_m > 0.0, "> 0 m"),
            ("d_safe_m", self.d_safe_m, self.d_safe_m >= 0.0, ">= 0 m"),
            ("gain_per_s", self.gain_per_s, self.gain_per_s > 0.0, "> 0 1/s"),
        )
        for name, value, ok, want in checks:
            if not (math.isfinite(value) and ok):
                raise ValueError(f"AvoidanceParams.{name} must be a finite number {want}, got {value!r}")


@dataclass(frozen=True, slots=True)
class AvoidanceResult:
    """Outcome of :func:`nsb_with_avoidance_detail`: velocity ``vx, vy`` (m/s) and the
    indices (into the obstacle sequence) of the obstacles whose avoidance task was
    active, closest first."""

    vx: float
    vy: float
    active: tuple[int, ...]


def _avoid(
    px: float, py: float, tasks: Sequence[Task], obstacles: Sequence[Obstacle], params: AvoidanceParams,
    rcond: float, points: Sequence[tuple[float, float]] = (), point_params: AvoidanceParams | None = None,
) -> tuple[float, float, list[tuple[float, int, Task]], Sequence[Task]]:
    """Velocity (m/s), the active obstacles as (margin, index, task) most critical
    first (margin = d - d_safe, m) and the task stack that gave the velocity.
    ``points`` (m) are point obstacles with ``point_params`` (default ``params``);
    their indices follow those of ``obstacles``."""
    vx, vy = nsb(tasks, rcond)
    threshold = params.threshold_m
    t2 = 2.0 * threshold * threshold  # a generous bound; the test on d below decides
    ds = params.d_safe_m
    # (margin, index, r_x, r_y, d, d_safe), r from obstacle to robot
    pending: list[tuple[float, int, float, float, float, float]] = []
    i = -1
    for x1, y1, x2, y2 in obstacles:  # Obstacle is a named tuple: unpacking is cheapest
        i += 1
        # closest point of the segment (x1, y1)-(x2, y2), inline (hot path)
        dx = x2 - x1
        dy = y2 - y1
        rx = px - x1
        ry = py - y1
        ll = dx * dx + dy * dy
        if ll > 0.0:
            t = (rx * dx + ry * dy) / ll
            if t >= 1.0:
                rx -= dx
                ry -= dy
            elif t > 0.0:
                rx -= t * dx
                ry -= t * dy
        d2 = rx * rx + ry * ry
        if d2 < t2:  # squares first: most obstacles are far, no square root for them
            d = _hypot(rx, ry)
            if d < threshold:
                pending.append((d - ds, i, rx, ry, d, ds))
    if points:
        pp = params if point_params is None else point_params
        threshold = pp.threshold_m
        t2 = 2.0 * threshold * threshold
        ds = pp.d_safe_m
        for x, y in points:
            i += 1
            rx = px - x
            ry = py - y
            if rx * rx + ry * ry < t2:
                d = _hypot(rx, ry)
                if d < threshold:
                    pending.append((d - ds, i, rx, ry, d, ds))
    active: list[tuple[float, int, Task]] = []
    if not pending:
        return vx, vy, active, tasks
    gain = params.gain_per_s
    pgain = gain if point_params is None else point_params.gain_per_s
    n_obs = len(obstacles)
    stack: Sequence[Task] = tasks
    while pending:
        still = []
        for item in pending:
            m, i, rx, ry, d, s = item
            if rx * vx + ry * vy < 0.0:
                # avoidance_task(px, py, obstacle i, d_safe, gain), from the cached r
                g = gain if i < n_obs else pgain
                active.append((m, i, _task_unchecked(((rx / d, ry / d),), (g * (s - d),), "avoid")))
            else:
                still.append(item)
        if len(still) == len(pending):
            break  # nothing new activated
        pending = still
        if len(active) > 1:
            active.sort(key=_first_two)
        top = [a[2] for a in active]
        top.extend(tasks)
        stack = top
        vx, vy = nsb(stack, rcond)
    return vx, vy, active, stack


def _first_two(a: tuple[float, int, Task]) -> tuple[float, int]:
    return a[0], a[1]


def nsb_with_avoidance_detail(
    px: float, py: float, tasks: Sequence[Task], obstacles: Sequence[Obstacle], params: AvoidanceParams,
    rcond: float = RCOND,
) -> AvoidanceResult:
    """:func:`nsb_with_avoidance`, also telling which obstacles were active."""
    vx, vy, active, _stack = _avoid(px, py, tasks, obstacles, params, rcond)
    return AvoidanceResult(vx, vy, tuple(a[1] for a in active))


def nsb_with_avoidance(
    px: float, py: float, tasks: Sequence[Task], obstacles: Sequence[Obstacle], params: AvoidanceParams,
    rcond: float = RCOND,
) -> tuple[float, float]:
    """Point velocity (m/s) of ``tasks`` with obstacle avoidance at top priority.

    The nominal v = nsb(tasks) is computed first. Every obstacle whose closest
    point is nearer than ``params.threshold_m`` to the robot at ``(px, py)`` (m)
    AND that v moves towards (r_hat . v < 0, r_hat from the obstacle to the
    robot) gets an avoidance task (:func:`manetd.control.tasks.avoidance_task`)
    at top priority, closest first; v is recomputed, and this repeats until no
    new obstacle activates (at most once per near obstacle). An activated
    obstacle stays active within the call. A robot exactly on an obstacle
    (no direction away from it) does not activate it.
    """
    vx, vy, _active, _stack = _avoid(px, py, tasks, obstacles, params, rcond)
    return vx, vy


def nsb_with_avoidance_stack(
    px: float, py: float, tasks: Sequence[Task], obstacles: Sequence[Obstacle], params: AvoidanceParams,
    points: Sequence[tuple[float, float]] = (), point_params: AvoidanceParams | None = None,
    rcond: float = RCOND,
) -> tuple[float, float, Sequence[Task]]:
    """:func:`nsb_with_avoidance` with a second group of obstacles that has its own
    settings, and the task stack that gave the velocity.

    ``obstacles`` (segments or points) use ``params``; ``points`` (m, e.g. other
    robots' positions) are point obstacles using ``point_params`` (``params`` when
    None). Across both groups the most critical obstacle comes first: smallest
    ``distance - d_safe_m`` (for one group that is the closest first, as in
    :func:`nsb_with_avoidance`). Returns ``(vx, vy, stack)``: the velocity (m/s, not
    saturated) and the tasks it came from, active avoidance tasks first (``tasks``
    itself when none is active).
    """
    vx, vy, _active, stack = _avoid(px, py, tasks, obstacles, params, rcond, points, point_params)
    return vx, vy, stack
