"""The bypass: a node held still by avoidance far from its target steps aside.

The purely local NSB stack cannot free a robot pinned between a wall and another
robot (or between two robots): the avoidance tasks cancel its behaviour's velocity.
:class:`StuckWatch` notices that (``stuck_time_s`` of near standstill, avoidance
active, target farther than ``3 * waypoint_tolerance_m``) and, for
``bypass_time_s``, replaces the node's tasks by one goal task away from the closest
obstacle (:meth:`StuckWatch.bypass_task`); then the behaviour resumes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from manetd.control.tasks import Task, goal_task
from manetd.geometry import Obstacle
from manetd.mission.params import BrainParams

_hypot = math.hypot


class StuckWatch:
    """One node's stuck detector and bypass state (times in s, directions unit)."""

    def __init__(self, params: BrainParams) -> None:
        self.params = params
        self.bypass_until_s = -math.inf
        """Until when (s) the node steps aside (``-inf``: not stepping aside)."""
        self.bypasses = 0
        """Times the node stepped aside after being held still by avoidance."""
        self._stuck_since_s: float | None = None
        self._bypass_dir = (0.0, 0.0)

    def bypass_task(self, px: float, py: float) -> Task:
        """The goal task (m, at ``goal_gain_per_s``) one metre away from the closest
        obstacle, from the node at (px, py) (m)."""
        bx, by = self._bypass_dir
        return goal_task(px, py, px + bx, py + by, self.params.goal_gain_per_s, "bypass")

    def watch(self, now_s: float, px: float, py: float, vx: float, vy: float, n_tasks: int, n_stack: int,
              tgt: tuple[float, float] | None, walls: Sequence[Obstacle],
              robots: Sequence[tuple[float, float]]) -> None:
        """Note a tick at (px, py) (m) moving at (vx, vy) (m/s) with ``n_tasks`` own
        tasks under ``n_stack`` solved ones (more: avoidance is active), towards
        ``tgt`` (m); once held still for ``stuck_time_s``, start a bypass away from the
        closest of ``walls`` and ``robots`` (a robot pinned by another robot in the
        middle of a corridor steps away from that robot, not from a far wall)."""
        p = self.params
        blocked = (n_stack > n_tasks and now_s >= self.bypass_until_s and tgt is not None
                   and _hypot(vx, vy) < p.stuck_speed_fraction * p.v_max_mps
                   and _hypot(tgt[0] - px, tgt[1] - py) > 3.0 * p.waypoint_tolerance_m)
        if not blocked:
            self._stuck_since_s = None
            return
        if self._stuck_since_s is None:
            self._stuck_since_s = now_s
            return
        if now_s - self._stuck_since_s < p.stuck_time_s:
            return
        best = math.inf
        away = (0.0, 0.0)
        points = [ob.closest_point(px, py) for ob in walls]
        points.extend(robots)
        for qx, qy in points:
            d = _hypot(px - qx, py - qy)
            if 0.0 < d < best:
                best, away = d, ((px - qx) / d, (py - qy) / d)
        self._stuck_since_s = None
        if best < math.inf:
            self.bypasses += 1
            self._bypass_dir = away
            self.bypass_until_s = now_s + p.bypass_time_s
