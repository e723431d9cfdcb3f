"""Plane geometry shared by control, simulation and localization (SI units: m, rad).

Walls and segment obstacles are arrays of shape (n, 4): rows ``x1, y1, x2, y2`` in m.
Functions here are pure and vectorised with numpy where they run per scan or per tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, init=False)
class Pose:
    """Planar pose in the world frame: position (m) and heading (rad, (-pi, pi],
    counter-clockwise from +x, REP 103)."""

    x_m: float
    y_m: float
    theta_rad: float

    def __init__(self, x_m: float, y_m: float, theta_rad: float) -> None:
        # every node's pose is made every tick: the slot descriptors store the fields
        # directly, a quarter of the frozen dataclass's object.__setattr__ per field
        _set_x(self, x_m)
        _set_y(self, y_m)
        _set_theta(self, theta_rad)


_set_x = Pose.__dict__["x_m"].__set__
_set_y = Pose.__dict__["y_m"].__set__
_set_theta = Pose.__dict__["theta_rad"].__set__


class Obstacle(NamedTuple):
    """A point (``x1 == x2 and y1 == y2``) or segment obstacle in the world frame (m).

    A named tuple: a scan makes up to ``max_obstacles`` of them per robot per tick,
    and a tuple is made several times faster than a frozen dataclass."""

    x1_m: float
    y1_m: float
    x2_m: float
    y2_m: float

    @classmethod
    def point(cls, x_m: float, y_m: float) -> Obstacle:
        return cls(x_m, y_m, x_m, y_m)

    def closest_point(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Closest point (m) of the obstacle to ``(x_m, y_m)``."""
        return closest_point_on_segment(x_m, y_m, self.x1_m, self.y1_m, self.x2_m, self.y2_m)


def wrap_angle(a: float) -> float:
    """Angle ``a`` (rad) wrapped into (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def closest_point_on_segment(
    px: float, py: float, x1: float, y1: float, x2: float, y2: float
) -> tuple[float, float]:
    """Closest point (m) to ``(px, py)`` on segment ``(x1, y1)-(x2, y2)``; a
    zero-length segment is its single point."""
    dx, dy = x2 - x1, y2 - y1
    ll = dx * dx + dy * dy
    if ll <= 0.0:
        return x1, y1
    t = ((px - x1) * dx + (py - y1) * dy) / ll
    t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
    return x1 + t * dx, y1 + t * dy


def distance_to_segments(px: float, py: float, segs: FloatArray) -> FloatArray:
    """Distance (m) from point ``(px, py)`` to each segment row of ``segs`` (n, 4)."""
    x1, y1, x2, y2 = segs[:, 0], segs[:, 1], segs[:, 2], segs[:, 3]
    dx, dy = x2 - x1, y2 - y1
    ll = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(ll > 0.0, ((px - x1) * dx + (py - y1) * dy) / np.where(ll > 0, ll, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    cx, cy = x1 + t * dx, y1 + t * dy
    return np.asarray(np.hypot(px - cx, py - cy), dtype=np.float64)


def raycast(
    ox: float, oy: float, angles: FloatArray, segs: FloatArray, max_range: float
) -> FloatArray:
    """Range (m) along each ray from ``(ox, oy)`` at world ``angles`` (rad) to the first
    segment hit; ``inf`` where nothing lies within ``max_range``.

    Vectorised over rays x segments (the simulated laser's 682 steps at once).
    """
    n = angles.shape[0]
    if segs.shape[0] == 0:
        return np.full(n, np.inf)
    dx = np.cos(angles)[:, None]
    dy = np.sin(angles)[:, None]
    x1, y1 = segs[None, :, 0], segs[None, :, 1]
    ex, ey = segs[None, :, 2] - x1, segs[None, :, 3] - y1
    wx, wy = x1 - ox, y1 - oy
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / den  # along the ray
        u = (wx * dy - wy * dx) / den  # along the segment
    hit = (np.abs(den) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0) & (t <= max_range)
    t = np.where(hit, t, np.inf)
    return np.asarray(t.min(axis=1), dtype=np.float64)


def raycast_circles(
    ox: float, oy: float, angles: FloatArray, centres: FloatArray, radius: float,
    max_range: float,
) -> FloatArray:
    """Range (m) along each ray to the first of the circles (robot bodies) of
    ``radius`` (m) at ``centres`` (k, 2); ``inf`` where none is hit."""
    n = angles.shape[0]
    if centres.shape[0] == 0:
        return np.full(n, np.inf)
    dx = np.cos(angles)[:, None]
    dy = np.sin(angles)[:, None]
    cx = centres[None, :, 0] - ox
    cy = centres[None, :, 1] - oy
    b = dx * cx + dy * cy
    c = cx * cx + cy * cy - radius * radius
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    hit = (disc >= 0.0) & (t >= 0.0) & (t <= max_range)
    t = np.where(hit, t, np.inf)
    return np.asarray(t.min(axis=1), dtype=np.float64)


def crosses(ax: float, ay: float, rx: float, ry: float,
            x1: float, y1: float, ex: float, ey: float) -> bool:
    """Whether the segment from ``(ax, ay)`` along ``(rx, ry)`` crosses the wall from
    ``(x1, y1)`` along ``(ex, ey)`` (m): their interiors meet. Touching an end of
    either does not count (a link through the vertex of a corner crosses neither of
    its walls there, a link ending on a wall does not cross it); parallel ones never
    cross. The one wall test of the link prior
    (:meth:`manetd.mission.linkprior.LinkPrior.walls_crossed`) and the radio
    (:func:`manetd.sim.radio_kernel.walls_crossed`, compiled)."""
    den = rx * ey - ry * ex
    if abs(den) <= 1e-12:
        return False
    wx, wy = x1 - ax, y1 - ay
    t = (wx * ey - wy * ex) / den  # along the segment
    u = (wx * ry - wy * rx) / den  # along the wall
    return 0.0 < t < 1.0 and 0.0 < u < 1.0
