"""The simulated laser's ray casting as one loop kernel (compiled by :mod:`manetd.sim.jit`).

:func:`cast_beams` lowers ``out[s, b]`` (m) to the range at which beam ``b`` of
sensor ``s`` first meets a wall segment or a round body. Beam ``b`` points at
``theta + angle_b`` in the world frame (``cos_a[b] = cos(angle_b)``, ``sin_a[b] =
sin(angle_b)``), so its direction is ``(c cos_a - s sin_a, s cos_a + c sin_a)`` with
``c, s = cos(theta), sin(theta)``.

With evenly spaced increasing beams (``uniform``: ``angle_b = a0 + b da``) each wall
and body is cast only on the beams inside the arc it subtends, where every beam hits
it and the range has a closed form; otherwise every beam is tested (ray/segment
parameter ``u`` in [0, 1], ray/circle discriminant >= 0). Ranges are not limited
here: the caller drops what a real sensor would not return.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.intp]

_TWO_PI = 2.0 * math.pi


@compiled
def _wrap(a: float) -> float:
    """``a`` (rad) wrapped into [-pi, pi)."""
    return a - _TWO_PI * math.floor(a / _TWO_PI + 0.5)


@compiled
def _first_beam(a: float, a0: float, da: float) -> int:
    """Index of the first uniform beam at an angle >= ``a`` (rad), not below 0."""
    return max(0, math.ceil((a - a0) / da - 1e-9))


@compiled
def _end_beam(a: float, a0: float, da: float, n: int) -> int:
    """One past the last uniform beam at an angle <= ``a`` (rad), at most ``n``."""
    return min(n, math.floor((a - a0) / da + 1e-9) + 1)


@compiled
def segment_distance(px: float, py: float, x1: float, y1: float, ex: float, ey: float) -> float:
    """Distance (m) from ``(px, py)`` to the segment from ``(x1, y1)`` along ``(ex, ey)``."""
    ll = ex * ex + ey * ey
    t = 0.0 if ll <= 0.0 else min(1.0, max(0.0, ((px - x1) * ex + (py - y1) * ey) / ll))
    return math.hypot(px - x1 - t * ex, py - y1 - t * ey)


@compiled
def _cast_wall(sensors: FloatArray, k: int, walls: FloatArray, w: int, cos_a: FloatArray,
               sin_a: FloatArray, uniform: bool, a0: float, da: float, out: FloatArray) -> None:
    """Lower sensor ``k``'s row of ``out`` to its beams' hits on wall ``w``."""
    n = cos_a.shape[0]
    pi = math.pi
    ox, oy, th = sensors[k, 0], sensors[k, 1], sensors[k, 2]
    x1, y1 = walls[w, 0], walls[w, 1]
    ex, ey = walls[w, 2] - x1, walls[w, 3] - y1
    wx, wy = x1 - ox, y1 - oy
    num = wx * ey - wy * ex  # (P1 - O) x e: constant along the wall
    if abs(num) < 1e-12:  # the sensor on the wall's line: seen edge-on
        return
    c, s = math.cos(th), math.sin(th)
    # d x e = cos_a (ey c - ex s) - sin_a (ey s + ex c); (P1 - O) x d likewise
    p, q = ey * c - ex * s, ey * s + ex * c
    pu, qu = wy * c - wx * s, wy * s + wx * c
    row = out[k]
    if uniform:
        a1 = _wrap(math.atan2(wy, wx) - th)
        a2 = _wrap(math.atan2(wy + ey, wx + ex) - th)
        # the wall subtends the shorter arc between its end points' bearings
        lo, hi = (a1, a2) if _wrap(a2 - a1) >= 0.0 else (a2, a1)
        pieces = 1 if lo <= hi else 2  # an arc across +-pi is two pieces
        for piece in range(pieces):
            p_lo = lo if piece == 0 else -pi
            p_hi = hi if pieces == 1 else (pi if piece == 0 else hi)
            for b in range(_first_beam(p_lo, a0, da), _end_beam(p_hi, a0, da, n)):
                t = num / (cos_a[b] * p - sin_a[b] * q)
                if 0.0 < t < row[b]:  # rounding may put an edge beam behind
                    row[b] = t
    else:
        for b in range(n):
            den = cos_a[b] * p - sin_a[b] * q
            if den == 0.0:
                continue
            t = num / den
            u = -(cos_a[b] * pu - sin_a[b] * qu) / den
            if 0.0 <= t < row[b] and 0.0 <= u <= 1.0:
                row[b] = t


@compiled
def _cast_circle(sensors: FloatArray, k: int, qx: float, qy: float, radius_m: float,
                 cos_a: FloatArray, sin_a: FloatArray, uniform: bool, a0: float, da: float,
                 out: FloatArray) -> None:
    """Lower sensor ``k``'s row of ``out`` to its beams' hits on the circle of
    ``radius_m`` whose centre is ``(qx, qy)`` (m) from the sensor."""
    n = cos_a.shape[0]
    r2 = radius_m * radius_m
    d2 = qx * qx + qy * qy
    if d2 <= r2:  # the sensor inside the circle: its own body
        return
    th = sensors[k, 2]
    c, s = math.cos(th), math.sin(th)
    # q . d = cos_a (qx c + qy s) + sin_a (qy c - qx s)
    u, v = qx * c + qy * s, qy * c - qx * s
    cc = d2 - r2
    row = out[k]
    if uniform:
        # a body off the sensor's own subtends at most 60 deg, less than the blind
        # sector behind the sensor: the part of its arc past +-pi holds no beam
        half = math.asin(radius_m / math.sqrt(d2))
        lo = _wrap(math.atan2(qy, qx) - th - half)
        first, end = _first_beam(lo, a0, da), _end_beam(lo + 2.0 * half, a0, da, n)
    else:
        first, end = 0, n
    for b in range(first, end):
        bb = cos_a[b] * u + sin_a[b] * v
        disc = bb * bb - cc
        if disc < 0.0:
            if not uniform:
                continue
            disc = 0.0  # inside the arc: a tangent that rounding missed
        t = bb - math.sqrt(disc)
        if 0.0 <= t < row[b]:
            row[b] = t


@compiled
def cast_beams(sensors: FloatArray, own: IntArray, walls: FloatArray, centres: FloatArray,
               radius_m: float, reach_m: float, cos_a: FloatArray, sin_a: FloatArray,
               uniform: bool, a0: float, da: float, out: FloatArray) -> None:
    """Lower ``out`` (S, beams), in place, to the first hit (m) of each beam of sensor
    ``s`` (``sensors[s] = x_m, y_m, theta_rad``) on the walls (rows ``x1, y1, x2,
    y2``, m) and on the circles of ``radius_m`` at ``centres`` (m) that come within
    ``reach_m`` of it, except ``centres[own[s]]`` (its own body; ``own[s] < 0``:
    none). A sensor inside a circle does not see it; a wall seen edge-on is not
    seen. Every return nearer than ``reach_m`` is found; farther ones may be."""
    for k in range(sensors.shape[0]):
        ox, oy = sensors[k, 0], sensors[k, 1]
        for w in range(walls.shape[0]):
            if segment_distance(ox, oy, walls[w, 0], walls[w, 1], walls[w, 2] - walls[w, 0],
                                 walls[w, 3] - walls[w, 1]) <= reach_m:
                _cast_wall(sensors, k, walls, w, cos_a, sin_a, uniform, a0, da, out)
        near = (reach_m + radius_m) ** 2
        for m in range(centres.shape[0]):
            qx, qy = centres[m, 0] - ox, centres[m, 1] - oy
            if m != own[k] and qx * qx + qy * qy < near:
                _cast_circle(sensors, k, qx, qy, radius_m, cos_a, sin_a, uniform, a0, da, out)


@compiled
def count_returns(best: FloatArray) -> int:
    """Beams of the scans ``best`` (S, beams) with a return (a finite range)."""
    n = 0
    for s in range(best.shape[0]):
        for b in range(best.shape[1]):
            if best[s, b] < math.inf:
                n += 1
    return n


@compiled
def finish_returns(best: FloatArray, noise_m: FloatArray, min_range_m: float, max_range_m: float) -> None:
    """In place: each return of ``best`` (S, beams; scan after scan, beam after beam)
    plus its draw of ``noise_m`` (one per return, in that order; empty: no noise), then
    ``inf`` where it is shorter than ``min_range_m`` or longer than ``max_range_m`` (m)."""
    k = 0
    noisy = noise_m.size > 0
    for s in range(best.shape[0]):
        for b in range(best.shape[1]):
            r = best[s, b]
            if r < math.inf:
                if noisy:
                    r += noise_m[k]
                    k += 1
                best[s, b] = math.inf if r < min_range_m or r > max_range_m else r
