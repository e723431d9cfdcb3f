"""EKF wiring: odometry increments reach the filter in the right frame; scans correct it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from manetd.daemon import LaserScan
from manetd.daemon_wiring import EkfLocalizer
from manetd.geometry import Pose, raycast, wrap_angle
from manetd.loc.params import LocParams

ROOM = [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]]


def _map(tmp_path: Path) -> str:
    p = tmp_path / "room.yaml"
    p.write_text("name: room\nwalls:\n" + "".join(f"  - {w}\n" for w in ROOM))
    return str(p)


def test_pure_odometry_is_followed_exactly(tmp_path: Path) -> None:
    start = Pose(1.0, 1.0, 0.3)
    loc = EkfLocalizer(_map(tmp_path), start, LocParams())
    # an arc then a turn in place, as odometry poses
    poses = [start]
    x, y, th = start.x_m, start.y_m, start.theta_rad
    for k in range(100):
        v, w = (0.02, 0.05) if k < 70 else (0.0, -0.1)
        x += v * math.cos(th)
        y += v * math.sin(th)
        th = wrap_angle(th + w)
        poses.append(Pose(x, y, th))
    est = start
    for p in poses:
        est = loc.update(p, None)
    assert est.x_m == pytest.approx(x, abs=1e-9) and est.y_m == pytest.approx(y, abs=1e-9)
    assert wrap_angle(est.theta_rad - th) == pytest.approx(0.0, abs=1e-9)


def test_scans_pull_a_wrong_start_towards_the_truth(tmp_path: Path) -> None:
    truth = Pose(2.0, 1.5, 0.2)
    guess = Pose(2.08, 1.44, 0.23)
    loc = EkfLocalizer(_map(tmp_path), guess, LocParams())
    angles = np.linspace(-2.0, 2.0, 400)
    ranges = raycast(truth.x_m, truth.y_m, angles + truth.theta_rad, np.array(ROOM), 5.6)
    est = guess
    for k in range(10):
        est = loc.update(guess, LaserScan(ranges, angles, float(k)))  # robot still: odometry constant
    err0 = math.hypot(guess.x_m - truth.x_m, guess.y_m - truth.y_m)
    err = math.hypot(est.x_m - truth.x_m, est.y_m - truth.y_m)
    assert err < 0.5 * err0
    assert abs(wrap_angle(est.theta_rad - truth.theta_rad)) < 0.5 * 0.03
    assert loc.updates == 10 and loc.snapshot()["mode"] == "ekf"
    # the same scan again (same stamp) is not applied twice
    loc.update(guess, LaserScan(ranges, angles, 9.0))
    assert loc.updates == 10
