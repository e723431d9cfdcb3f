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
            best += self._rng.normal(0.0, self.noise_m, best.shape[0])  # inf stays inf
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
        two_pi = 2.0 * math.pi
        rem = math.remainder
        atan2 = math.atan2
        # one row per (obstacle, beam slice): beams i..j, and the obstacle's constants
        starts: list[int] = []
        stops: list[int] = []
        wall_rows: list[tuple[float, float, float]] = []  # num, ex, ey
        for x1, y1, x2, y2 in walls.tolist():
            ex, ey = x2 - x1, y2 - y1
            wx, wy = x1 - ox, y1 - oy
            num = wx * ey - wy * ex  # (P1 - O) x e: constant along the wall
            if abs(num) < 1e-12:
                continue  # sensor on the wall's line: the wall is seen edge-on
            a1 = rem(atan2(wy, wx) - theta, two_pi)
            a2 = rem(atan2(y2 - oy, x2 - ox) - theta, two_pi)
            # the wall subtends the shorter arc between its end points' bearings
            lo, hi = (a1, a2) if rem(a2 - a1, two_pi) >= 0.0 else (a2, a1)
            for i, j in self._beam_slices(lo, hi):
                starts.append(i)
                stops.append(j)
                wall_rows.append((num, ex, ey))
        nw = len(starts)
        # circles, vectorised: a body that does not overlap the sensor's own (d >= 2 r)
        # subtends at most 60 degrees, less than the blind sector behind the sensor,
        # so the piece of an arc that wraps past +-pi never holds a beam
        cq = centres - (ox, oy)
        d2c = cq[:, 0] * cq[:, 0] + cq[:, 1] * cq[:, 1]
        r2 = radius * radius
        keep = d2c > r2  # inside the body: that is the sensor's own robot
        cq, d2c = cq[keep], d2c[keep]
        nc = 0
        if d2c.size:
            g = np.arctan2(cq[:, 1], cq[:, 0]) - theta
            half = np.arcsin(radius / np.sqrt(d2c))
            c_lo = np.remainder(g - half + math.pi, two_pi) - math.pi
            c_hi = c_lo + 2.0 * half
            ci = np.maximum(np.ceil((c_lo - self._a0) / self._da - 1e-9), 0.0)
            cj = np.minimum(np.floor((c_hi - self._a0) / self._da + 1e-9) + 1.0, self._n)
            ok = cj > ci
            if ok.any():
                ci_l = ci[ok].astype(np.int64).tolist()
                cj_l = cj[ok].astype(np.int64).tolist()
                starts.extend(ci_l)
                stops.extend(cj_l)
                cq, d2c = cq[ok], d2c[ok]
                nc = len(ci_l)
        if not starts:
            return best
        st = np.asarray(starts)
        ln = np.asarray(stops) - st
        total = int(ln.sum())
        if total == 0:
            return best
        first = np.cumsum(ln) - ln
        idx = np.arange(total) - np.repeat(first - st, ln)
        t = np.empty(total)
        cb = cos_b[idx]
        sb = sin_b[idx]
        split = int(ln[:nw].sum())
        if nw:
            num, ex, ey = (np.repeat(col, ln[:nw]) for col in np.asarray(wall_rows).T)
            # inside the arc the hit is ahead (t > 0); an edge beam that rounding
            # puts behind reads 0, i.e. no return
            tw = num / (ey * cb[:split] - ex * sb[:split])
            np.maximum(tw, 0.0, out=tw)
            t[:split] = tw
        if nc:
            lc = ln[nw:]
            qx, qy, cc = np.repeat(cq[:, 0], lc), np.repeat(cq[:, 1], lc), np.repeat(d2c - r2, lc)
            b = qx * cb[split:] + qy * sb[split:]
            disc = b * b - cc
            np.maximum(disc, 0.0, out=disc)
            t[split:] = b - np.sqrt(disc)
        np.minimum.at(best, idx, t)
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
