"""Every pair's mean link margin as one loop kernel (compiled by :mod:`manetd.sim.jit`).

:func:`pair_margins` fills ``out[i, j]`` (dB) with ``10 n log10(r_max / d_ij) -
wall_loss_db x (walls the segment i-j crosses)``, symmetric, ``+inf`` on the diagonal
(and for two nodes at the same place). A wall is crossed as
:func:`manetd.geometry.crosses` says (the link prior's test, compiled here): the
interiors of link and wall meet. Plain numpy costs a few microseconds a call however
small the arrays; the radio needs a dozen calls for six nodes every tick.
"""

from __future__ import annotations

import math

from manetd.geometry import FloatArray, crosses
from manetd.sim.jit import compiled

_crosses = compiled(crosses)


@compiled
def walls_crossed(ax: float, ay: float, rx: float, ry: float, walls: FloatArray) -> int:
    """How many of ``walls`` (rows ``x1, y1, x2, y2``) the segment from ``(ax, ay)``
    along ``(rx, ry)`` crosses."""
    k = 0
    for w in range(walls.shape[0]):
        x1, y1 = walls[w, 0], walls[w, 1]
        if _crosses(ax, ay, rx, ry, x1, y1, walls[w, 2] - x1, walls[w, 3] - y1):
            k += 1
    return k


@compiled
def pair_margins(xy: FloatArray, r_max_m: float, path_loss_exponent: float,
                 walls: FloatArray, wall_loss_db: float, out: FloatArray) -> None:
    """``out`` (N, N): mean margin (dB) of every pair at positions ``xy`` (N, 2)."""
    n = xy.shape[0]
    scale = 10.0 * path_loss_exponent
    for i in range(n):
        out[i, i] = math.inf
        for j in range(i + 1, n):
            rx, ry = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
            d = math.hypot(rx, ry)
            if d <= 0.0:
                m = math.inf
            else:
                m = scale * math.log10(r_max_m / d)
                if wall_loss_db != 0.0:
                    m -= wall_loss_db * walls_crossed(xy[i, 0], xy[i, 1], rx, ry, walls)
            out[i, j] = m
            out[j, i] = m


@compiled
def disk_quality(xy: FloatArray, r_max_m: float, inside: float, out: FloatArray) -> None:
    """``out`` (N, N): ``inside`` for every pair of ``xy`` (N, 2, m) at most ``r_max_m``
    apart, else 0; 0 on the diagonal (the disk radio; the distance is numpy's
    ``hypot``, the same function)."""
    n = xy.shape[0]
    for i in range(n):
        out[i, i] = 0.0
        for j in range(i + 1, n):
            d = math.hypot(xy[i, 0] - xy[j, 0], xy[i, 1] - xy[j, 1])
            v = inside if d <= r_max_m else 0.0
            out[i, j] = v
            out[j, i] = v
