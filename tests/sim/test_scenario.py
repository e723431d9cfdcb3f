"""Scenario validation: every bad scenario names the file, the key and the problem;
the command exits with status 2 and writes nothing."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from manetd.cli import main
from manetd.sim.scenario import load_scenario
from manetd.yamlconf import ConfigError

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


@pytest.mark.parametrize("name", ["corridor", "corridor_baseline", "corridor_walls", "corridor_ekf",
                                  "agent_alone", "swarm50"])
def test_shipped_scenarios_load(name: str) -> None:
    loaded = load_scenario(SCENARIOS / f"{name}.yaml")
    scn = loaded.scenario
    assert scn.name == name
    assert loaded.brain_params.r_max_m == scn.radio.r_max_m
    assert loaded.brain_params.v_max_mps == scn.speed_mps


def test_corridor_is_the_papers_setup() -> None:
    loaded = load_scenario(SCENARIOS / "corridor.yaml")
    scn = loaded.scenario
    assert scn.base.position == (1.3, -1.5)
    assert len(scn.robots) == 4
    assert 20.0 <= scn.radio.r_max_m <= 25.0
    assert scn.speed_mps == 0.2
    last = scn.agent.waypoints[-1]
    d = ((last[0] - 1.3) ** 2 + (last[1] + 1.5) ** 2) ** 0.5
    assert 95.0 <= d <= 105.0
    # Robots stay inside the corridor, so the chain bends round the inner corner of the
    # turn: reachable only with every robot (4 links of r_max are too short, 5 are enough)
    inner = (49.464, 0.5)
    assert inner in {(w[0], w[1]) for w in loaded.world_map.walls.tolist()}
    bent = (((inner[0] - 1.3) ** 2 + (inner[1] + 1.5) ** 2) ** 0.5
            + ((last[0] - inner[0]) ** 2 + (last[1] - inner[1]) ** 2) ** 0.5)
    assert 4 * scn.radio.r_max_m < bent < 5 * scn.radio.r_max_m
    route = scn.agent.finish_points()  # a testbed run of it ends back at the start
    assert route[-1] == scn.agent.start[:2] and route[len(scn.agent.waypoints) - 1] == last
    base = load_scenario(SCENARIOS / "corridor_baseline.yaml").scenario
    assert not base.support_robots_move and scn.support_robots_move


def bad(write_scenario: Any, data: dict[str, Any]) -> ConfigError:
    path = write_scenario(data)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert exc.value.source == str(path)
    return exc.value


def test_unknown_key(write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    corridor_data["radio"]["r_maxx_m"] = 3
    e = bad(write_scenario, corridor_data)
    assert e.key == "radio.r_maxx_m" and "unknown key" in e.problem
    assert "r_max_m" in e.fix


def test_a_removed_key_is_refused_with_what_to_write_instead(
        write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    corridor_data["agent"]["return_to_start"] = False
    e = bad(write_scenario, corridor_data)
    assert e.key == "agent.return_to_start" and "removed" in e.problem
    assert "finish_at: goal" in e.fix and "always comes back" in e.fix


def test_finish_at_goal_ends_a_testbed_route_at_the_last_waypoint(
        write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    corridor_data["agent"]["finish_at"] = "goal"
    scn = load_scenario(write_scenario(corridor_data)).scenario
    assert scn.agent.finish_points() == scn.agent.waypoints


def test_missing_field(write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    del corridor_data["agent"]["waypoints"]
    e = bad(write_scenario, corridor_data)
    assert e.key == "agent.waypoints" and "missing" in e.problem


def test_start_pose_inside_a_wall(write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    corridor_data["robots"][2]["start"] = [20.0, 0.48, 0.0]  # 2 cm from the wall at y = 0.5
    e = bad(write_scenario, corridor_data)
    assert e.key == "robots[2].start" and "inside a wall" in e.problem


def test_start_pose_outside_the_map(write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    corridor_data["agent"]["start"] = [-30.0, 0.0, 0.0]
    e = bad(write_scenario, corridor_data)
    assert e.key == "agent.start" and "outside the map" in e.problem


def test_waypoint_outside_the_map(write_scenario: Any, corridor_data: dict[str, Any]) -> None:
    corridor_data["agent"]["waypoints"][1] = [250.0, -1.5]
    e = bad(write_scenario, corridor_data)
    assert e.key == "agent.waypoints[1]" and "outside the map" in e.problem


@pytest.mark.parametrize("r_max", [0, -5.0])
def test_r_max_not_positive(write_scenario: Any, corridor_data: dict[str, Any], r_max: float) -> None:
    corridor_data["radio"]["r_max_m"] = r_max
    e = bad(write_scenario, corridor_data)
    assert e.key == "radio.r_max_m" and "must be > 0" in e.problem


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d["robots"][1].update(id="r1"), "robots[1].id"),
    (lambda d: d["routing"].update(neighbour_hold_s=0.5), "routing.neighbour_hold_s"),
    (lambda d: d["radio"].update(model="ray_tracing"), "radio.model"),
    (lambda d: d["brain"].update(help_fraction=1.5) if "brain" in d else d.update(
        brain={"help_fraction": 1.5}), "brain.help_fraction"),
    (lambda d: d.update(map="nowhere.yaml"), "map"),
    (lambda d: d["robots"][0].update(start=[2.4, -0.6]), "robots[0].start"),
    (lambda d: d["robots"][0].update(start=[4.75, -1.5, 0.0]), "robots[0].start"),  # on the agent
    # obstacles only nearer than the wall avoidance's threshold: walls it must act on unseen
    (lambda d: d["laser"].update(obstacle_range_m=0.45), "laser.obstacle_range_m"),
    (lambda d: d["laser"].update(obstacle_range_m=6.0), "laser.obstacle_range_m"),  # past the URG
])
def test_other_mistakes_name_their_key(write_scenario: Any, corridor_data: dict[str, Any], mutate: Any,
                                       key: str) -> None:
    data = copy.deepcopy(corridor_data)
    mutate(data)
    assert bad(write_scenario, data).key == key


def test_cli_bad_scenario_exits_2_and_writes_nothing(
        tmp_path: Path, write_scenario: Any, corridor_data: dict[str, Any],
        capsys: pytest.CaptureFixture[str]) -> None:
    corridor_data["radio"]["r_max_m"] = 0
    path = write_scenario(corridor_data)
    out = tmp_path / "report"
    assert main(["sim", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "radio.r_max_m" in err
    assert not out.exists()
    assert {p.name for p in tmp_path.iterdir()} == {path.name, "corridor.yaml"}


def test_cli_writes_a_complete_report(tmp_path: Path, write_scenario: Any,
                                      corridor_data: dict[str, Any],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    corridor_data["duration_s"] = 8.0
    path = write_scenario(corridor_data)
    out = tmp_path / "report"
    out.mkdir()
    (out / "stale.txt").write_text("old report")
    assert main(["sim", str(path), "--out", str(out), "--seed", "4", "--quiet"]) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"metrics.json", "trace.npz", "telemetry.npz", "trajectories.png",
                     "packet_loss.png", "distance_hops.png", "roles.png"}
    m = json.loads((out / "metrics.json").read_text())
    for k in ("max_agent_distance_m", "packets_sent", "packets_lost", "loss_ratio", "longest_outage_s",
              "connected_fraction", "collisions", "min_clearance_m", "help_requests", "sim_time_s",
              "wall_time_s", "realtime_factor", "seed", "scenario"):
        assert k in m
    assert m["seed"] == 4 and m["sim_time_s"] == pytest.approx(8.0) and m["packets_sent"] == 80
    assert "realtime factor" in capsys.readouterr().out
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".report")]


@pytest.mark.parametrize("extra", [["--duration", "-1"], ["--seed", "-3"]])
def test_cli_bad_options_exit_2(tmp_path: Path, extra: list[str],
                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "report"
    assert main(["sim", str(SCENARIOS / "agent_alone.yaml"), "--out", str(out), *extra]) == 2
    assert extra[0] in capsys.readouterr().err
    assert not out.exists()


def test_a_failure_while_writing_keeps_the_old_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    import manetd.sim.report as report

    out = tmp_path / "report"
    out.mkdir()
    (out / "metrics.json").write_text("{}")

    def broken(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("disk full")

    monkeypatch.setattr(report, "write_plots", broken)
    with pytest.raises(RuntimeError):
        main(["sim", str(SCENARIOS / "agent_alone.yaml"), "--out", str(out), "--duration", "2",
              "--quiet"])
    assert [p.name for p in out.iterdir()] == ["metrics.json"]
    assert (out / "metrics.json").read_text() == "{}"
    assert [p.name for p in tmp_path.iterdir()] == ["report"]  # no temporary left behind


def test_an_unwritable_report_directory_is_a_clear_error(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    out = blocker / "report"
    assert main(["sim", str(SCENARIOS / "agent_alone.yaml"), "--out", str(out), "--duration", "1",
                 "--quiet", "--no-plots"]) == 1
    assert "cannot write the report" in capsys.readouterr().err
