"""Simulated wheel odometry: the pose a robot would estimate from its encoders.

Each tick the true wheel speeds (rad/s) are read with Gaussian noise of
``wheel_noise`` times their value and integrated by the same kinematics as the
world, so the estimate drifts as real dead reckoning does. With ``wheel_noise = 0``
it follows the true pose exactly (wheel slip against a wall aside).
"""

from __future__ import annotations

import numpy as np

from manetd.geometry import Pose
from manetd.sim.kinematics import integrate_wheels


class Odometry:
    """Dead-reckoning pose estimate of one robot (m, rad)."""

    def __init__(self, start: Pose, wheel_radius_m: float, axle_m: float, wheel_noise: float,
                 rng: np.random.Generator) -> None:
        self.pose = start
        self.wheel_radius_m = wheel_radius_m
        self.axle_m = axle_m
        self.wheel_noise = wheel_noise
        self._rng = rng

    def update(self, left_radps: float, right_radps: float, dt_s: float) -> Pose:
        """Integrate one step of measured wheel speeds (rad/s) over ``dt_s`` (s)."""
        if self.wheel_noise > 0.0:
            nl, nr = self._rng.normal(0.0, self.wheel_noise, 2).tolist()
            left_radps *= 1.0 + nl
            right_radps *= 1.0 + nr
        self.pose = integrate_wheels(self.pose, left_radps, right_radps, self.wheel_radius_m,
                                     self.axle_m, dt_s)
        return self.pose
