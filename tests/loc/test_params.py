"""LocParams from YAML data through manetd.yamlconf."""

from __future__ import annotations

import math

import pytest

from manetd.loc.params import LocParams
from manetd.yamlconf import ConfigError, build


def test_defaults_are_the_documented_model() -> None:
    p = build(LocParams, None, "robot.yaml", "loc")
    assert p.odometry.sigma_dist_1m_m == 0.02
    assert p.odometry.sigma_heading_1m_rad == pytest.approx(math.radians(1.0))
    assert p.laser.min_range_m == 0.02 and p.laser.max_range_m == 5.6


def test_nested_values_are_read() -> None:
    p = build(LocParams, {"odometry": {"wheel_frac": 0.02}, "matching": {"gate_chi2": 13.8},
                          "laser": {"mount_x_m": 0.03}}, "robot.yaml", "loc")
    assert p.odometry.wheel_frac == 0.02
    assert p.matching.gate_chi2 == 13.8
    assert p.laser.mount_x_m == 0.03


@pytest.mark.parametrize("data, key", [
    ({"odometry": {"sigma_dist_1m_m": -0.1}}, "loc.odometry.sigma_dist_1m_m"),
    ({"lines": {"min_points": 2}}, "loc.lines.min_points"),
    ({"matching": {"gate": 3}}, "loc.matching.gate"),
    ({"laser": {"min_range_m": 6.0}}, "loc.laser.max_range_m"),
    ({"health": {"max_unmatched_frac": 1.5}}, "loc.health.max_unmatched_frac"),
])
def test_bad_values_name_the_key(data: object, key: str) -> None:
    with pytest.raises(ConfigError) as exc:
        build(LocParams, data, "robot.yaml", "loc")
    assert exc.value.key == key
    assert "robot.yaml" in str(exc.value)
