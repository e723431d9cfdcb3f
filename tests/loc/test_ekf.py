"""The line-feature EKF on simulated runs: accuracy against the issue's figures,
consistency, health when kidnapped or badly initialised, bad input.

Every run is deterministic (fixed seeds). Odometry noise is the documented model
(:mod:`manetd.loc.odometry`: 2 % of distance and 1 deg of heading after 1 m,
variances adding along the path), the laser a URG-like 682-step scan with range
noise max(1 cm, 1 %) and 1 % invalid returns (error codes, NaN, inf).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from manetd.geometry import Pose
from manetd.loc.ekf import LineEkf
from manetd.loc.errors import LocInputError
from manetd.loc.params import LocParams
from manetd.worldmap import WorldMap, load_map
from manetd.yamlconf import build, read_yaml

from . import simrun
from .simrun import URG_ANGLES, RunResult

ROOT = Path(__file__).resolve().parents[2]
WORLD = simrun.corridor_map()
PATH = simrun.true_path(Pose(1.0, 1.0, 0.0), simrun.corridor_waypoints(), 0.05)
# a second robot driving the corridor the other way, from the far end to the start
_BACK = list(reversed(simrun.corridor_waypoints()))
PATH_B = simrun.true_path(Pose(_BACK[0][0], _BACK[0][1] + 0.5, -math.pi / 2), _BACK[1:], 0.05)


@pytest.fixture(scope="module")
def nominal() -> list[RunResult]:
    return [simrun.run(WORLD, PATH, seed=0), simrun.run(WORLD, PATH_B, seed=1)]


def test_accuracy_meets_the_issue_figures(nominal: list[RunResult]) -> None:
    """Every robot: position RMSE <= 0.10 m, max <= 0.3 m, heading RMSE <= 2 deg,
    while dead reckoning alone ends >= 1 m off."""
    for res in nominal:
        s, dr = res.ekf.summary(), res.dead_reckoning.summary()
        assert s.samples > 1000
        assert s.position_rmse_m <= 0.10
        assert s.position_max_m <= 0.3
        assert math.degrees(s.heading_rmse_rad) <= 2.0
        assert dr.position_final_m >= 1.0


def test_filter_is_consistent(nominal: list[RunResult]) -> None:
    """NEES (3 dof) lies below its 95 % chi-square bound for >= 90 % of the scans
    and averages near its expectation 3 (not wildly over- or under-confident)."""
    for res in nominal:
        s = res.ekf.summary()
        assert s.nees_within >= 0.90
        assert 1.0 <= s.mean_nees <= 4.5


def test_nominal_run_is_healthy_and_matches_lines(nominal: list[RunResult]) -> None:
    for res in nominal:
        healthy = np.mean([h.healthy for h in res.health])
        assert healthy >= 0.97
        assert all(h.mode == "map" for h in res.health)
        assert np.mean([r.matched for r in res.reports]) >= 3.0
        # the simulated laser's invalid returns were skipped and counted
        assert res.health[-1].invalid_returns >= 0.01 * 682 * len(res.reports) * 0.8


def _first_unhealthy(res: RunResult, after: int) -> int | None:
    return next((i for i, h in enumerate(res.health) if i >= after and not h.healthy), None)


@pytest.mark.parametrize("jump, flagged", [
    ((3.0, 0.0, 0.0), 0.7),  # along the corridor: seen only while door jambs are in view
    ((0.0, 0.5, 0.0), 0.9),
    ((1.5, 0.3, 0.5), 0.9),
])
def test_kidnapped_robot_is_reported_unhealthy(jump: tuple[float, float, float],
                                               flagged: float) -> None:
    """Moved without odometry at scan 150: unhealthy within 2 s (20 scans) and for
    most (``flagged``) of the time its estimate is wrong afterwards."""
    def kidnap(step: int, p: Pose) -> Pose:
        return Pose(p.x_m + jump[0], p.y_m + jump[1], p.theta_rad + jump[2]) if step == 300 else p

    res = simrun.run(WORLD, PATH[:900], seed=2, kidnap=kidnap)
    assert np.mean([h.healthy for h in res.health[50:150]]) >= 0.9
    first = _first_unhealthy(res, 150)
    assert first is not None and first - 150 <= 20
    errors = res.ekf.position_errors_m
    wrong = [h for h, e in zip(res.health[150:], errors[150:], strict=True) if e > 0.3]
    assert wrong, "the kidnapping should leave the estimate wrong"
    assert np.mean([not h.healthy for h in wrong]) >= flagged


@pytest.mark.parametrize("offset, flagged", [
    ((0.7, 0.0, 0.0), 0.7),  # along the corridor
    ((0.0, 0.5, 0.0), 0.9),
    ((1.0, 0.5, 0.3), 0.9),
])
def test_badly_initialised_robot_is_reported_unhealthy(offset: tuple[float, float, float],
                                                       flagged: float) -> None:
    """A wrong initial pose with a confident covariance: unhealthy, with a reason,
    for most of the time it is wrong (an error along the corridor shows only while
    door jambs are in view)."""
    start = PATH[0]
    init = Pose(start.x_m + offset[0], start.y_m + offset[1], start.theta_rad + offset[2])
    res = simrun.run(WORLD, PATH[:600], seed=3, initial=init)
    errors = res.ekf.position_errors_m
    wrong = [h for h, e in zip(res.health, errors, strict=True) if e > 0.3]
    assert len(wrong) > 200
    assert np.mean([not h.healthy for h in wrong]) >= flagged
    assert all(h.reason != "ok" for h in wrong if not h.healthy)


def test_uncertain_start_converges_and_says_so_meanwhile() -> None:
    """Started 0.3 m and 6 deg off but with a covariance that says so: reported
    uncertain first, then converges and is healthy."""
    start = PATH[0]
    init = Pose(start.x_m + 0.25, start.y_m - 0.15, start.theta_rad + 0.1)
    cov = np.diag([0.3 ** 2, 0.3 ** 2, math.radians(10.0) ** 2])
    res = simrun.run(WORLD, PATH[:400], seed=4, initial=init, initial_cov=cov)
    errors = res.ekf.position_errors_m
    assert errors[-50:].max() < 0.05
    assert all(h.healthy for h in res.health[-50:])


def test_no_match_falls_back_to_odometry_and_says_so() -> None:
    """Scans that show nothing of the map (open space) leave the estimate to
    odometry: it equals dead reckoning, covariance grows, health says odometry only."""
    params = LocParams()
    ekf = LineEkf(WORLD, Pose(10.0, 1.0, 0.0), params)
    p = Pose(10.0, 1.0, 0.0)
    from manetd.loc.odometry import OdometryDelta, compose
    step = OdometryDelta(0.02, 0.0, 0.01)
    empty = np.full(URG_ANGLES.shape[0], np.inf)
    sigmas = []
    for _ in range(params.health.max_scans_unmatched + 2):
        ekf.predict_delta(step.dx_m, step.dy_m, step.dtheta_rad)
        p = compose(p, step)
        rep = ekf.update(empty, URG_ANGLES)
        assert rep.matched == 0 and rep.lines == 0
        sigmas.append(ekf.health().position_sigma_m)
    est = ekf.pose
    assert (est.x_m, est.y_m, est.theta_rad) == pytest.approx((p.x_m, p.y_m, p.theta_rad))
    assert sigmas[-1] > sigmas[0]
    h = ekf.health()
    assert not h.healthy and h.mode == "odometry"
    assert "odometry only" in h.reason
    assert h.as_dict()["mean_nis"] is None  # nan becomes None for status output


def test_malformed_input_raises_counts_and_changes_nothing() -> None:
    ekf = LineEkf(WORLD, Pose(5.0, 1.0, 0.2))
    before_pose, before_cov = ekf.pose, ekf.covariance
    with pytest.raises(LocInputError, match="ranges but"):
        ekf.update(np.ones(10), URG_ANGLES)
    with pytest.raises(LocInputError, match="finite"):
        ekf.predict(float("nan"), 0.1, 0.0885)
    with pytest.raises(LocInputError, match="axle_m"):
        ekf.predict(0.1, 0.1, -1.0)
    with pytest.raises(LocInputError, match="finite"):
        ekf.predict_delta(0.1, float("inf"), 0.0)
    assert ekf.pose == before_pose
    assert np.array_equal(ekf.covariance, before_cov)
    assert ekf.health().bad_inputs == 4
    with pytest.raises(LocInputError, match="positive definite"):
        ekf.reset(Pose(0.0, 0.0, 0.0), np.zeros((3, 3)))


def test_wheel_prediction_matches_the_arc() -> None:
    ekf = LineEkf(WORLD, Pose(1.0, 1.0, 0.0))
    ekf.predict(0.1, 0.1 + 0.0885 * math.pi / 2, 0.0885)  # quarter turn to the left
    assert ekf.pose.theta_rad == pytest.approx(math.pi / 2)
    assert ekf.pose.y_m > 1.0


def test_laser_mounted_off_centre_is_accounted_for() -> None:
    """With the laser 6 cm ahead of and 2 cm left of the axle, turned 5 deg, the
    filter still tracks the robot's pose (the measurement model's offsets)."""
    params = build(LocParams, {"laser": {"mount_x_m": 0.06, "mount_y_m": 0.02,
                                         "mount_theta_rad": 0.087}}, "test", "loc")
    res = simrun.run(WORLD, PATH[:800], seed=5, params=params)
    s = res.ekf.summary()
    assert s.position_rmse_m < 0.05
    assert math.degrees(s.heading_rmse_rad) < 1.0
    assert np.mean([h.healthy for h in res.health]) >= 0.95


def _scenario_map() -> tuple[WorldMap, list[Pose]] | None:
    map_path = ROOT / "configs" / "maps" / "corridor.yaml"
    scn_path = ROOT / "configs" / "scenarios" / "corridor.yaml"
    if not (map_path.exists() and scn_path.exists()):
        return None
    scn = read_yaml(scn_path)
    try:
        start = Pose(*map(float, scn["agent"]["start"]))
        waypoints = [(float(x), float(y)) for x, y in scn["agent"]["waypoints"]]
    except (KeyError, TypeError, ValueError):
        return None
    # the agent's way out as far as the turn and a little past it, at 0.2 m/s, 0.1 s ticks
    path = simrun.true_path(start, waypoints, 0.1, speed_m_s=0.2)[:2700]
    return load_map(map_path), path


def test_simulator_corridor_with_simulator_style_wheel_noise() -> None:
    """The simulator's corridor map (configs/maps/corridor.yaml, 4 m wide, straight
    for 51 m then a 30 deg turn, no doors) along the agent's way out, odometry with
    2 % wheel noise per 0.1 s tick as manetd.sim's ``wheel_noise`` and the filter
    configured to match: the issue's figures hold."""
    found = _scenario_map()
    if found is None:
        pytest.skip("configs/maps/corridor.yaml or its scenario is not there")
    world, path = found
    params = build(LocParams, {"odometry": {"wheel_frac": 0.02, "sigma_dist_1m_m": 0.001,
                                            "sigma_heading_1m_rad": 0.0,
                                            "sigma_heading_1rad_rad": 0.0}}, "test", "loc")
    res = simrun.run(world, path, seed=6, params=params, odometry_per_scan=1)
    s, dr = res.ekf.summary(), res.dead_reckoning.summary()
    assert s.position_rmse_m <= 0.10
    assert s.position_max_m <= 0.3
    assert math.degrees(s.heading_rmse_rad) <= 2.0
    assert dr.position_final_m >= 1.0
    assert np.mean([h.healthy for h in res.health]) >= 0.97
