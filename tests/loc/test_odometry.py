"""Odometry increments and the documented noise model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manetd.geometry import Pose
from manetd.loc.odometry import (
    OdometryDelta,
    compose,
    delta_covariance,
    delta_from_wheels,
    relative_delta,
    sample_noisy_delta,
    sample_noisy_wheels,
    wheels_from_delta,
)
from manetd.loc.params import OdometryNoise

AXLE = 0.0885


def test_wheels_on_an_arc_match_fine_integration() -> None:
    """The arc increment equals integrating the same constant wheel speeds finely."""
    dl, dr = 0.30, 0.36
    d = delta_from_wheels(dl, dr, AXLE)
    p = Pose(0.0, 0.0, 0.0)
    n = 20000
    for _ in range(n):
        v, w = 0.5 * (dl + dr) / n, (dr - dl) / AXLE / n
        p = Pose(p.x_m + v * math.cos(p.theta_rad + 0.5 * w), p.y_m + v * math.sin(p.theta_rad + 0.5 * w),
                 p.theta_rad + w)
    assert d.dx_m == pytest.approx(p.x_m, abs=1e-6)
    assert d.dy_m == pytest.approx(p.y_m, abs=1e-6)
    assert d.dtheta_rad == pytest.approx(p.theta_rad, abs=1e-9)


@pytest.mark.parametrize("dl, dr", [(0.1, 0.1), (-0.05, 0.05), (0.02, 0.03), (-0.2, -0.15)])
def test_wheels_from_delta_inverts(dl: float, dr: float) -> None:
    back = wheels_from_delta(delta_from_wheels(dl, dr, AXLE), AXLE)
    assert back == pytest.approx((dl, dr), abs=1e-9)


def test_compose_and_relative_delta_are_inverse() -> None:
    a, b = Pose(1.0, 2.0, 0.7), Pose(1.4, 1.9, -2.9)
    c = compose(a, relative_delta(a, b))
    assert (c.x_m, c.y_m, c.theta_rad) == pytest.approx((b.x_m, b.y_m, b.theta_rad))


@pytest.mark.parametrize("delta", [OdometryDelta(0.05, 0.001, 0.02), OdometryDelta(-0.04, 0.0, -0.1),
                                   OdometryDelta(0.0, 0.0, 0.3)])
@pytest.mark.parametrize("wheel_frac", [0.0, 0.05])
def test_samples_follow_the_modelled_covariance(delta: OdometryDelta, wheel_frac: float) -> None:
    """Draws of :func:`sample_noisy_delta` have the mean and covariance the filter
    assumes (:func:`delta_covariance`)."""
    noise = OdometryNoise(wheel_frac=wheel_frac)
    rng = np.random.default_rng(1)
    draws = np.array([[s.dx_m, s.dy_m, s.dtheta_rad] for s in
                      (sample_noisy_delta(delta, noise, rng) for _ in range(20000))])
    q = delta_covariance(delta, noise)
    emp = np.cov(draws.T)
    sd = np.sqrt(np.diag(q))
    assert np.allclose(draws.mean(axis=0), [delta.dx_m, delta.dy_m, delta.dtheta_rad],
                       atol=float(sd.max()) * 0.05)
    # relative to the standard deviations: correlation-scale agreement (the model's
    # 1e-12 floor variance, which keeps P positive definite at rest, is not drawn)
    m = sd > 1e-5
    scale = np.outer(sd[m], sd[m])
    assert np.allclose(emp[np.ix_(m, m)] / scale, q[np.ix_(m, m)] / scale, atol=0.06)


def test_documented_noise_after_one_metre_independent_of_rate() -> None:
    """2 % of distance and 1 deg of heading after 1 m, whether odometry comes in 10
    or 200 steps (variances add)."""
    noise = OdometryNoise()
    for steps in (10, 200):
        step = OdometryDelta(1.0 / steps, 0.0, 0.0)
        var_s = sum(delta_covariance(step, noise)[0, 0] for _ in range(steps))
        var_th = sum(delta_covariance(step, noise)[2, 2] for _ in range(steps))
        assert math.sqrt(var_s) == pytest.approx(0.02, rel=1e-3)
        assert math.sqrt(var_th) == pytest.approx(math.radians(1.0), rel=1e-3)


def test_noisy_wheels_keep_the_mean_and_vary() -> None:
    rng = np.random.default_rng(2)
    noise = OdometryNoise()
    out = np.array([sample_noisy_wheels(0.02, 0.025, AXLE, noise, rng) for _ in range(5000)])
    assert out.mean(axis=0) == pytest.approx([0.02, 0.025], abs=2e-4)
    assert out.std(axis=0).min() > 1e-4


def test_zero_axle_is_rejected() -> None:
    with pytest.raises(ValueError, match="axle_m"):
        delta_from_wheels(0.1, 0.1, 0.0)
