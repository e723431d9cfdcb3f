"""Gaps between round bodies and walls as one loop kernel (compiled by :mod:`manetd.sim.jit`).

:func:`body_gaps` gives, for each body centre, the gap (m) from its edge to the
nearest wall and to the nearest other body: what the world's clearance figure and its
contact test need every tick.
"""

from __future__ import annotations

import math

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled
from manetd.sim.laser_kernel import IntArray, segment_distance


@compiled
def body_gaps(points: FloatArray, own: IntArray, walls: FloatArray, centres: FloatArray,
              radius_m: float, out: FloatArray) -> None:
    """``out[j]`` = gap (m) from the edge of a body of ``radius_m`` at ``points[j]``
    to the nearest wall (rows ``x1, y1, x2, y2``) and to the nearest body of the same
    radius at ``centres`` other than ``centres[own[j]]`` (itself; -1: none);
    ``inf`` when there is neither. ``points`` and ``centres`` are rows whose first two
    columns are x, y (m): an (N, 2) array or the world's (N, 3) state."""
    for j in range(points.shape[0]):
        px, py = points[j, 0], points[j, 1]
        best = math.inf
        for w in range(walls.shape[0]):
            d = segment_distance(px, py, walls[w, 0], walls[w, 1], walls[w, 2] - walls[w, 0],
                                 walls[w, 3] - walls[w, 1]) - radius_m
            best = min(best, d)
        for m in range(centres.shape[0]):
            if m != own[j]:
                d = math.hypot(centres[m, 0] - px, centres[m, 1] - py) - 2.0 * radius_m
                best = min(best, d)
        out[j] = best
