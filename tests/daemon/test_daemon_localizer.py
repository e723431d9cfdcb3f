"""EKF wiring: odometry increments reach the filter in the right frame; scans correct it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from manetd.daemon.parts import LaserScan
from manetd.daemon.wiring import EkfLocalizer
from manetd.geometry import Pose, raycast, wrap_angle
from manetd.loc.odometry import compose, delta_from_wheels
from manetd.loc.params import LocParams
from manetd.yamlconf import build

ROOM = [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]]


def _map(tmp_path: Path) -> str:
    p = tmp_path / "room.yaml"
    p.write_text("name: room\nwalls:\n" + "".join(f"  - {w}\n" for w in ROOM))
    return str(p)


def test_pure_odometry_is_followed_exactly(tmp_path: Path) -> None:
    start = Pose(1.0, 1.0, 0.3)
    axle = 0.0885
    loc = EkfLocalizer(_map(tmp_path), start, LocParams(), axle)
    # an arc then a turn in place, as the encoders' wheel travel accumulates
    left = right = 0.0
    truth = start
    est = loc.update((left, right), None)  # the first reading only sets the reference
    for k in range(100):
        dl, dr = (0.018, 0.022) if k < 70 else (-0.004, 0.004)
        left, right = left + dl, right + dr
        truth = compose(truth, delta_from_wheels(dl, dr, axle))
        est = loc.update((left, right), None)
    assert est.x_m == pytest.approx(truth.x_m, abs=1e-9) and est.y_m == pytest.approx(truth.y_m, abs=1e-9)
    assert wrap_angle(est.theta_rad - truth.theta_rad) == pytest.approx(0.0, abs=1e-9)


def test_the_daemon_feeds_its_ekf_as_the_simulator_does(tmp_path: Path) -> None:
    """One EKF path: the daemon's filter given the encoders' cumulative wheel travel
    and the simulator's given each tick's wheel travel end with the same pose and
    covariance (the daemon predicted from pose differences, whose per-wheel noise
    term took the params' axle, not the robot's)."""
    from manetd.sim.localization import NodeLocalizer
    from manetd.worldmap import load_map

    start, axle, r, dt = Pose(1.0, 1.0, 0.3), 0.2, 0.02, 0.1  # an axle unlike the params' 0.0885
    params = build(LocParams, {"odometry": {"wheel_frac": 0.05}}, "test", "loc")
    daemon = EkfLocalizer(_map(tmp_path), start, params, axle)
    sim = NodeLocalizer(load_map(_map(tmp_path)), start, params, r, axle, 0.0, np.random.default_rng(1))
    travel = (0.0, 0.0)
    daemon.update(travel, None)
    for k in range(60):
        wl, wr = (4.0, 6.0) if k < 40 else (-3.0, 3.0)  # rad/s
        sim.odometry(wl, wr, dt)
        travel = (travel[0] + wl * r * dt, travel[1] + wr * r * dt)
        got = daemon.update(travel, None)
    want = sim.pose
    assert (got.x_m, got.y_m, got.theta_rad) == pytest.approx((want.x_m, want.y_m, want.theta_rad), abs=1e-9)
    assert np.allclose(daemon.ekf.covariance, sim.ekf.covariance, rtol=1e-6, atol=1e-12)


def test_scans_pull_a_wrong_start_towards_the_truth(tmp_path: Path) -> None:
    truth = Pose(2.0, 1.5, 0.2)
    guess = Pose(2.08, 1.44, 0.23)
    loc = EkfLocalizer(_map(tmp_path), guess, LocParams(), 0.0885)
    angles = np.linspace(-2.0, 2.0, 400)
    ranges = raycast(truth.x_m, truth.y_m, angles + truth.theta_rad, np.array(ROOM), 5.6)
    est = guess
    for k in range(10):
        est = loc.update((0.0, 0.0), LaserScan(ranges, angles, float(k)))  # robot still
    err0 = math.hypot(guess.x_m - truth.x_m, guess.y_m - truth.y_m)
    err = math.hypot(est.x_m - truth.x_m, est.y_m - truth.y_m)
    assert err < 0.5 * err0
    assert abs(wrap_angle(est.theta_rad - truth.theta_rad)) < 0.5 * 0.03
    assert loc.filter.updates == 10 and loc.snapshot()["mode"] == "ekf"
    # the same scan again (same stamp) is not applied twice
    loc.update((0.0, 0.0), LaserScan(ranges, angles, 9.0))
    assert loc.filter.updates == 10
