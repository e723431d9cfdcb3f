"""BrainParams from YAML data: defaults, ranges and cross-field checks name the key."""

from __future__ import annotations

import pytest

from manetd.mission.brain import Brain
from manetd.mission.params import BrainParams
from manetd.yamlconf import ConfigError, build


def test_builds_from_yaml_data_with_overrides() -> None:
    p = build(BrainParams, {"r_max_m": 15, "off_path_policy": "base_first_node"}, "robot.yaml", "mission")
    assert p.r_max_m == 15.0 and p.off_path_policy == "base_first_node"
    assert p.v_max_mps == BrainParams().v_max_mps


@pytest.mark.parametrize(("data", "key", "words"), [
    ({"r_max_m": 0}, "mission.r_max_m", "must be > 0"),
    ({"help_fraction": 1.5}, "mission.help_fraction", "must be < 1"),
    ({"off_path_policy": "nearest"}, "mission.off_path_policy", "not one of"),
    ({"beacon_period": 0.1}, "mission.beacon_period", "unknown key"),
    ({"help_release_fraction": 0.8}, "mission.help_release_fraction", "below help_fraction"),
    ({"robot_d_safe_m": 2.0}, "mission.robot_d_safe_m", "below robot_threshold_m"),
    ({"stretch_fraction": 0.8}, "mission.stretch_fraction", "at least hold_fraction"),
    ({"agent_sight_offset_m": -1}, "mission.agent_sight_offset_m", ">= 0"),
    ({"relay_ready_grace_s": float("nan")}, "mission.relay_ready_grace_s", ""),
])
def test_bad_values_name_file_and_key(data: dict[str, object], key: str, words: str) -> None:
    with pytest.raises(ConfigError) as err:
        build(BrainParams, data, "robot.yaml", "mission")
    assert err.value.key == key and err.value.source == "robot.yaml"
    assert words in str(err.value)


def test_brain_rejects_inconsistent_construction() -> None:
    with pytest.raises(ConfigError):
        Brain("r1", "robot", "base", "agent", BrainParams(help_release_fraction=0.9))
    with pytest.raises(ValueError, match="node_id must be 'agent'"):
        Brain("a1", "agent", "base", "agent", BrainParams())
    with pytest.raises(ValueError, match="waypoint 1"):
        Brain("agent", "agent", "base", "agent", BrainParams(), waypoints=[(0.0, 0.0), (float("nan"), 1.0)])
