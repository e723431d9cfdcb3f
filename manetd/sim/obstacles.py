"""The simulator's obstacle stage: every robot's blind-sector memory and obstacles of
a tick in one call (:func:`sim_obstacle_memory`).

With numba (the ``sim`` extra) the stage runs as the loop kernels of
:mod:`manetd.sim.memory_kernel` and :mod:`manetd.sim.obstacle_kernel`, the same
arithmetic as the daemon's numpy code;
without it, that numpy code itself (:class:`manetd.hw.obstacle_memory.ObstacleMemory`).
Either way the robots get the obstacles the daemon would extract.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from manetd.geometry import FloatArray, Obstacle, Pose
from manetd.hw.obstacle_memory import IntArray, MemoryParams, ObstacleMemory
from manetd.hw.obstacles import GAP_M, TOL_M, URG_MIN_RANGE_M, obstacles_by_scan
from manetd.sim.jit import compiled, is_compiled
from manetd.sim.memory_kernel import BoolArray, fill_memory, opening_starts
from manetd.sim.obstacle_kernel import extract_obstacles


class CompiledObstacleMemory(ObstacleMemory):
    """An :class:`~manetd.hw.obstacle_memory.ObstacleMemory` whose :meth:`obstacles`
    runs as compiled loops (same arguments, checks, state and results)."""

    def __init__(self, n_robots: int, reach_m: float, params: MemoryParams | None = None,
                 mount: Pose | None = None, min_range_m: float = URG_MIN_RANGE_M) -> None:
        super().__init__(n_robots, reach_m, params, mount, min_range_m)
        m = self.mount
        self._mount = np.array((m.x_m, m.y_m, m.theta_rad))
        # load the compiled kernels now, not in the first scan
        self.obstacles(np.zeros(0, dtype=np.intp), np.zeros((0, 2)), np.array((-1.0, 1.0)), [], 0.0)
        z = np.zeros
        memory_obstacles(z((0, 2)), z(0, dtype=np.intp), z((0, 3)), 0.0, self._owner, self._pts,
                         self._odometer, self._last_xy, self._has_pose, z(0, dtype=np.intp), z(0), 1.0, 0.0,
                         1.0, 0, 1.0, 1.0, 0.0, 1.0, 1.0, self._mount, z(2), GAP_M, TOL_M, 16)

    def obstacles(self, robots: Sequence[int] | IntArray, ranges_m: FloatArray, angles_rad: FloatArray,
                  poses: Sequence[Pose], now_s: float, *, max_obstacles: int = 16
                  ) -> list[list[Obstacle]]:
        rr, sec, rob, pz = self._checked(robots, ranges_m, angles_rad, poses)
        if not rr.shape[0]:
            return []
        pr = self.params
        self._owner, self._pts, rows, counts = memory_obstacles(
            rr, rob, pz, now_s, self._owner, self._pts, self._odometer, self._last_xy, self._has_pose,
            sec.kept, sec.kept_angles, sec.sign, sec.last, sec.width, sec.n_bins, sec.bin, self.reach_m,
            self.min_range_m, pr.max_age_s, pr.max_travel_m, self._mount, sec.all_angles, GAP_M, TOL_M,
            max_obstacles)
        return obstacles_by_scan(rows, counts.tolist())


@compiled
def memory_obstacles(rr: FloatArray, rob: IntArray, pz: FloatArray, now_s: float, owner: IntArray,
                     pts: FloatArray, odometer: FloatArray, last_xy: FloatArray, has_pose: BoolArray,
                     kept: IntArray, kept_angles: FloatArray, sign: float, last: float, width: float,
                     n_bins: int, bin_rad: float, reach_m: float, min_range_m: float, max_age_s: float,
                     max_travel_m: float, mount: FloatArray, all_angles: FloatArray, gap_m: float,
                     tol_m: float, max_obstacles: int
                     ) -> tuple[IntArray, FloatArray, FloatArray, IntArray]:
    """:func:`~manetd.sim.memory_kernel.fill_memory`,
    :func:`~manetd.sim.memory_kernel.opening_starts` (every scan from beam 0 without a
    blind sector) and :func:`~manetd.sim.obstacle_kernel.extract_obstacles` in one
    compiled call (one dispatch a tick, no temporaries in Python): the new memory
    (``owner``, ``pts``), the obstacle rows and their count per scan."""
    filled = np.empty((rr.shape[0], rr.shape[1] + n_bins))
    new_owner, new_pts = fill_memory(rr, rob, pz, now_s, owner, pts, odometer, last_xy, has_pose, kept,
                                     kept_angles, sign, last, width, n_bins, bin_rad, reach_m, min_range_m,
                                     max_age_s, max_travel_m, mount, filled)
    start = opening_starts(filled, min_range_m, reach_m)
    if not n_bins:
        start[:] = 0
    rows, counts = extract_obstacles(filled, all_angles, start, pz, reach_m, min_range_m, mount, gap_m,
                                     tol_m, max_obstacles)
    return new_owner, new_pts, rows, counts


def sim_obstacle_memory(n_robots: int, reach_m: float) -> ObstacleMemory:
    """The obstacle memory of ``n_robots`` robots, obstacles within ``reach_m`` (m):
    compiled when numba is installed."""
    if is_compiled(fill_memory):
        return CompiledObstacleMemory(n_robots, reach_m)
    return ObstacleMemory(n_robots, reach_m)
