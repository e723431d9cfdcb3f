"""Odometry increments of a differential-drive robot and their noise model (m, rad).

An increment is the robot's displacement ``(dx, dy)`` (m) and rotation ``dtheta``
(rad) expressed in the robot frame at the start of the increment (x forward,
y left, REP 103).

Noise model (parameters in :class:`manetd.loc.params.OdometryNoise`): the signed
travelled distance ``s`` (m), the rotation ``dtheta`` and a sideways slip each get
an independent zero-mean error with variance

- ``var_s   = sigma_dist_1m_m**2 * |s|``  (2 % after 1 m with the defaults)
- ``var_th  = sigma_heading_1m_rad**2 * |s| + sigma_heading_1rad_rad**2 * |dtheta|``
- ``var_lat = sigma_lateral_1m_m**2 * |s|``

(``|s|`` in m, ``|dtheta|`` in rad, so each sigma is the error accumulated over
1 m or 1 rad). Variances add along the path: this part does not depend on how
often odometry is read. With ``wheel_frac > 0`` each wheel's travel ``d`` per
reading also gets an independent error of standard deviation ``wheel_frac * |d|``
(the wheels recovered from ``s`` and ``dtheta`` with the axle length); that part
depends on the reading rate, as a per-tick wheel speed noise does.

:func:`sample_noisy_delta` draws from the same model, so a simulator that uses it
produces the odometry the filter expects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from manetd.geometry import FloatArray, Pose, wrap_angle
from manetd.loc.params import OdometryNoise
from manetd.loc.smallmat import Sym3

_FLOOR_VAR = 1e-12  # keeps the increment covariance positive definite at rest


@dataclass(frozen=True, slots=True)
class OdometryDelta:
    """Displacement ``dx_m, dy_m`` (m) and rotation ``dtheta_rad`` (rad) in the robot
    frame at the start of the increment."""

    dx_m: float
    dy_m: float
    dtheta_rad: float

    @property
    def distance_m(self) -> float:
        """Straight-line length (m) of the displacement."""
        return math.hypot(self.dx_m, self.dy_m)


def delta_from_wheels(d_left_m: float, d_right_m: float, axle_m: float) -> OdometryDelta:
    """Increment for wheel travels ``d_left_m``, ``d_right_m`` (m, signed) on an axle
    of ``axle_m`` (m), assuming a circular arc (exact for constant wheel speeds)."""
    if not axle_m > 0.0:
        raise ValueError(f"axle_m must be > 0 m, got {axle_m}")
    s = 0.5 * (d_left_m + d_right_m)
    dth = (d_right_m - d_left_m) / axle_m
    half = 0.5 * dth
    chord = s * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
    return OdometryDelta(chord * math.cos(half), chord * math.sin(half), dth)


def wheels_from_delta(delta: OdometryDelta, axle_m: float) -> tuple[float, float]:
    """Wheel travels ``(d_left_m, d_right_m)`` (m) of the arc through ``delta`` (inverse
    of :func:`delta_from_wheels` for arc-shaped increments)."""
    s, _ = _signed_distance(delta)
    half = 0.5 * delta.dtheta_rad
    arc = s * (half / math.sin(half) if abs(half) > 1e-9 else 1.0 + half * half / 6.0)
    w = 0.5 * axle_m * delta.dtheta_rad
    return arc - w, arc + w


def _signed_distance(delta: OdometryDelta) -> tuple[float, float]:
    """Signed distance ``s`` (m, negative when driving backwards) and direction of
    motion ``phi`` (rad, robot frame, so that ``(dx, dy) = s (cos phi, sin phi)``)."""
    s = delta.distance_m
    if s == 0.0:
        return 0.0, 0.5 * delta.dtheta_rad
    phi = math.atan2(delta.dy_m, delta.dx_m)
    if abs(phi) > 0.5 * math.pi:
        return -s, wrap_angle(phi + math.pi)
    return s, phi


def _wheel_terms(s: float, dtheta: float, noise: OdometryNoise,
                 axle_m: float) -> tuple[float, float, float]:
    """Variances of ``s`` and ``dtheta`` and their covariance from ``wheel_frac``."""
    if noise.wheel_frac == 0.0:
        return 0.0, 0.0, 0.0
    w = 0.5 * axle_m * dtheta
    vl = (noise.wheel_frac * (s - w)) ** 2
    vr = (noise.wheel_frac * (s + w)) ** 2
    return 0.25 * (vl + vr), (vl + vr) / axle_m ** 2, 0.5 * (vr - vl) / axle_m


def _variances(s: float, dtheta: float, noise: OdometryNoise,
               axle_m: float) -> tuple[float, float, float, float]:
    """``var_s, var_th, cov_s_th, var_lat`` of one increment."""
    a = abs(s)
    ws, wth, wcov = _wheel_terms(s, dtheta, noise, axle_m)
    var_s = noise.sigma_dist_1m_m ** 2 * a + ws
    var_th = (noise.sigma_heading_1m_rad ** 2 * a
              + noise.sigma_heading_1rad_rad ** 2 * abs(dtheta) + wth)
    return var_s, var_th, wcov, noise.sigma_lateral_1m_m ** 2 * a


def delta_covariance_terms(delta: OdometryDelta, noise: OdometryNoise,
                           axle_m: float | None = None) -> Sym3:
    """:func:`delta_covariance` as plain floats (the filter's prediction adds it to
    its covariance without numpy: bench ``loc``, "odometry prediction")."""
    s, phi = _signed_distance(delta)
    var_s, var_th, cov_sth, var_lat = _variances(
        s, delta.dtheta_rad, noise, noise.axle_m if axle_m is None else axle_m)
    c, sn = math.cos(phi), math.sin(phi)
    # (dx, dy) = s (cos phi, sin phi) + lat (-sin phi, cos phi), phi = dtheta / 2 + ...;
    # Jacobians j_s = (c, sn, 0), j_th = (-s sn / 2, s c / 2, 1), j_lat = (-sn, c, 0)
    t0, t1 = -0.5 * s * sn, 0.5 * s * c
    q00 = var_s * c * c + var_th * t0 * t0 + 2.0 * cov_sth * c * t0 + var_lat * sn * sn
    q01 = (var_s * c * sn + var_th * t0 * t1 + cov_sth * (c * t1 + sn * t0)
           - var_lat * sn * c)
    q11 = var_s * sn * sn + var_th * t1 * t1 + 2.0 * cov_sth * sn * t1 + var_lat * c * c
    q02 = var_th * t0 + cov_sth * c
    q12 = var_th * t1 + cov_sth * sn
    return (q00 + _FLOOR_VAR, q01, q02, q11 + _FLOOR_VAR, q12, var_th + _FLOOR_VAR)


def delta_covariance(delta: OdometryDelta, noise: OdometryNoise,
                     axle_m: float | None = None) -> FloatArray:
    """Covariance (3x3, units m^2, m rad, rad^2) of ``(dx, dy, dtheta)`` of one
    increment under the model of this module; ``axle_m`` (m) for the ``wheel_frac``
    part, default ``noise.axle_m``."""
    q00, q01, q02, q11, q12, q22 = delta_covariance_terms(delta, noise, axle_m)
    return np.array([[q00, q01, q02], [q01, q11, q12], [q02, q12, q22]])


def sample_noisy_delta(delta: OdometryDelta, noise: OdometryNoise,
                       rng: np.random.Generator, axle_m: float | None = None) -> OdometryDelta:
    """What odometry reports for the true increment ``delta``: a draw from the model
    of this module (for simulators and tests; ``rng`` supplies the randomness,
    ``axle_m`` as in :func:`delta_covariance`)."""
    s, phi = _signed_distance(delta)
    var_s, var_th, cov_sth, var_lat = _variances(
        s, delta.dtheta_rad, noise, noise.axle_m if axle_m is None else axle_m)
    z1, z2, z3 = rng.standard_normal(3).tolist()
    # (e_s, e_th) jointly Gaussian: Cholesky of [[var_s, cov], [cov, var_th]]
    l11 = math.sqrt(var_s)
    l21 = cov_sth / l11 if l11 > 0.0 else 0.0
    l22 = math.sqrt(max(var_th - l21 * l21, 0.0))
    e_s = l11 * z1
    e_th = l21 * z1 + l22 * z2
    e_lat = math.sqrt(var_lat) * z3
    s2 = s + e_s
    phi2 = phi + 0.5 * e_th
    c, sn = math.cos(phi2), math.sin(phi2)
    return OdometryDelta(s2 * c - e_lat * sn, s2 * sn + e_lat * c,
                         delta.dtheta_rad + e_th)


def sample_noisy_wheels(d_left_m: float, d_right_m: float, axle_m: float,
                        noise: OdometryNoise, rng: np.random.Generator) -> tuple[float, float]:
    """Noisy wheel travels (m) for true wheel travels ``d_left_m``, ``d_right_m``:
    :func:`sample_noisy_delta` in wheel terms (the sideways slip is dropped, wheels
    cannot report it)."""
    noisy = sample_noisy_delta(delta_from_wheels(d_left_m, d_right_m, axle_m), noise, rng,
                               axle_m)
    return wheels_from_delta(noisy, axle_m)


def compose(pose: Pose, delta: OdometryDelta) -> Pose:
    """Pose reached from ``pose`` after ``delta`` (dead reckoning)."""
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    return Pose(pose.x_m + c * delta.dx_m - s * delta.dy_m,
                pose.y_m + s * delta.dx_m + c * delta.dy_m,
                wrap_angle(pose.theta_rad + delta.dtheta_rad))


def relative_delta(start: Pose, end: Pose) -> OdometryDelta:
    """Increment that takes ``start`` to ``end`` (inverse of :func:`compose`)."""
    c, s = math.cos(start.theta_rad), math.sin(start.theta_rad)
    dx, dy = end.x_m - start.x_m, end.y_m - start.y_m
    return OdometryDelta(c * dx + s * dy, -s * dx + c * dy,
                         wrap_angle(end.theta_rad - start.theta_rad))
