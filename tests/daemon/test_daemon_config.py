"""Robot configuration: shipped examples accepted, broken ones rejected naming file, key, fix."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from manetd.daemon import config_cli
from manetd.daemon.config import DaemonConfig, load_config
from manetd.yamlconf import ConfigError

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
EXAMPLES = ["robot.yaml", "agent.yaml", "base.yaml"]


def _check(files: list[str], no_files: bool = False) -> int:
    return config_cli.run(argparse.Namespace(files=files, no_files=no_files, json=False))


@pytest.mark.parametrize("name", EXAMPLES)
def test_every_shipped_example_is_accepted(name: str) -> None:
    cfg = load_config(CONFIGS / name)
    assert cfg.node.id in cfg.team.roster
    assert cfg.control.rate_hz == 20.0
    assert cfg.mesh.routing.protocol == 100 and cfg.mesh.routing.table == 254
    assert _check([str(CONFIGS / name)], no_files=True) == 0


def test_examples_have_the_right_kinds_and_devices() -> None:
    robot, agent, base = (load_config(CONFIGS / n) for n in EXAMPLES)
    assert (robot.node.kind, agent.node.kind, base.node.kind) == ("robot", "agent", "base")
    assert robot.mobile and agent.mobile and not base.mobile
    assert agent.waypoints and not robot.waypoints
    assert robot.hardware.laser.url == "/dev/urg"  # the udev rule's name
    assert robot.team.roster == agent.team.roster == base.team.roster


def test_check_config_also_checks_the_team_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (CONFIGS / "robot.yaml").read_text()
    cfg = tmp_path / "robot.yaml"
    cfg.write_text(text.replace("/etc/manetd/team.key", "team.key"))  # relative: next to the file
    assert _check([str(cfg)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'team.key'}: team key file not found" in err and "manetd keygen" in err
    (tmp_path / "team.key").write_text("00" * 8)  # 8 bytes: too short
    (tmp_path / "team.key").chmod(0o640)
    assert _check([str(cfg)]) == 2
    assert "hex team key is 8 bytes, at least 16 needed" in capsys.readouterr().err
    (tmp_path / "team.key").write_bytes(bytes(range(32)))
    (tmp_path / "team.key").chmod(0o644)  # others may read it
    assert _check([str(cfg)]) == 2
    assert "mode 644): refused (fix: chown root:manetd" in capsys.readouterr().err
    (tmp_path / "team.key").write_bytes(bytes(range(32)))
    (tmp_path / "team.key").chmod(0o600)
    assert _check([str(cfg)]) == 0
    assert capsys.readouterr().out.startswith(f"ok {cfg}: r1 (robot)")


def test_check_config_checks_the_telemetry_key_by_the_same_rule(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The agent's and the base's configurations name the telemetry key; a robot's none."""
    team = tmp_path / "team.key"
    team.write_bytes(bytes(range(32)))
    team.chmod(0o640)
    tele = tmp_path / "telemetry.key"
    for name in ("agent.yaml", "base.yaml"):
        text = (CONFIGS / name).read_text().replace("/etc/manetd/team.key", str(team))
        cfg = tmp_path / name
        cfg.write_text(text.replace("/etc/manetd/telemetry.key", "telemetry.key"))  # relative
        assert load_config(cfg).telemetry.key_file == str(tele)
        assert _check([str(cfg)], no_files=True) == 0
        for content, mode, problem in [(None, 0, "telemetry key file not found"),
                                       (bytes(range(64, 96)), 0o640, "weak: it is text"),
                                       (bytes(range(160, 192)), 0o604, "mode 604): refused")]:
            tele.unlink(missing_ok=True)
            if content is not None:
                tele.write_bytes(content)
                tele.chmod(mode)
            assert _check([str(cfg)]) == 2
            err = capsys.readouterr().err
            assert f"REJECTED {cfg}: telemetry.key_file: {tele}: " in err and problem in err, err
        tele.chmod(0o640)
        assert _check([str(cfg)]) == 0, capsys.readouterr().err
    assert load_config(CONFIGS / "robot.yaml").telemetry.key_file == ""  # robots hold none


def _mutate(data: dict[str, Any], dotted: str, value: Any) -> None:
    *path, last = dotted.split(".")
    node = data
    for p in path:
        node = node.setdefault(p, {})
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value


_DELETE = object()

BROKEN = [
    # (file, key path, value, expected key in the message, expected problem text)
    ("robot.yaml", "control.rate_hx", 20, "control.rate_hx", "unknown key"),
    ("robot.yaml", "control.rate_hz", -5, "control.rate_hz", "must be > 0"),
    ("robot.yaml", "control.rate_hz", "fast", "control.rate_hz", "expected a number"),
    ("robot.yaml", "control.blind", "guess", "control.blind", "is not one of"),
    ("robot.yaml", "team.roster.r2", "10.42.0.300", "team.roster.r2", "is not an IPv4 or IPv6 address"),
    ("robot.yaml", "team.roster.r2", "10.42.0.11", "team.roster.r2", "also the address of 'r1'"),
    ("robot.yaml", "team.agent", "ghost", "team.agent", "is not in the roster"),
    ("robot.yaml", "node.id", "r9", "node.id", "is not in team.roster"),
    ("robot.yaml", "node.kind", "base", "node.kind", "kind base but team.base is 'base'"),
    ("base.yaml", "node.kind", "robot", "node.kind", "is the team's base but kind is robot"),
    ("robot.yaml", "mesh.routing.protocol", 3, "mesh.routing.protocol", "kernel's/boot's"),
    ("robot.yaml", "mesh.routing.daemon", "babeld", "mesh.routing.protocol", "protocol 42"),
    ("robot.yaml", "mesh.routing.protocol", 300, "mesh.routing.protocol", "must be <= 255"),
    ("robot.yaml", "beacons.port", 0, "beacons.port", "must be >= 1"),
    ("robot.yaml", "beacons.bind_address", "::1", "beacons.bind_address", "same IP version"),
    ("robot.yaml", "beacons.delivery", "multicast", "beacons.delivery", "is not one of"),
    ("robot.yaml", "beacons.bind_address", "10.42.0.11", "beacons.bind_address",
     "with delivery: broadcast: a socket bound to a unicast address hears no broadcast"),
    ("robot.yaml", "team.roster.r1", "fd42::11", "beacons.delivery",
     "broadcast needs an IPv4 roster address"),
    ("robot.yaml", "hardware.base.khepera.axle_m", 0.0886, "hardware.base.khepera.axle_m",
     "differs from drive.axle_m"),
    ("robot.yaml", "hardware.base.backend", "none", "hardware.base.backend", "needs wheels"),
    ("robot.yaml", "hardware.laser.backend", "hokuyo", "hardware.laser.backend", "is not one of"),
    ("robot.yaml", "hardware.laser.rate_hz", 40.0, "hardware.laser.rate_hz", "must be <= 10"),
    ("robot.yaml", "drive.lookahead_m", 0.0, "drive.lookahead_m", "must be > 0"),
    ("robot.yaml", "brain.help_release_fraction", 0.8, "brain.help_release_fraction",
     "must be below help_fraction"),
    ("robot.yaml", "brain.v_max_mps", float("nan"), "brain.v_max_mps", "finite number"),
    ("robot.yaml", "waypoints", [[1.0, 2.0]], "waypoints", "only the agent follows waypoints"),
    ("agent.yaml", "waypoints", [[1.0, 2.0, 3.0]], "waypoints[0]", "expected 2 items"),
    ("robot.yaml", "localization.mode", "ekf", "localization.map", "is empty with mode: ekf"),
    ("base.yaml", "localization", {"mode": "ekf", "map": "m.yaml"}, "localization.mode",
     "ekf needs wheels (odometry) and a laser"),
    ("robot.yaml", "node.id", _DELETE, "node.id", "missing required key"),
    ("robot.yaml", "mesh.routing.source", "static", "mesh.routing.static_routes", "is empty"),
    ("robot.yaml", "control.obstacle_range_m", 0.4, "control.obstacle_range_m",
     "shorter than brain.wall_threshold_m"),
    ("robot.yaml", "control.obstacle_range_m", 0.0, "control.obstacle_range_m", "must be > 0"),
    ("robot.yaml", "recording.flush_interval_s", 2.0, "recording.flush_interval_s", "must be <= 1"),
    ("robot.yaml", "recording.max_file_bytes", 1000, "recording.max_file_bytes", "must be >= 65536"),
    ("robot.yaml", "recording.max_file_bytes", 1 << 32, "recording.max_file_bytes",
     "more than max_total_bytes"),
    ("robot.yaml", "recording.dir", "", "recording.dir", "is empty with enabled: true"),
    ("robot.yaml", "recording.enabled", "yes please", "recording.enabled", "expected"),
    ("robot.yaml", "recording.min_free_bytes", -1, "recording.min_free_bytes", "must be >= 0"),
    ("robot.yaml", "recording.directory", "/tmp", "recording.directory", "unknown key"),
    ("base.yaml", "view.http", "8080", "view.http", "is not HOST:PORT"),
    ("base.yaml", "view.http", "/run/view.sock", "view.http", "is not HOST:PORT"),
    ("robot.yaml", "view.port", 70000, "view.port", "must be <= 65535"),
    ("robot.yaml", "view.period_s", 0.0, "view.period_s", "must be >= 0.05"),
]


@pytest.mark.parametrize(("name", "dotted", "value", "key", "problem"), BROKEN,
                         ids=[f"{b[1]}={b[2]!r}" for b in BROKEN])
def test_broken_configurations_name_file_key_and_fix(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        name: str, dotted: str, value: Any, key: str, problem: str) -> None:
    data = yaml.safe_load((CONFIGS / name).read_text())
    _mutate(data, dotted, value)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: {key}: "), msg
    assert problem in msg
    assert err.value.fix or "(fix:" in msg or "one of" in msg
    assert _check([str(path)], no_files=True) == 2
    assert f"REJECTED {path}: {key}: " in capsys.readouterr().err


def test_yaml_syntax_error_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text("node:\n  id: r1\n  kind: [robot\n")
    with pytest.raises(ConfigError, match=re.escape(str(path)) + r": <top>: not valid YAML at line \d+"):
        load_config(path)


def test_one_bad_file_among_good_ones_fails_the_check(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("node: {id: r1}\n")
    files = [str(CONFIGS / "robot.yaml"), str(bad), str(CONFIGS / "base.yaml")]
    assert _check(files, no_files=True) == 2


def test_laser_rate_becomes_the_scan_interval() -> None:
    base = yaml.safe_load((CONFIGS / "robot.yaml").read_text())
    from manetd.yamlconf import build

    def interval(rate: float) -> int:
        d = yaml.safe_load(yaml.safe_dump(base))
        d["hardware"]["laser"]["rate_hz"] = rate
        return build(DaemonConfig, d, "x").hardware.laser.scan_interval

    assert [interval(r) for r in (10.0, 5.0, 2.5, 1.0, 0.5)] == [0, 1, 3, 9, 9]


@pytest.mark.parametrize("name", EXAMPLES)
def test_every_example_builds_its_brain_and_steps(name: str) -> None:
    import math

    from manetd.daemon.wiring import brain as make_brain
    from manetd.geometry import Pose
    from manetd.mission.brain import BrainInputs
    from manetd.mission.routeview import RouteView

    cfg = load_config(CONFIGS / name)
    brain = make_brain(cfg)
    ip = cfg.initial_pose
    out = brain.step(0.0, BrainInputs(Pose(ip.x_m, ip.y_m, ip.theta_rad), RouteView()))
    assert math.isfinite(out.vx_mps) and math.isfinite(out.vy_mps)
    assert math.hypot(out.vx_mps, out.vy_mps) <= cfg.brain.v_max_mps + 1e-9
    # the first step beacons to every neighbour (dest None)
    assert any(o.dest is None for o in out.outbox)
