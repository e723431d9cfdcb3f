"""Simulated wheel odometry: the pose a robot would estimate from its encoders.

Each tick the true wheel speeds (rad/s) are read with Gaussian noise of
``wheel_noise`` times their value and integrated by the same kinematics as the
world, so the estimate drifts as real dead reckoning does. With ``wheel_noise = 0``
it follows the true pose exactly (wheel slip against a wall aside). Optionally
(``sigma_dist_1m_m`` > 0) both wheels' travel also get one common error of standard
deviation ``sigma_dist_1m_m * sqrt(|ds| / 1 m)`` for a travel ``ds`` (m) of the
body: the distance error then grows as a random walk, ``sigma_dist_1m_m`` (m) after
1 m, like :class:`manetd.loc.params.OdometryNoise`'s ``sigma_dist_1m_m``.
"""

from __future__ import annotations

import numpy as np

from manetd.geometry import Pose
from manetd.sim.kinematics import integrate_wheels


def read_wheels(left_radps: float, right_radps: float, dt_s: float, wheel_radius_m: float,
                wheel_noise: float, sigma_dist_1m_m: float,
                rng: np.random.Generator) -> tuple[float, float]:
    """Wheel speeds (rad/s) as odometry reads them over ``dt_s`` (s): each with
    Gaussian noise of ``wheel_noise`` times its value, then both with one common error
    of travel (see the module docstring). No random draw for a zero noise."""
    if wheel_noise > 0.0:
        nl, nr = rng.normal(0.0, wheel_noise, 2).tolist()
        left_radps *= 1.0 + nl
        right_radps *= 1.0 + nr
    if sigma_dist_1m_m > 0.0 and dt_s > 0.0:
        ds = 0.5 * (left_radps + right_radps) * wheel_radius_m * dt_s
        e = sigma_dist_1m_m * float(np.sqrt(abs(ds))) * float(rng.standard_normal())
        dw = e / (wheel_radius_m * dt_s)
        left_radps += dw
        right_radps += dw
    return left_radps, right_radps


class Odometry:
    """Dead-reckoning pose estimate of one robot (m, rad)."""

    def __init__(self, start: Pose, wheel_radius_m: float, axle_m: float, wheel_noise: float,
                 rng: np.random.Generator, sigma_dist_1m_m: float = 0.0) -> None:
        self.pose = start
        self.wheel_radius_m = wheel_radius_m
        self.axle_m = axle_m
        self.wheel_noise = wheel_noise
        self.sigma_dist_1m_m = sigma_dist_1m_m
        self._rng = rng

    def update(self, left_radps: float, right_radps: float, dt_s: float) -> Pose:
        """Integrate one step of measured wheel speeds (rad/s) over ``dt_s`` (s)."""
        left_radps, right_radps = read_wheels(left_radps, right_radps, dt_s, self.wheel_radius_m,
                                              self.wheel_noise, self.sigma_dist_1m_m, self._rng)
        self.pose = integrate_wheels(self.pose, left_radps, right_radps, self.wheel_radius_m,
                                     self.axle_m, dt_s)
        return self.pose
