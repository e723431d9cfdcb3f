"""Scans at rest (:class:`manetd.loc.params.StillUpdate`): a standing robot does not
fuse the same view again and again into an overconfident estimate, but still
converges when it starts uncertain, and a moving one fuses every scan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manetd.geometry import Pose
from manetd.loc.ekf import LineEkf
from manetd.loc.params import LocParams
from manetd.yamlconf import ConfigError, build

from . import simrun
from .simrun import URG_ANGLES

WORLD = simrun.corridor_map()
# standing between two door recesses, jambs in view on both walls
STAND = Pose(12.4, 1.1, 0.1)
NO_FLOOR = build(LocParams, {"still": {"sigma_xy_m": 0.0, "sigma_theta_rad": 0.0}}, "t", "loc")


def standing(params: LocParams, scans: int, seed: int, initial: Pose | None = None,
             initial_cov: np.ndarray | None = None) -> simrun.RunResult:
    """A robot standing at STAND for ``scans`` scans (odometry reads nothing)."""
    return simrun.run(WORLD, [STAND] * (scans + 1), seed=seed, params=params,
                      odometry_per_scan=1, initial=initial, initial_cov=initial_cov)


def test_standing_robot_keeps_a_covariance_floor_and_stays_consistent() -> None:
    """1500 scans (150 s at 10 Hz) standing: with the floor the position sigma stays
    near ``still.sigma_xy_m`` and the NEES within its 95 % bound for >= 90 % of the
    scans; fusing every scan (no floor) shrinks the sigma by far more and the same
    errors no longer fit it."""
    p = LocParams()
    with_floor = standing(p, 1500, seed=21)
    sig = with_floor.health[-1].position_sigma_m
    assert 0.5 * p.still.sigma_xy_m <= sig <= 1.5 * p.still.sigma_xy_m
    assert with_floor.ekf.summary().nees_within >= 0.90
    assert with_floor.ekf.summary().position_max_m < 0.02
    assert all(h.healthy for h in with_floor.health[10:])
    fused = [r.fused for r in with_floor.reports]
    assert fused[0] and not all(fused)
    without = standing(NO_FLOOR, 1500, seed=21)
    assert without.health[-1].position_sigma_m < 0.3 * sig
    assert all(r.fused for r in without.reports if r.matched)


def test_uncertain_robot_converges_standing() -> None:
    """Started 0.15 m off with a covariance that says so, standing: converges."""
    init = Pose(STAND.x_m + 0.12, STAND.y_m - 0.09, STAND.theta_rad + 0.05)
    cov = np.diag([0.2 ** 2, 0.2 ** 2, math.radians(5.0) ** 2])
    p = LocParams()
    res = standing(p, 200, seed=22, initial=init, initial_cov=cov)
    errors = res.ekf.position_errors_m
    assert errors[-20:].max() < 0.02
    assert res.health[-1].healthy
    # it kept fusing while uncertain, down to about the floor
    assert sum(r.fused for r in res.reports) > 1
    assert res.health[-1].position_sigma_m <= 1.5 * p.still.sigma_xy_m


def test_moving_robot_fuses_every_matched_scan() -> None:
    path = simrun.true_path(Pose(1.0, 1.0, 0.0), simrun.corridor_waypoints(), 0.05)[:400]
    res = simrun.run(WORLD, path, seed=23)
    matched = [r for r in res.reports if r.matched]
    assert len(matched) > 150
    assert all(r.fused for r in matched)


def test_turning_on_the_spot_counts_as_moving() -> None:
    # a floor so high that only motion decides
    params = build(LocParams, {"still": {"sigma_xy_m": 1.0, "sigma_theta_rad": 1.0}}, "t", "loc")
    ekf = LineEkf(WORLD, STAND, params)
    rng = np.random.default_rng(24)
    assert ekf.update(simrun.scan(WORLD, STAND, rng, params), URG_ANGLES).fused  # the first
    assert not ekf.update(simrun.scan(WORLD, STAND, rng, params), URG_ANGLES).fused
    # a turn below min_turn_rad: still at rest
    ekf.predict_delta(0.0, 0.0, 0.5 * params.still.min_turn_rad)
    assert not ekf.update(simrun.scan(WORLD, STAND, rng, params), URG_ANGLES).fused
    ekf.predict_delta(0.0, 0.0, params.still.min_turn_rad)
    turned = Pose(STAND.x_m, STAND.y_m, STAND.theta_rad + 1.5 * params.still.min_turn_rad)
    assert ekf.update(simrun.scan(WORLD, turned, rng, params), URG_ANGLES).fused
    # and so does driving min_travel_m, not half of it
    step = 0.5 * params.still.min_travel_m
    pose = turned
    for fused in (False, True):
        ekf.predict_delta(step * 1.01, 0.0, 0.0)
        pose = Pose(pose.x_m + step * 1.01 * math.cos(pose.theta_rad),
                    pose.y_m + step * 1.01 * math.sin(pose.theta_rad), pose.theta_rad)
        assert ekf.update(simrun.scan(WORLD, pose, rng, params), URG_ANGLES).fused == fused


def test_bad_still_values_name_the_key() -> None:
    with pytest.raises(ConfigError) as exc:
        build(LocParams, {"still": {"sigma_xy_m": -1.0}}, "robot.yaml", "loc")
    assert exc.value.key == "loc.still.sigma_xy_m"
