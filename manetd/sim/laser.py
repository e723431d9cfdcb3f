"""Simulated Hokuyo URG-04LX laser: 682 beams over ~240 degrees, 0.02-5.6 m.

Beam k (0..681) is SCIP step ``44 + k``, at angle ``(step - 384) * 2 pi / 1024`` rad
in the sensor frame (counter-clockwise from forward, REP 103). Ranges are cast
against walls (segments) and other robots' bodies (circles); a beam without a
return within range reads ``inf``, like a real scan whose error codes the driver
maps to "no return". Optional Gaussian range noise (m, standard deviation).
"""

from __future__ import annotations

import math

import numpy as np

from manetd.geometry import FloatArray

URG_FIRST_STEP = 44
URG_LAST_STEP = 725
URG_FRONT_STEP = 384
URG_STEPS_PER_TURN = 1024
URG_MIN_RANGE_M = 0.02
URG_MAX_RANGE_M = 5.6


def urg_angles_rad() -> FloatArray:
    """Beam angles (rad, sensor frame) of the URG-04LX's 682 valid steps, in step order."""
    steps = np.arange(URG_FIRST_STEP, URG_LAST_STEP + 1, dtype=np.float64)
    return (steps - URG_FRONT_STEP) * (2.0 * math.pi / URG_STEPS_PER_TURN)


class LaserModel:
    """Ray caster of one laser type; stateless apart from its noise generator.

    Parameters
    ----------
    angles_rad:
        Beam angles in the sensor frame (rad); default the URG's 682 steps.
    min_range_m, max_range_m:
        Returns shorter than ``min_range_m`` or not within ``max_range_m`` read ``inf``.
    noise_m:
        Standard deviation (m) of Gaussian noise added to every return.
    rng:
        Noise source (only used when ``noise_m > 0``).
    """

    def __init__(self, angles_rad: FloatArray | None = None, min_range_m: float = URG_MIN_RANGE_M,
                 max_range_m: float = URG_MAX_RANGE_M, noise_m: float = 0.0,
                 rng: np.random.Generator | None = None) -> None:
        self.angles_rad = urg_angles_rad() if angles_rad is None else np.asarray(angles_rad, float)
        self.min_range_m = min_range_m
        self.max_range_m = max_range_m
        self.noise_m = noise_m
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._cos = np.cos(self.angles_rad)
        self._sin = np.sin(self.angles_rad)
        self._n = int(self.angles_rad.shape[0])
        steps = np.diff(self.angles_rad)
        # evenly spaced increasing beams (the URG): per-obstacle closed-form casting
        self._uniform = bool(self._n >= 2 and np.all(steps > 0)
                             and np.allclose(steps, steps[0], rtol=1e-9, atol=1e-12)
                             and self.angles_rad[-1] - self.angles_rad[0] < 2.0 * math.pi)
        self._a0 = float(self.angles_rad[0]) if self._n else 0.0
        self._da = float(steps[0]) if self._n >= 2 else 1.0
        self._cos_w = np.empty(self._n)
        self._sin_w = np.empty(self._n)

    def cast(self, x_m: float, y_m: float, theta_rad: float, walls: FloatArray,
             centres: FloatArray, radius_m: float) -> FloatArray:
        """Ranges (m, ``inf`` = no return) from a sensor at ``(x_m, y_m)`` heading
        ``theta_rad`` against ``walls`` (n, 4) and circles of ``radius_m`` at
        ``centres`` (k, 2). Callers may pass only walls and bodies that can be in
        range (see :meth:`manetd.sim.world.World.scan`); the result does not depend
        on it.

        Each wall and circle is cast only on the beams inside the angle it
        subtends, where the range has a closed form (the numerator of the
        ray/segment intersection is constant per wall), so one scan costs a few
        vector operations per nearby obstacle instead of beams x obstacles.
        """
        if self._uniform:
            with np.errstate(divide="ignore", invalid="ignore"):
                best = self._cast_uniform(x_m, y_m, theta_rad, walls, centres, radius_m)
        else:
            c, s = math.cos(theta_rad), math.sin(theta_rad)
            dx = c * self._cos - s * self._sin  # world-frame beam directions
            dy = s * self._cos + c * self._sin
            best = np.full(dx.shape[0], np.inf)
            if walls.shape[0]:
                best = np.minimum(best, _cast_segments(x_m, y_m, dx, dy, walls))
            if centres.shape[0]:
                best = np.minimum(best, _cast_circles(x_m, y_m, dx, dy, centres, radius_m))
        if self.noise_m > 0.0:
            hit = np.isfinite(best)
            best[hit] += self._rng.normal(0.0, self.noise_m, int(hit.sum()))
        best[(best < self.min_range_m) | (best > self.max_range_m)] = np.inf
        return best

    def _beam_slices(self, lo: float, hi: float) -> list[tuple[int, int]]:
        """Beam index ranges ``[i, j)`` whose sensor-frame angle lies in the arc from
        ``lo`` to ``hi`` (rad, wrapped, counter-clockwise, arc < 2 pi)."""
        pieces = [(lo, hi)] if lo <= hi else [(lo, math.pi), (-math.pi, hi)]
        out = []
        for a, b in pieces:
            i = max(0, math.ceil((a - self._a0) / self._da - 1e-9))
            j = min(self._n, math.floor((b - self._a0) / self._da + 1e-9) + 1)
            if j > i:
                out.append((i, j))
        return out

    def _cast_uniform(self, ox: float, oy: float, theta: float, walls: FloatArray,
                      centres: FloatArray, radius: float) -> FloatArray:
        best = np.full(self._n, np.inf)
        cos_b, sin_b = self._cos_w, self._sin_w
        c, s = math.cos(theta), math.sin(theta)
        # world-frame beam directions, as cos/sin of (theta + a_k)
        np.subtract(c * self._cos, s * self._sin, out=cos_b)
        np.add(s * self._cos, c * self._sin, out=sin_b)
        for x1, y1, x2, y2 in walls.tolist():
            ex, ey = x2 - x1, y2 - y1
            wx, wy = x1 - ox, y1 - oy
            num = wx * ey - wy * ex  # (P1 - O) x e: constant along the wall
            if abs(num) < 1e-12:
                continue  # sensor on the wall's line: the wall is seen edge-on
            a1 = math.atan2(wy, wx) - theta
            a2 = math.atan2(y2 - oy, x2 - ox) - theta
            a1 = math.remainder(a1, 2.0 * math.pi)
            a2 = math.remainder(a2, 2.0 * math.pi)
            # the wall subtends the shorter arc between its end points' bearings
            lo, hi = (a1, a2) if math.remainder(a2 - a1, 2.0 * math.pi) >= 0.0 else (a2, a1)
            for i, j in self._beam_slices(lo, hi):
                # inside the arc the hit is ahead (t > 0); an edge beam that rounding
                # puts behind reads 0, i.e. no return
                t = num / (ey * cos_b[i:j] - ex * sin_b[i:j])
                np.maximum(t, 0.0, out=t)
                np.minimum(best[i:j], t, out=best[i:j])
        for cx, cy in centres.tolist():
            qx, qy = cx - ox, cy - oy
            d2 = qx * qx + qy * qy
            if d2 <= radius * radius:
                continue  # inside the body: that is the sensor's own robot
            d = math.sqrt(d2)
            g = math.atan2(qy, qx) - theta
            half = math.asin(radius / d)
            lo = math.remainder(g - half, 2.0 * math.pi)
            hi = math.remainder(g + half, 2.0 * math.pi)
            for i, j in self._beam_slices(lo, hi):
                b = qx * cos_b[i:j] + qy * sin_b[i:j]
                disc = b * b - (d2 - radius * radius)
                np.maximum(disc, 0.0, out=disc)
                t = b - np.sqrt(disc)
                np.minimum(best[i:j], t, out=best[i:j])
        return best


def _cast_segments(ox: float, oy: float, dx: FloatArray, dy: FloatArray,
                   segs: FloatArray) -> FloatArray:
    """First hit (m) of each ray (unit direction ``dx, dy``) on the segments; inf if none."""
    x1 = segs[:, 0]
    y1 = segs[:, 1]
    ex = segs[:, 2] - x1
    ey = segs[:, 3] - y1
    wx = x1 - ox
    wy = y1 - oy
    den = np.multiply.outer(dx, ey) - np.multiply.outer(dy, ex)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        t = (wx * ey - wy * ex) * inv
        u = (np.multiply.outer(dy, wx) - np.multiply.outer(dx, wy)) * inv
    bad = (u < 0.0) | (u > 1.0) | (t < 0.0) | ~np.isfinite(t)
    t[bad] = np.inf
    return np.asarray(t.min(axis=1), dtype=np.float64)


def _cast_circles(ox: float, oy: float, dx: FloatArray, dy: FloatArray, centres: FloatArray,
                  radius: float) -> FloatArray:
    """First hit (m) of each ray on circles of ``radius`` at ``centres``; inf if none."""
    cx = centres[:, 0] - ox
    cy = centres[:, 1] - oy
    b = np.multiply.outer(dx, cx) + np.multiply.outer(dy, cy)
    c = cx * cx + cy * cy - radius * radius
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    t[~(disc >= 0.0) | (t < 0.0)] = np.inf
    return np.asarray(t.min(axis=1), dtype=np.float64)
