"""Simulated Hokuyo URG-04LX laser: 682 beams over ~240 degrees, 0.02-5.6 m.

Beam k (0..681) is SCIP step ``44 + k``, at angle ``(step - 384) * 2 pi / 1024`` rad
in the sensor frame (counter-clockwise from forward, REP 103). Ranges are cast
against walls (segments) and other robots' bodies (circles); a beam without a
return within range reads ``inf``, like a real scan whose error codes the driver
maps to "no return". Optional Gaussian range noise (m, standard deviation).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray

IntArray = npt.NDArray[np.intp]

_FEW = 48
"""Up to this many walls (or bodies) in a cast, their beam ranges are found with
plain float maths (cheaper than array calls for a handful)."""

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

    def cast(self, x_m: float, y_m: float, theta_rad: float, walls: FloatArray,
             centres: FloatArray, radius_m: float) -> FloatArray:
        """Ranges (m, ``inf`` = no return) from a sensor at ``(x_m, y_m)`` heading
        ``theta_rad`` against ``walls`` (n, 4) and circles of ``radius_m`` at
        ``centres`` (k, 2). Callers may pass only walls and bodies that can be in
        range (see :meth:`manetd.sim.world.World.scan`); the result does not depend
        on it."""
        sensors = np.array([[x_m, y_m, theta_rad]], dtype=np.float64)
        return np.asarray(self.cast_many(sensors, [walls], [centres], radius_m)[0])

    def cast_many(self, sensors: FloatArray, walls: Sequence[FloatArray],
                  centres: Sequence[FloatArray], radius_m: float) -> FloatArray:
        """Scans (S, beams) of S sensors at once: row s from ``sensors[s]`` =
        ``x_m, y_m, theta_rad`` against ``walls[s]`` (n_s, 4) and circles of
        ``radius_m`` at ``centres[s]`` (k_s, 2). See :meth:`cast_pairs`."""
        ns = sensors.shape[0]
        wc = [w.shape[0] for w in walls]
        cc = [c.shape[0] for c in centres]
        w_all = np.concatenate([np.asarray(w, float).reshape(-1, 4) for w in walls]) if ns \
            else np.zeros((0, 4))
        c_all = np.concatenate([np.asarray(c, float).reshape(-1, 2) for c in centres]) if ns \
            else np.zeros((0, 2))
        return self.cast_pairs(sensors, w_all, np.repeat(np.arange(ns), wc), c_all,
                               np.repeat(np.arange(ns), cc), radius_m)

    def cast_pairs(self, sensors: FloatArray, walls: FloatArray, wall_sensor: IntArray,
                   centres: FloatArray, centre_sensor: IntArray, radius_m: float) -> FloatArray:
        """Scans (S, beams) of S sensors at once: row s from ``sensors[s]`` =
        ``x_m, y_m, theta_rad`` against the walls ``walls[k]`` (rows ``x1, y1, x2,
        y2``, m) with ``wall_sensor[k] == s`` and the circles of ``radius_m`` at
        ``centres[k]`` (m) with ``centre_sensor[k] == s``.

        Each wall and circle is cast only on the beams inside the angle it
        subtends, where the range has a closed form (the numerator of the
        ray/segment intersection is constant per wall); the subtended beams of
        every obstacle of every sensor are found and then evaluated in one vector
        pass each, so a tick's scans cost a few dozen array operations in all.
        """
        ns = sensors.shape[0]
        if self._uniform:
            with np.errstate(divide="ignore", invalid="ignore"):
                best = self._cast_uniform(sensors, walls, wall_sensor, centres, centre_sensor,
                                          radius_m)
        else:
            best = np.full((ns, self._n), np.inf)
            for k in range(ns):
                x, y, th = sensors[k].tolist()
                c, s = math.cos(th), math.sin(th)
                dx = c * self._cos - s * self._sin  # world-frame beam directions
                dy = s * self._cos + c * self._sin
                wk = walls[wall_sensor == k]
                ck = centres[centre_sensor == k]
                if wk.shape[0]:
                    best[k] = np.minimum(best[k], _cast_segments(x, y, dx, dy, wk))
                if ck.shape[0]:
                    best[k] = np.minimum(best[k], _cast_circles(x, y, dx, dy, ck, radius_m))
        # noise and the range limits only touch the beams with a return (a scan in a
        # corridor has few): inf stays inf
        flat = best.reshape(-1)
        hit = (flat < np.inf).nonzero()[0]
        r = flat[hit]
        if self.noise_m > 0.0:
            r += self._rng.normal(0.0, self.noise_m, r.size)
        r[(r < self.min_range_m) | (r > self.max_range_m)] = np.inf
        flat[hit] = r
        return best

    def _slices(self, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
        """First and end (exclusive) beam index, as floats, of the beams whose angle
        lies in ``[lo, hi]`` (rad, within [-pi, pi]); empty where end <= first."""
        i = np.maximum(np.ceil((lo - self._a0) / self._da - 1e-9), 0.0)
        j = np.minimum(np.floor((hi - self._a0) / self._da + 1e-9) + 1.0, self._n)
        return i, j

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

    def _wall_rows(self, sensors: FloatArray, walls: FloatArray, wall_sensor: IntArray
                   ) -> tuple[IntArray, IntArray, FloatArray]:
        """Flat beam ranges ``[start, stop)`` (sensor * beams + beam) each wall
        subtends from its sensor, and per range the wall's constants ``num, ex, ey``
        (ray/segment numerator, direction (m)): rows (k, 3)."""
        n = self._n
        two_pi = 2.0 * math.pi
        pi = math.pi
        if walls.shape[0] <= _FEW:  # a handful: plain floats beat array calls
            starts: list[int] = []
            stops: list[int] = []
            rows: list[tuple[float, float, float]] = []
            sens = sensors.tolist()
            rem = math.remainder
            atan2 = math.atan2
            for (x1, y1, x2, y2), k in zip(walls.tolist(), wall_sensor.tolist(), strict=True):
                ox, oy, theta = sens[k]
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
                    starts.append(k * n + i)
                    stops.append(k * n + j)
                    rows.append((num, ex, ey))
            return (np.array(starts, dtype=np.intp), np.array(stops, dtype=np.intp),
                    np.array(rows, dtype=np.float64).reshape(-1, 3))
        o = sensors[wall_sensor]
        ox, oy, th = o[:, 0], o[:, 1], o[:, 2]
        ex, ey = walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1]
        wx, wy = walls[:, 0] - ox, walls[:, 1] - oy
        num = wx * ey - wy * ex
        b1 = np.remainder(np.arctan2(wy, wx) - th + pi, two_pi) - pi
        b2 = np.remainder(np.arctan2(wy + ey, wx + ex) - th + pi, two_pi) - pi
        fwd = np.remainder(b2 - b1 + pi, two_pi) - pi >= 0.0
        lo_a = np.where(fwd, b1, b2)
        hi_a = np.where(fwd, b2, b1)
        wrap = lo_a > hi_a  # the arc crosses +-pi: two pieces
        i1, j1 = self._slices(lo_a, np.where(wrap, pi, hi_a))
        i2, j2 = self._slices(np.full(int(wrap.sum()), -pi), hi_a[wrap])
        seen = np.abs(num) >= 1e-12  # not edge-on
        k1 = (j1 > i1) & seen
        k2 = (j2 > i2) & seen[wrap]
        row = np.concatenate((np.flatnonzero(k1), np.flatnonzero(wrap)[k2]))
        off = wall_sensor[row] * n
        return (np.concatenate((i1[k1], i2[k2])).astype(np.intp) + off,
                np.concatenate((j1[k1], j2[k2])).astype(np.intp) + off,
                np.stack((num[row], ex[row], ey[row]), axis=1))

    def _circle_rows(self, sensors: FloatArray, centres: FloatArray, centre_sensor: IntArray,
                     radius: float) -> tuple[IntArray, IntArray, FloatArray]:
        """Flat beam ranges ``[start, stop)`` each circle subtends from its sensor and
        per range ``qx, qy, |q|^2 - r^2`` (q: centre from the sensor, m).

        A body that does not overlap the sensor's own (d >= 2 r) subtends at most 60
        degrees, less than the blind sector behind the sensor, so the piece of an
        arc that wraps past +-pi never holds a beam; a sensor inside a circle is in
        its own body, which it does not see."""
        n = self._n
        two_pi = 2.0 * math.pi
        pi = math.pi
        r2 = radius * radius
        a0, da = self._a0, self._da
        if centres.shape[0] <= _FEW:
            starts: list[int] = []
            stops: list[int] = []
            rows: list[tuple[float, float, float]] = []
            sens = sensors.tolist()
            for (cx, cy), k in zip(centres.tolist(), centre_sensor.tolist(), strict=True):
                ox, oy, theta = sens[k]
                qx, qy = cx - ox, cy - oy
                d2 = qx * qx + qy * qy
                if d2 <= r2:
                    continue
                half = math.asin(radius / math.sqrt(d2))
                lo = (math.atan2(qy, qx) - theta - half + pi) % two_pi - pi
                i = max(math.ceil((lo - a0) / da - 1e-9), 0)
                j = min(math.floor((lo + 2.0 * half - a0) / da + 1e-9) + 1, n)
                if j > i:
                    starts.append(k * n + i)
                    stops.append(k * n + j)
                    rows.append((qx, qy, d2 - r2))
            return (np.array(starts, dtype=np.intp), np.array(stops, dtype=np.intp),
                    np.array(rows, dtype=np.float64).reshape(-1, 3))
        owner = centre_sensor
        cq = centres - sensors[owner, :2]
        d2c = cq[:, 0] * cq[:, 0] + cq[:, 1] * cq[:, 1]
        keep = d2c > r2
        g = np.arctan2(cq[:, 1], cq[:, 0]) - sensors[owner, 2]
        half_a = np.arcsin(radius / np.sqrt(np.where(keep, d2c, 1.0)))
        c_lo = np.remainder(g - half_a + pi, two_pi) - pi
        ci, cj = self._slices(c_lo, c_lo + 2.0 * half_a)
        ok = (cj > ci) & keep
        off = owner[ok] * n
        return (ci[ok].astype(np.intp) + off, cj[ok].astype(np.intp) + off,
                np.stack((cq[ok, 0], cq[ok, 1], d2c[ok] - r2), axis=1))

    def _cast_uniform(self, sensors: FloatArray, walls: FloatArray, wall_sensor: IntArray,
                      centres: FloatArray, centre_sensor: IntArray,
                      radius: float) -> FloatArray:
        n = self._n
        ns = sensors.shape[0]
        best = np.full(ns * n, np.inf)
        w_st, w_sp, w_rows = self._wall_rows(sensors, walls, wall_sensor)
        c_st, c_sp, c_rows = self._circle_rows(sensors, centres, centre_sensor, radius)
        nw, nc = w_st.size, c_st.size
        starts = [w_st, c_st]
        stops = [w_sp, c_sp]
        w_num, w_ex, w_ey = w_rows.T
        cq = c_rows[:, :2]
        d2c = c_rows[:, 2]
        if not nw + nc:
            return best.reshape(ns, n)
        st = np.concatenate(starts)
        ln = np.concatenate(stops) - st
        total = int(np.add.reduce(ln))
        if total == 0:
            return best.reshape(ns, n)
        first = ln.cumsum() - ln
        idx = np.arange(total) - (first - st).repeat(ln)  # flat (sensor, beam) index
        # world-frame beam directions cos/sin(theta + a_k) of every sensor's beams, from
        # the angle-sum identity, then picked for each (obstacle, beam)
        c_th, s_th = np.cos(sensors[:, 2:3]), np.sin(sensors[:, 2:3])
        ca, sa = self._cos, self._sin
        cb = (c_th * ca - s_th * sa).ravel()[idx]
        sb = (s_th * ca + c_th * sa).ravel()[idx]
        t = np.empty(total)
        split = int(np.add.reduce(ln[:nw]))
        if nw:
            lw = ln[:nw]
            num_r, ex_r, ey_r = w_num.repeat(lw), w_ex.repeat(lw), w_ey.repeat(lw)
            # inside the arc the hit is ahead (t > 0); an edge beam that rounding
            # puts behind reads 0, i.e. no return
            tw = num_r / (ey_r * cb[:split] - ex_r * sb[:split])
            np.maximum(tw, 0.0, out=tw)
            t[:split] = tw
        if nc:
            lc = ln[nw:]
            qx, qy, cc = cq[:, 0].repeat(lc), cq[:, 1].repeat(lc), d2c.repeat(lc)
            b = qx * cb[split:] + qy * sb[split:]
            disc = b * b - cc
            np.maximum(disc, 0.0, out=disc)
            t[split:] = b - np.sqrt(disc)
        np.minimum.at(best, idx, t)
        return best.reshape(ns, n)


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
