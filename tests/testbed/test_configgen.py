"""Generated ``manetd run`` configurations load and validate as the daemon's own
(:func:`manetd.daemon.config.load_config`) and carry the scenario's geometry, mission and
routing daemon; olsrd's configuration is the shipped one with only the interface and
the scenario's timers changed."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest

from manetd.daemon.config import load_config
from manetd.daemon.wiring import brain
from manetd.mission.brain import Brain
from manetd.net.beacons import load_team_key
from manetd.sim.babelconf import with_smoothing
from manetd.sim.olsrconf import OlsrConfError, model_fields, routes_and_jsoninfo, templated
from manetd.sim.routing_timers import RoutingTimers
from manetd.sim.scenario import load_scenario
from manetd.testbed.babel import babeld_socket
from manetd.testbed.configgen import daemon_config, write_config, write_team_key
from manetd.testbed.netns import Mesh, RunRecord
from manetd.testbed.olsr import SHIPPED_CONF
from manetd.testbed.routingd import RoutingDaemons

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


@pytest.mark.parametrize("name", ["testbed_short", "testbed_three", "corridor", "corridor_ekf",
                                  "corridor_realistic"])
def test_every_node_config_validates(name: str, tmp_path: Path) -> None:
    loaded = load_scenario(SCENARIOS / f"{name}.yaml")
    scn = loaded.scenario
    mesh = Mesh("mtx", list(scn.node_ids), RunRecord(tmp_path / "mtx.json"))
    routing = RoutingDaemons(scn.routing.daemon, mesh, tmp_path, tmp_path, scn.routing)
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
                            mesh_routing=routing.mesh_section(n))
        dc = load_config(write_config(tmp_path / f"{n}.yaml", cfg))
        assert dc.mesh.routing.daemon == scn.routing.daemon
        if scn.routing.daemon == "babeld":
            # its manetd reads its own babeld's local interface (babeld_command opens it there)
            assert dc.mesh.link_quality.babeld_local == str(babeld_socket(tmp_path, n))
            assert dc.mesh.routing.protocol == 42
        else:
            # jsoninfo on the namespace's loopback, routes as the robots' configuration says
            robot = load_config(SCENARIOS.parent / "robot.yaml")
            assert dc.mesh.link_quality.olsrd_jsoninfo == robot.mesh.link_quality.olsrd_jsoninfo
            assert (dc.mesh.routing.protocol, dc.mesh.routing.table) == \
                (robot.mesh.routing.protocol, robot.mesh.routing.table) == (100, 254)
        assert not dc.mesh.link_quality.signal  # veth pairs have no radio
        assert dc.node.id == n
        assert dc.team.roster == roster
        assert dc.own_address == roster[n]
        assert dc.mesh.interface == "mesh0"
        # the Brain's parameters are the simulator's, every one (the link prior's too),
        # and so is its known map
        assert dc.brain == loaded.brain_params
        known = tuple(tuple(w) for w in loaded.world_map.walls.tolist())
        sims = Brain(n, dc.node.kind, scn.base.id, scn.agent.id, loaded.brain_params, walls=known)
        assert brain(dc).prior.walls == sims.prior.walls
        assert dc.brain.r_max_m == scn.brain.get("r_max_m", scn.radio.r_max_m)
        assert dc.brain.v_max_mps == scn.speed_mps
        assert dc.drive == scn.body.drive
        assert (dc.control.laser_stale_s, dc.control.blind, dc.control.creep_speed_mps) == (
            scn.control.laser_stale_s, scn.control.blind, scn.control.creep_speed_mps)
        assert (dc.initial_pose.x_m, dc.initial_pose.y_m) == (p.x_m, p.y_m)
        if n != scn.base.id and loaded.loc_params is not None:
            # the daemon's own EKF path, with the simulator's filter settings and map
            assert dc.localization.mode == "ekf" and dc.localization.ekf == loaded.loc_params
            assert Path(dc.localization.map).read_text() == (
                SCENARIOS / loaded.scenario.map).read_text()
        else:
            assert dc.localization.mode == "odometry"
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
            # the way out, as the simulator gives it: the Brain adds the way back
            # itself (a route with the way back made it go out and back twice)
            assert dc.waypoints == scn.agent.waypoints
        else:
            assert dc.waypoints == ()


def test_olsrd_conf_is_the_shipped_one_with_interface_and_timers_only() -> None:
    text = SHIPPED_CONF.read_text()
    timers = RoutingTimers(hello_interval_s=0.2, neighbour_hold_s=0.6, tc_interval_s=0.4, topology_hold_s=1.2)
    out = templated(text, "mesh0", timers)
    changed = [(a.strip(), b.strip()) for a, b in zip(text.splitlines(), out.splitlines(), strict=True)
               if a != b]
    assert changed == [('Interface "wlan0"', 'Interface "mesh0"'),
                       ("HelloInterval       1.0", "HelloInterval       0.2"),
                       ("HelloValidityTime   6.0", "HelloValidityTime   0.6"),
                       ("TcInterval          2.0", "TcInterval          0.4"),
                       ("TcValidityTime      60.0", "TcValidityTime      1.2")]
    assert "HelloInterval       0.5" in templated(text, "mesh0", timers, hello_interval_s=0.5)
    # the file's own timers are written back as they are: olsrd takes "1.0", not "1"
    same = templated(text, "wlan0", RoutingTimers(**model_fields(text)))
    assert same == text, [b for a, b in zip(text.splitlines(), same.splitlines(), strict=True) if a != b]
    spec = routes_and_jsoninfo(out)
    assert (spec.protocol, spec.table, spec.jsoninfo) == (100, 254, "127.0.0.1:9090")


@pytest.mark.parametrize(("edit", "problem"), [
    (lambda t: t.replace('Interface "wlan0"', 'Interface "wlan0" "wlan1"\nInterface "eth0"'),
     "one Interface block, found 2"),
    (lambda t: t.replace("    TcInterval          2.0\n", ""), "one TcInterval line, found 0"),
    (lambda t: t.replace("RtProto         100", "RtProto         x"), "RtProto"),
    (lambda t: t.split("LoadPlugin")[0], "olsrd_jsoninfo"),
])
def test_an_olsrd_conf_that_cannot_be_templated_is_an_error_naming_what(edit, problem: str) -> None:  # type: ignore[no-untyped-def]
    text = edit(SHIPPED_CONF.read_text())
    with pytest.raises(OlsrConfError, match=problem):
        templated(text, "mesh0", RoutingTimers())
        routes_and_jsoninfo(text)


@pytest.mark.parametrize(("name", "smoothing_s"), [("corridor", 0.0), ("testbed_short", 0.0),
                                                   ("corridor_walls", 4.0), ("corridor_realistic", 4.0)])
def test_babeld_smooths_metrics_where_links_fade(name: str, smoothing_s: float, tmp_path: Path) -> None:
    # hard-edged disk links: no smoothing (a silent link is replaced within ~1 s); links
    # with a transitional region: babeld's default, or every hello's fading flips routes
    scn = load_scenario(SCENARIOS / f"{name}.yaml").scenario
    timers = with_smoothing(scn.routing, scn.radio)  # the model's too
    assert timers.smoothing_half_life_s == smoothing_s
    mesh = Mesh("mtx", list(scn.node_ids), RunRecord(tmp_path / "mtx.json"))
    routing = RoutingDaemons("babeld", mesh, tmp_path, tmp_path, timers)
    cmd = routing.command(scn.agent.id)
    assert cmd[cmd.index(f"smoothing-half-life {smoothing_s:g}") - 1] == "-C"
