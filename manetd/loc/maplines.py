"""Line features of a known map: each wall of a :class:`manetd.worldmap.WorldMap` as
an infinite line ``(alpha, r)`` in the world frame plus its extent (m, rad).

``alpha_rad`` is the direction of the normal from the world origin to the line,
``r_m >= 0`` the distance of the line from the origin (the same convention as
:mod:`manetd.loc.lines`, in the world frame instead of the laser frame). The wall's
extent is kept as its first end point, unit direction and length, so a matched
observation can be checked to lie on the wall and not on its infinite extension.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.worldmap import WorldMap

_MIN_WALL_M = 1e-6


@dataclass(frozen=True)
class MapLines:
    """For ``w`` walls: ``alpha_rad`` (w,), ``r_m`` (w,), ``start`` (w, 2) first end
    point (m), ``direction`` (w, 2) unit vector along the wall, ``length_m`` (w,),
    ``cos_alpha`` / ``sin_alpha`` (w,); row ``i`` is
    ``wall_index[i]`` of the map (zero-length walls are left out). For the filter's
    matching: ``normals`` (w, 2) ``cos_alpha, sin_alpha``; ``features`` (w, 5) ``cos,
    sin, cos^2, 2 cos sin, sin^2`` of alpha; ``along`` (3, w) the rows
    ``ux, uy, -(start . u)`` (a point's along-wall coordinate from the first end is
    ``(x, y, 1) . along``); ``packed`` (w, 8) the rows ``alpha_rad, r_m, cos_alpha,
    sin_alpha, along..., length_m`` of each wall in one array (for compiled loops)."""

    alpha_rad: FloatArray = field(repr=False)
    r_m: FloatArray = field(repr=False)
    start: FloatArray = field(repr=False)
    direction: FloatArray = field(repr=False)
    length_m: FloatArray = field(repr=False)
    wall_index: npt.NDArray[np.int64] = field(repr=False)
    cos_alpha: FloatArray = field(init=False, repr=False)
    sin_alpha: FloatArray = field(init=False, repr=False)
    normals: FloatArray = field(init=False, repr=False)
    features: FloatArray = field(init=False, repr=False)
    along: FloatArray = field(init=False, repr=False)
    packed: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        c, s = np.cos(self.alpha_rad), np.sin(self.alpha_rad)
        object.__setattr__(self, "cos_alpha", c)
        object.__setattr__(self, "sin_alpha", s)
        object.__setattr__(self, "normals", np.stack((c, s), axis=1))
        object.__setattr__(self, "features", np.stack((c, s, c * c, 2.0 * c * s, s * s), axis=1))
        u = self.direction
        object.__setattr__(self, "along",
                           np.stack((u[:, 0], u[:, 1], -(self.start * u).sum(axis=1))))
        object.__setattr__(self, "packed", np.ascontiguousarray(np.concatenate(
            (np.stack((self.alpha_rad, self.r_m, c, s)), self.along, self.length_m[None, :])).T))

    def __len__(self) -> int:
        return int(self.r_m.shape[0])


def map_lines(world_map: WorldMap) -> MapLines:
    """The line features of every wall of ``world_map`` that has a length."""
    w = world_map.walls
    ex, ey = w[:, 2] - w[:, 0], w[:, 3] - w[:, 1]
    length = np.hypot(ex, ey)
    keep = np.flatnonzero(length > _MIN_WALL_M)
    w, ex, ey, length = w[keep], ex[keep], ey[keep], length[keep]
    ux, uy = ex / length, ey / length
    # normal (uy, -ux); pick its sign so that r >= 0
    nx, ny = uy, -ux
    r = w[:, 0] * nx + w[:, 1] * ny
    flip = r < 0.0
    nx, ny, r = np.where(flip, -nx, nx), np.where(flip, -ny, ny), np.abs(r)
    alpha = np.arctan2(ny, nx)
    alpha = np.where(alpha <= -math.pi, alpha + 2.0 * math.pi, alpha)
    return MapLines(alpha, r, w[:, 0:2].copy(), np.stack((ux, uy), axis=1), length,
                    keep.astype(np.int64))
