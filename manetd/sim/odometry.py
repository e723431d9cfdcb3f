"""Simulated wheel odometry: the pose a robot would estimate from its encoders.

Two kinds of error, after Borenstein and Feng's UMBmark (systematic errors
dominate real wheel odometry):

- systematic, one :class:`WheelCalibration` per robot, drawn once
  (:meth:`WheelCalibration.draw`): the robot converts encoder counts to travel with
  its nominal wheel radius, but its effective wheel radii differ from it. Each
  wheel's reading is its true travel times a factor ``1 + scale_error`` (mean
  radius error, ``-/+ wheel_mismatch / 2`` left / right), so the distance read is
  off by ``scale_error`` of the distance travelled and a straight run turns the
  estimate by ``wheel_mismatch / axle_m`` rad per metre travelled (a steady heading
  drift: with the Khepera III's 0.0885 m axle a mismatch of 0.0015 is 0.97 deg/m).
  The default calibration is exact (no error, no random draw);
- random, every reading (:func:`read_wheels`): Gaussian noise of ``wheel_noise``
  times each wheel speed, and optionally (``sigma_dist_1m_m`` > 0) one common error
  of both wheels' travel of standard deviation ``sigma_dist_1m_m * sqrt(|ds| / 1 m)``
  for a travel ``ds`` (m) of the body: a distance random walk of ``sigma_dist_1m_m``
  (m) after 1 m, like :class:`manetd.loc.params.OdometryNoise`'s ``sigma_dist_1m_m``.

The readings are integrated by the same kinematics as the world, so the estimate
drifts as real dead reckoning does. Without error it follows the true pose exactly
(wheel slip against a wall aside).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manetd.geometry import Pose
from manetd.sim.kinematics import integrate_wheels


@dataclass(frozen=True, slots=True)
class WheelCalibration:
    """Systematic odometry error of one robot: ``scale_error`` (fraction) of the
    distance read, ``wheel_mismatch`` (fraction) right minus left wheel factor.
    Each wheel's travel is read as its true travel times :attr:`left_factor` /
    :attr:`right_factor`."""

    scale_error: float = 0.0
    wheel_mismatch: float = 0.0

    @property
    def left_factor(self) -> float:
        """Left wheel's reading per true travel (dimensionless)."""
        return 1.0 + self.scale_error - 0.5 * self.wheel_mismatch

    @property
    def right_factor(self) -> float:
        """Right wheel's reading per true travel (dimensionless)."""
        return 1.0 + self.scale_error + 0.5 * self.wheel_mismatch

    @property
    def exact(self) -> bool:
        """No systematic error."""
        return self.scale_error == 0.0 and self.wheel_mismatch == 0.0

    def heading_drift_rad_per_m(self, axle_m: float) -> float:
        """Heading error (rad) the reading adds per metre driven straight on an axle
        of ``axle_m`` (m), positive to the left; to first order in the errors."""
        return self.wheel_mismatch / axle_m

    @classmethod
    def draw(cls, sigma_scale: float, sigma_wheel_mismatch: float,
             rng: np.random.Generator) -> WheelCalibration:
        """One robot's calibration: ``scale_error`` and ``wheel_mismatch`` drawn
        independently from zero-mean Gaussians of these standard deviations
        (fractions); no draw for a zero one (the default calibration stays exact
        and the random stream untouched)."""
        s = float(rng.normal(0.0, sigma_scale)) if sigma_scale > 0.0 else 0.0
        m = float(rng.normal(0.0, sigma_wheel_mismatch)) if sigma_wheel_mismatch > 0.0 else 0.0
        return cls(s, m)


EXACT = WheelCalibration()
"""No systematic error."""


def read_wheels(left_radps: float, right_radps: float, dt_s: float, wheel_radius_m: float,
                wheel_noise: float, sigma_dist_1m_m: float,
                rng: np.random.Generator,
                calibration: WheelCalibration = EXACT) -> tuple[float, float]:
    """Wheel speeds (rad/s, as travel over the nominal radius) as odometry reads them
    over ``dt_s`` (s): times the ``calibration`` factors, then each with Gaussian noise
    of ``wheel_noise`` times its value, then both with one common error of travel (see
    the module docstring). No random draw for a zero noise."""
    if not calibration.exact:
        left_radps *= calibration.left_factor
        right_radps *= calibration.right_factor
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
    """Dead-reckoning pose estimate of one robot (m, rad). With ``sigma_scale`` or
    ``sigma_wheel_mismatch`` (fractions) > 0 the robot's :class:`WheelCalibration` is
    drawn from ``rng`` at construction (:attr:`calibration`)."""

    def __init__(self, start: Pose, wheel_radius_m: float, axle_m: float, wheel_noise: float,
                 rng: np.random.Generator, sigma_dist_1m_m: float = 0.0,
                 sigma_scale: float = 0.0, sigma_wheel_mismatch: float = 0.0) -> None:
        self.pose = start
        self.wheel_radius_m = wheel_radius_m
        self.axle_m = axle_m
        self.wheel_noise = wheel_noise
        self.sigma_dist_1m_m = sigma_dist_1m_m
        self.calibration = WheelCalibration.draw(sigma_scale, sigma_wheel_mismatch, rng)
        self._rng = rng

    def update(self, left_radps: float, right_radps: float, dt_s: float) -> Pose:
        """Read the true wheel speeds (rad/s) over ``dt_s`` (s) and integrate them."""
        return self.integrate(*self.read(left_radps, right_radps, dt_s), dt_s)

    def read(self, left_radps: float, right_radps: float, dt_s: float) -> tuple[float, float]:
        """The true wheel speeds (rad/s) over ``dt_s`` (s) as this robot's encoders
        read them (:func:`read_wheels` with its noise and calibration)."""
        return read_wheels(left_radps, right_radps, dt_s, self.wheel_radius_m, self.wheel_noise,
                           self.sigma_dist_1m_m, self._rng, self.calibration)

    def integrate(self, left_radps: float, right_radps: float, dt_s: float) -> Pose:
        """Integrate one step of measured wheel speeds (rad/s) over ``dt_s`` (s)."""
        self.pose = integrate_wheels(self.pose, left_radps, right_radps, self.wheel_radius_m,
                                     self.axle_m, dt_s)
        return self.pose
