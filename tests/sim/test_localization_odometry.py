"""The simulator's odometry error: the random noise
(:func:`manetd.sim.odometry.read_wheels`: the distance error grows as documented,
turning on the spot gets none, no noise draws nothing) and each robot's systematic
calibration error (:class:`manetd.sim.odometry.WheelCalibration`: spread over many
robots as configured, proportional to distance, read by the EKF and the dead
reckoning alike)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manetd.geometry import Pose
from manetd.loc.params import LocParams
from manetd.sim.localization import NodeLocalizer
from manetd.sim.odometry import Odometry, WheelCalibration, read_wheels
from manetd.worldmap import WorldMap

R_M = 0.021
DT_S = 0.1


def travelled_m(left: float, right: float, ticks: int, wheel_noise: float, sigma: float,
                rng: np.random.Generator) -> tuple[float, float]:
    dl = dr = 0.0
    for _ in range(ticks):
        a, b = read_wheels(left, right, DT_S, R_M, wheel_noise, sigma, rng)
        dl += a * R_M * DT_S
        dr += b * R_M * DT_S
    return dl, dr


def test_distance_error_after_one_metre_is_sigma_dist() -> None:
    rng = np.random.default_rng(7)
    w = 0.2 / R_M  # 0.2 m/s: 1 m in 50 ticks
    ends = np.array([sum(travelled_m(w, w, 50, 0.0, 0.02, rng)) / 2.0 for _ in range(1000)])
    assert ends.mean() == pytest.approx(1.0, abs=0.003)
    assert ends.std() == pytest.approx(0.02, rel=0.1)
    # after 4 m the random walk has doubled, not quadrupled
    ends4 = np.array([sum(travelled_m(w, w, 200, 0.0, 0.02, rng)) / 2.0 for _ in range(300)])
    assert ends4.std() == pytest.approx(0.04, rel=0.15)


def test_turning_on_the_spot_gets_no_distance_error() -> None:
    rng = np.random.default_rng(1)
    w = 2.0
    dl, dr = travelled_m(-w, w, 30, 0.0, 0.05, rng)
    assert dl + dr == pytest.approx(0.0, abs=1e-12)
    assert dr == pytest.approx(30 * w * R_M * DT_S)


def test_no_noise_reads_the_truth_and_draws_nothing() -> None:
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    assert read_wheels(1.5, -0.5, DT_S, R_M, 0.0, 0.0, rng) == (1.5, -0.5)
    assert rng.bit_generator.state == state


# -- systematic error (WheelCalibration) ---------------------------------------------

AXLE_M = 0.0885


def drive_straight(odo: Odometry, metres: float, speed_mps: float = 0.2) -> Pose:
    """Drive ``odo``'s robot straight ahead at ``speed_mps`` for ``metres`` (true)."""
    w = speed_mps / R_M
    for _ in range(round(metres / (speed_mps * DT_S))):
        odo.update(w, w, DT_S)
    return odo.pose


def test_calibration_errors_have_the_configured_spread_over_many_robots() -> None:
    """Over 2000 robots drawn from one seed, driving 1 m straight without random noise:
    the distance error's std is sigma_scale and the heading drift's std is
    sigma_wheel_mismatch / axle (rad/m), both zero-mean. With 2000 samples a std is
    estimated to ~1.6 % (1 sigma): tolerance 6 %; means within 4 standard errors."""
    rng = np.random.default_rng(2024)
    sigma_scale, sigma_mismatch = 0.02, 0.0015
    dist_err, drift = [], []
    for _ in range(2000):
        odo = Odometry(Pose(0.0, 0.0, 0.0), R_M, AXLE_M, 0.0, rng, 0.0, sigma_scale,
                       sigma_mismatch)
        end = drive_straight(odo, 1.0)
        dist_err.append(math.hypot(end.x_m, end.y_m) - 1.0)
        drift.append(end.theta_rad)  # rad over 1 m
    d, h = np.array(dist_err), np.array(drift)
    expected_drift = sigma_mismatch / AXLE_M
    assert math.degrees(expected_drift) == pytest.approx(0.97, abs=0.01)  # ~1 deg/m
    assert d.std() == pytest.approx(sigma_scale, rel=0.06)
    assert h.std() == pytest.approx(expected_drift, rel=0.06)
    assert abs(d.mean()) < 4.0 * sigma_scale / math.sqrt(2000)
    assert abs(h.mean()) < 4.0 * expected_drift / math.sqrt(2000)
    # the two errors are drawn independently
    assert abs(np.corrcoef(d, h)[0, 1]) < 0.1


def test_systematic_error_grows_in_proportion_to_distance() -> None:
    """Unlike the random walk, a robot's bias is the same every metre: after 4 m the
    distance error is 4 times, and the heading error 4 times, that after 1 m."""
    cal = WheelCalibration(scale_error=0.03, wheel_mismatch=0.002)
    rng = np.random.default_rng(5)
    one = Odometry(Pose(0.0, 0.0, 0.0), R_M, AXLE_M, 0.0, rng)
    one.calibration = cal
    four = Odometry(Pose(0.0, 0.0, 0.0), R_M, AXLE_M, 0.0, rng)
    four.calibration = cal
    e1, e4 = drive_straight(one, 1.0), drive_straight(four, 4.0)
    assert e1.theta_rad == pytest.approx(cal.heading_drift_rad_per_m(AXLE_M), rel=0.02)
    assert e4.theta_rad == pytest.approx(4.0 * e1.theta_rad, rel=1e-9)
    # distance along the (slightly curved) path the wheels read: (1 + scale) per metre
    assert one.pose.x_m == pytest.approx(1.03, rel=1e-3)
    assert four.pose.x_m == pytest.approx(4.0 * 1.03, rel=2e-3)


def test_turning_on_the_spot_reads_the_scale_error_of_the_angle() -> None:
    cal = WheelCalibration(scale_error=0.02, wheel_mismatch=0.0)
    rng = np.random.default_rng(0)
    w = 2.0
    ticks = 10
    dl, dr = 0.0, 0.0
    for _ in range(ticks):
        a, b = read_wheels(-w, w, DT_S, R_M, 0.0, 0.0, rng, cal)
        dl, dr = dl + a * R_M * DT_S, dr + b * R_M * DT_S
    true_turn = 2.0 * ticks * w * R_M * DT_S / AXLE_M
    assert (dr - dl) / AXLE_M == pytest.approx(1.02 * true_turn, rel=1e-12)


def test_default_calibration_is_exact_and_draws_nothing() -> None:
    rng = np.random.default_rng(11)
    state = rng.bit_generator.state
    odo = Odometry(Pose(1.0, 2.0, 0.3), R_M, AXLE_M, 0.0, rng)
    assert odo.calibration == WheelCalibration() and odo.calibration.exact
    assert rng.bit_generator.state == state
    assert WheelCalibration.draw(0.0, 0.0, rng) == WheelCalibration()
    assert rng.bit_generator.state == state
    assert read_wheels(1.5, -0.5, DT_S, R_M, 0.0, 0.0, rng, WheelCalibration()) == (1.5, -0.5)


def test_ekf_and_dead_reckoning_both_read_the_biased_wheels() -> None:
    """The EKF's prediction and the dead reckoning integrate the same biased reading:
    without scans both turn by the robot's drift, which they were not told."""
    wmap = WorldMap("empty", np.zeros((0, 4)))
    loc = NodeLocalizer(wmap, Pose(0.0, 0.0, 0.0), LocParams(), R_M, AXLE_M, 0.0,
                        np.random.default_rng(3), 0.0, sigma_scale=0.02,
                        sigma_wheel_mismatch=0.0015)
    cal = loc.calibration
    assert not cal.exact
    w = 0.2 / R_M
    for _ in range(250):  # 5 m
        loc.odometry(w, w, DT_S)
    expected = 5.0 * cal.heading_drift_rad_per_m(AXLE_M)
    assert loc.dead_reckoning.theta_rad == pytest.approx(expected, rel=0.02)
    assert loc.ekf.pose.theta_rad == pytest.approx(loc.dead_reckoning.theta_rad, abs=1e-9)
    assert loc.ekf.pose.x_m == pytest.approx(loc.dead_reckoning.x_m, abs=1e-6)
    # an arc of length 5 m (1 + scale_error) turning by the drift: its chord
    arc, half = 5.0 * (1.0 + cal.scale_error), 0.5 * loc.dead_reckoning.theta_rad
    assert math.hypot(loc.dead_reckoning.x_m, loc.dead_reckoning.y_m) == pytest.approx(
        arc * math.sin(half) / half, rel=1e-3)
