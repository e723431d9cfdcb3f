"""Generated ``manetd run`` configurations load and validate as the daemon's own
(:func:`manetd.config.load_config`) and carry the scenario's geometry and mission."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest

from manetd.config import load_config
from manetd.net.beacons import load_team_key
from manetd.sim.scenario import load_scenario
from manetd.testbed.babel import babeld_socket
from manetd.testbed.configgen import daemon_config, write_config, write_team_key

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


@pytest.mark.parametrize("name", ["testbed_short", "testbed_three", "corridor"])
def test_every_node_config_validates(name: str, tmp_path: Path) -> None:
    loaded = load_scenario(SCENARIOS / f"{name}.yaml")
    scn = loaded.scenario
    key = write_team_key(tmp_path / "team.key")
    assert stat.S_IMODE(key.stat().st_mode) == 0o600
    assert len(load_team_key(key)) == 32
    roster = {n: f"10.77.0.{i + 1}" for i, n in enumerate(scn.node_ids)}
    poses = loaded.scenario.start_poses()
    for n in scn.node_ids:
        robot = n != scn.base.id
        p = poses[n]
        cfg = daemon_config(loaded, n, roster, key, tmp_path / f"{n}.sock",
                            f"/dev/pts/{n}-urg" if robot else None,
                            f"/dev/pts/{n}-k3" if robot else None, (p.x_m, p.y_m, p.theta_rad),
                            state_file=tmp_path / "state" / f"{n}.json",
                            babeld_socket=babeld_socket(tmp_path, n))
        dc = load_config(write_config(tmp_path / f"{n}.yaml", cfg))
        # its manetd reads its own babeld's local interface (babeld_command opens it there)
        assert dc.mesh.link_quality.babeld_local == str(babeld_socket(tmp_path, n))
        assert not dc.mesh.link_quality.signal  # veth pairs have no radio
        assert dc.node.id == n
        assert dc.team.roster == roster
        assert dc.own_address == roster[n]
        assert dc.mesh.interface == "mesh0" and dc.mesh.routing.protocol == 42
        assert dc.brain.r_max_m == scn.radio.r_max_m
        assert dc.brain.v_max_mps == scn.speed_mps
        assert dc.drive == scn.body.drive
        assert (dc.initial_pose.x_m, dc.initial_pose.y_m) == (p.x_m, p.y_m)
        if n == scn.base.id:
            assert dc.node.kind == "base" and not dc.mobile
            assert dc.hardware.laser.backend == "none"
        else:
            assert dc.mobile and dc.hardware.base.url == f"/dev/pts/{n}-k3"
            # each node keeps its pose in a file of its own (a restart takes it up)
            assert dc.hardware.base.state_file == str(tmp_path / "state" / f"{n}.json")
            assert dc.hardware.laser.url == f"/dev/pts/{n}-urg"
            # the driver may drive as fast as the simulated wheels allow
            r = scn.body.drive.wheel_radius_m
            assert dc.hardware.base.khepera.max_wheel_speed_mps == pytest.approx(
                scn.body.drive.wheel_max_radps * r)
        if n == scn.agent.id:
            assert dc.node.kind == "agent"
            assert dc.waypoints == tuple(scn.agent.route())
        else:
            assert dc.waypoints == ()
