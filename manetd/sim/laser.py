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

from manetd.geometry import FloatArray
from manetd.sim.laser_kernel import IntArray, cast_beams, count_returns, finish_returns

URG_FIRST_STEP = 44
URG_LAST_STEP = 725
URG_FRONT_STEP = 384
URG_STEPS_PER_TURN = 1024
URG_MIN_RANGE_M = 0.02
URG_MAX_RANGE_M = 5.6
_NO_NOISE = np.zeros(0)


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
        # load the compiled kernel now (a fraction of a second), not in the first scan
        self._cast(np.zeros((0, 3)), np.zeros(0, dtype=np.intp), np.zeros((0, 4)), np.zeros((0, 2)),
                   0.0, 0.0, np.zeros((0, self._n)))
        finish_returns(np.zeros((0, self._n)), _NO_NOISE, 0.0, 0.0)
        count_returns(np.zeros((0, self._n)))

    def cast(self, x_m: float, y_m: float, theta_rad: float, walls: FloatArray,
             centres: FloatArray, radius_m: float) -> FloatArray:
        """Ranges (m, ``inf`` = no return) from a sensor at ``(x_m, y_m)`` heading
        ``theta_rad`` against ``walls`` (n, 4) and circles of ``radius_m`` at
        ``centres`` (k, 2)."""
        sensors = np.array([[x_m, y_m, theta_rad]], dtype=np.float64)
        return np.asarray(self.cast_many(sensors, [walls], [centres], radius_m)[0])

    def cast_many(self, sensors: FloatArray, walls: Sequence[FloatArray],
                  centres: Sequence[FloatArray], radius_m: float) -> FloatArray:
        """Scans (S, beams) of S sensors at once: row s from ``sensors[s]`` =
        ``x_m, y_m, theta_rad`` against ``walls[s]`` (n_s, 4) and circles of
        ``radius_m`` at ``centres[s]`` (k_s, 2)."""
        best = np.full((sensors.shape[0], self._n), np.inf)
        none = np.full(1, -1, dtype=np.intp)
        for k in range(sensors.shape[0]):
            self._cast(sensors[k:k + 1], none, walls[k], centres[k], radius_m, math.inf, best[k:k + 1])
        return self._finish(best)

    def cast_near(self, sensors: FloatArray, own: IntArray, walls: FloatArray, centres: FloatArray,
                  radius_m: float, reach_m: float = math.inf) -> FloatArray:
        """Scans (S, beams) of S sensors at once: row s from ``sensors[s]`` =
        ``x_m, y_m, theta_rad`` against every wall (rows ``x1, y1, x2, y2``, m) and
        circle of ``radius_m`` at ``centres`` (m) that comes within ``reach_m`` of
        the sensor, except ``centres[own[s]]`` (its own body; -1: none). Every return
        nearer than ``reach_m`` is the same as with an unlimited reach; a beam whose
        return lies farther may read a farther one or ``inf`` instead.

        The ray casting is one loop kernel (:func:`manetd.sim.laser_kernel.cast_beams`,
        compiled when numba is installed): with the URG's evenly spaced beams each
        wall and circle is cast only on the beams inside the angle it subtends, where
        the range has a closed form.
        """
        best = np.full((sensors.shape[0], self._n), np.inf)
        self._cast(sensors, own, walls, centres, radius_m, reach_m, best)
        return self._finish(best)

    def _cast(self, sensors: FloatArray, own: IntArray, walls: FloatArray, centres: FloatArray,
              radius_m: float, reach_m: float, out: FloatArray) -> None:
        cast_beams(np.ascontiguousarray(sensors, dtype=np.float64),
                   np.ascontiguousarray(own, dtype=np.intp),
                   np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4),
                   np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2),
                   float(radius_m), float(reach_m), self._cos, self._sin, self._uniform,
                   self._a0, self._da, out)

    def _finish(self, best: FloatArray) -> FloatArray:
        """Noise and the range limits, in place; they only touch the beams with a
        return (a scan in a corridor has few): inf stays inf. One draw per return, in
        scan and beam order (:func:`manetd.sim.laser_kernel.finish_returns`)."""
        noise = (self._rng.normal(0.0, self.noise_m, count_returns(best)) if self.noise_m > 0.0
                 else _NO_NOISE)
        finish_returns(best, noise, self.min_range_m, self.max_range_m)
        return best
