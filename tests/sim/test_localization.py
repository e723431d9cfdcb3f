"""The simulator with ``odometry.pose_source: ekf``: every mobile node localizes itself
with the line-feature EKF on noisy odometry, the Brain gets that estimate, the
report carries per-node error figures and a bad ``localization:`` section is
rejected naming the file and the key."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from manetd.cli import main
from manetd.geometry import Pose
from manetd.loc.params import LocParams
from manetd.mission.brain import Brain, BrainInputs
from manetd.mission.contract import Decider, Decision
from manetd.sim.localization import TRACK_COLUMNS
from manetd.sim.report import LOCALIZATION_KEYS, write_report
from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario
from manetd.yamlconf import ConfigError

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


def ekf_data(corridor_data: dict[str, Any], wheel_noise: float, duration_s: float,
             robots_move: bool = True) -> dict[str, Any]:
    data = copy.deepcopy(corridor_data)
    data["duration_s"] = duration_s
    data["warmup_s"] = 3.0
    data["support_robots_move"] = robots_move
    data["odometry"] = {"pose_source": "ekf", "wheel_noise": wheel_noise}
    data["localization"] = {"odometry": {"sigma_dist_1m_m": 0.001, "sigma_heading_1m_rad": 0.0,
                                         "sigma_heading_1rad_rad": 0.0}}
    return data


class Recorder:
    """A Brain that keeps every pose it was given."""

    def __init__(self, brain: Brain) -> None:
        self.brain = brain
        self.poses: list[Pose] = []

    def step(self, now_s: float, inputs: BrainInputs) -> Decision:
        self.poses.append(inputs.pose)
        return self.brain.step(now_s, inputs)

    def snapshot(self) -> Mapping[str, Any]:
        return self.brain.snapshot()


def test_ekf_keeps_the_error_small_while_dead_reckoning_drifts(
        write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    # heavy wheel noise (5 % of each reading: ~6 deg of heading after 1 m) so that dead
    # reckoning drifts visibly within a short run; only the agent moves
    loaded = load_scenario(write_scenario(ekf_data(corridor_data, 0.05, 40.0,
                                                   robots_move=False)))
    assert loaded.loc_params is not None
    assert loaded.loc_params.odometry.wheel_frac == 0.05  # defaults to wheel_noise
    recorders: dict[str, Recorder] = {}

    def factory(nid: str, kind: str, base: str, agent: str, params: Any,
                wps: Sequence[tuple[float, float]]) -> Decider:
        rec = Recorder(Brain(nid, kind, base, agent, params, wps))  # type: ignore[arg-type]
        recorders[nid] = rec
        return rec

    sim = Simulation(loaded, seed=3, controller_factory=factory)
    m = sim.run()
    assert set(m["localization"]) == {"agent"}  # robots that do not move keep the truth
    f = m["localization"]["agent"]
    start = loaded.scenario.agent.start
    moved = sim.world.pose("agent").x_m - start[0]
    assert moved > 5.0  # it did travel
    assert moved <= f["travelled_m"] <= 1.05 * moved  # along the corridor
    assert f["scans"] >= 390 and f["matched_scan_fraction"] > 0.95
    assert f["position_rmse_m"] < 0.03
    assert f["position_max_m"] < 0.08
    assert math.degrees(f["heading_rmse_rad"]) < 2.0
    assert f["dead_reckoning_rmse_m"] > 3.0 * f["position_rmse_m"]
    assert f["dead_reckoning_max_m"] > 3.0 * f["position_max_m"]
    loc = sim.localizers[sim.world.index["agent"]]
    assert loc.ekf_stats.position_errors_m.size == sim.tick  # a sample every tick
    # the support robots, not moving, were given their true pose
    r1 = sim.world.pose("r1")
    assert recorders["r1"].poses[-1] == r1


def test_brain_pose_is_the_ekf_estimate(write_scenario: Any,
                                       corridor_data: dict[str, Any]) -> None:
    loaded = load_scenario(write_scenario(ekf_data(corridor_data, 0.05, 3.0,
                                                   robots_move=False)))
    sim = Simulation(loaded, seed=1)
    sim.warm_up()
    i = sim.world.index["agent"]
    loc = sim.localizers[i]
    for _ in range(20):
        sim.step()
        assert sim.pose_sources.poses()[i] == loc.ekf.pose
    x, y, th = sim.world.state[i].tolist()
    assert loc.ekf.pose != Pose(x, y, th)  # an estimate: noisy odometry, noisy laser


def test_metrics_contract_and_report_files(tmp_path: Path, write_scenario: Any,
                                           corridor_data: dict[str, Any],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    path = write_scenario(ekf_data(corridor_data, 0.01, 3.0))
    out = tmp_path / "report"
    assert main(["sim", str(path), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    nodes = ["r1", "r2", "r3", "r4", "agent"]
    assert list(m["localization"]) == nodes
    for nid in nodes:
        f = m["localization"][nid]
        for key in LOCALIZATION_KEYS:
            assert isinstance(f[key], float) and f[key] >= 0.0, (nid, key)
        assert f"  {nid} " in printed
    assert "localization (EKF)" in printed
    assert (out / "localization.png").stat().st_size > 10_000
    with np.load(out / "localization.npz") as z:
        assert list(z["columns"]) == list(TRACK_COLUMNS)
        tr = z["agent"]
        # one row per trace period, errors consistent with the positions
        assert tr.shape[0] == pytest.approx(3.0 / 0.1, abs=1)
        err = np.hypot(tr[:, 3] - tr[:, 1], tr[:, 4] - tr[:, 2])
        assert np.allclose(err, tr[:, 7])


def test_no_localization_key_without_the_ekf(tmp_path: Path, write_scenario: Any,
                                            corridor_data: dict[str, Any]) -> None:
    data = copy.deepcopy(corridor_data)
    data["duration_s"] = 1.0
    data["odometry"] = {"pose_source": "odometry", "wheel_noise": 0.01}
    sim = Simulation(load_scenario(write_scenario(data)))
    m = sim.run()
    assert "localization" not in m and not sim.localizers
    out = write_report(sim, m, tmp_path / "r", plots=False)
    assert not (out / "localization.npz").exists()


def test_shipped_corridor_ekf_scenario() -> None:
    loaded = load_scenario(SCENARIOS / "corridor_ekf.yaml")
    scn = loaded.scenario
    assert scn.odometry.pose_source == "ekf" and scn.odometry.wheel_noise > 0.0
    p = loaded.loc_params
    assert isinstance(p, LocParams)
    assert p.odometry.wheel_frac == scn.odometry.wheel_noise
    # systematic error as documented: 2 % scale, ~1 deg/m heading drift on its axle
    assert scn.odometry.sigma_scale == 0.02
    drift_deg_per_m = math.degrees(scn.odometry.sigma_wheel_mismatch / scn.body.drive.axle_m)
    assert drift_deg_per_m == pytest.approx(1.0, abs=0.05)
    # the filter is not told a robot's bias, its random walk is widened beyond the
    # simulator's random part to cover it
    assert p.odometry.sigma_dist_1m_m > scn.odometry.sigma_dist_1m_m > 0.0
    assert p.odometry.sigma_heading_1m_rad >= scn.odometry.sigma_wheel_mismatch / \
        scn.body.drive.axle_m
    assert p.odometry.sigma_heading_1rad_rad >= scn.odometry.sigma_scale
    # and its laser model is the simulator's laser
    assert p.laser.sigma_range_m == scn.laser.noise_m and p.laser.sigma_range_frac == 0.0
    corridor = load_scenario(SCENARIOS / "corridor.yaml").scenario
    assert scn.agent == corridor.agent and scn.robots == corridor.robots
    # corridor.yaml stays without odometry error
    assert corridor.odometry.sigma_scale == corridor.odometry.sigma_wheel_mismatch == 0.0


def test_each_robot_gets_its_own_calibration_from_the_seed(
        write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    data = ekf_data(corridor_data, 0.0, 0.5)
    data["odometry"].update(sigma_scale=0.02, sigma_wheel_mismatch=0.0015)
    loaded = load_scenario(write_scenario(data))

    def calibrations(seed: int) -> dict[str, tuple[float, float]]:
        sim = Simulation(loaded, seed=seed)
        return {sim.ids[i]: (loc.calibration.scale_error, loc.calibration.wheel_mismatch)
                for i, loc in sim.localizers.items()}

    a = calibrations(4)
    assert a == calibrations(4)  # reproducible
    assert a != calibrations(5)
    assert len(set(a.values())) == len(a) == 5  # one per robot
    sim = Simulation(loaded, seed=4)
    m = sim.run()
    for nid, f in m["localization"].items():
        assert f["odometry_scale_error"] == a[nid][0]
        assert f["odometry_heading_drift_rad_per_m"] == pytest.approx(
            a[nid][1] / loaded.scenario.body.drive.axle_m)
    # without the keys every calibration is exact
    plain = Simulation(load_scenario(write_scenario(ekf_data(corridor_data, 0.0, 0.5))), seed=4)
    assert all(loc.calibration.exact for loc in plain.localizers.values())


def bad(write_scenario: Any, data: dict[str, Any]) -> ConfigError:
    path = write_scenario(data)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert exc.value.source == str(path)
    assert str(path) in str(exc.value) and exc.value.key in str(exc.value)
    return exc.value


@pytest.mark.parametrize(("mutate", "key"), [
    (lambda d: d["localization"]["odometry"].update(sigma_dist_m=0.1),
     "localization.odometry.sigma_dist_m"),
    (lambda d: d["localization"]["odometry"].update(sigma_dist_1m_m=-0.01),
     "localization.odometry.sigma_dist_1m_m"),
    (lambda d: d["localization"].update(laser={"max_range_m": 0.01}),
     "localization.laser.max_range_m"),
    (lambda d: d["localization"].update(matching={"gate_chi2": "wide"}),
     "localization.matching.gate_chi2"),
    (lambda d: d["localization"].update(odometry=[0.02]), "localization.odometry"),
    (lambda d: d["odometry"].update(pose_source="gps"), "odometry.pose_source"),
    (lambda d: d["odometry"].update(sigma_scale=-0.02), "odometry.sigma_scale"),
    (lambda d: d["odometry"].update(sigma_scale="2 %"), "odometry.sigma_scale"),
    (lambda d: d["odometry"].update(sigma_wheel_mismatch=0.5), "odometry.sigma_wheel_mismatch"),
    (lambda d: d["odometry"].update(sigma_heading_drift=0.01), "odometry.sigma_heading_drift"),
    (lambda d: d["odometry"].update(pose_source="true"), "localization"),
])
def test_bad_localization_config_names_file_and_key(write_scenario: Any,
                                                    corridor_data: dict[str, Any],
                                                    mutate: Any, key: str) -> None:
    data = ekf_data(corridor_data, 0.01, 5.0)
    mutate(data)
    assert bad(write_scenario, data).key == key
