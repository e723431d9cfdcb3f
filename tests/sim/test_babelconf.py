"""The routing model standing for babeld: timers from a babeld configuration (the
shipped configs/babeld.conf), and configurations it cannot read refused naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from manetd.sim.babelconf import BabelConfError, model_fields
from manetd.sim.routing_timers import RoutingTimers
from manetd.yamlconf import ConfigError

SHIPPED = (Path(__file__).resolve().parents[2] / "configs" / "babeld.conf").read_text()


def test_the_shipped_files_timers() -> None:
    f = model_fields(SHIPPED)
    assert f["hello_interval_s"] == 1.0 and f["tc_interval_s"] == 4.0  # hello-interval 1 update-interval 4
    assert f["hello_jitter_s"] == 0.25  # babeld's roughly(): +-25 %
    assert f["neighbour_hold_s"] == pytest.approx(16.7)  # the 16-hello register empties
    assert f["topology_hold_s"] == 24.0 and f["metric"] == "babel" and f["daemon"] == "babeld"
    RoutingTimers(**f).validate()


def test_the_default_line_and_babelds_defaults() -> None:
    f = model_fields("default type wireless hello-interval 0.5\n")
    assert f["hello_interval_s"] == 0.5 and f["tc_interval_s"] == 2.0  # updates every 4 hellos
    assert f["topology_hold_s"] == 15.0  # babeld holds a route at least 15 s
    assert model_fields("# nothing\n")["hello_interval_s"] == 4.0  # babeld's wireless default


@pytest.mark.parametrize(("text", "named"), [
    ("interface wlan0 hello-interval soon\n", "hello-interval 'soon' is not a number"),
    ("interface wlan0 hello-interval 0\n", "hello-interval 0 s is out of"),
    ("interface wlan0 update-interval 1e9\n", "update-interval 1e9 s is out of"),
    ("interface wlan0\ninterface wlan1\n", "at most one interface line"),
])
def test_what_the_model_cannot_read_is_refused_naming_the_key(text: str, named: str) -> None:
    with pytest.raises(BabelConfError, match=named):
        model_fields(text)


def test_the_smoothing_half_life_is_the_files_or_left_to_the_scenario() -> None:
    f = model_fields("smoothing-half-life 2\ninterface wlan0 hello-interval 1\n")
    assert f["smoothing_half_life_s"] == 2.0
    assert model_fields("smoothing-half-life 0\n")["smoothing_half_life_s"] == 0.0
    assert "smoothing_half_life_s" not in model_fields(SHIPPED)  # then the radio's rule
    with pytest.raises(BabelConfError, match="smoothing-half-life -1 s is out of"):
        model_fields("smoothing-half-life -1\n")


def test_a_half_life_babeld_cannot_take_is_refused_naming_the_key() -> None:
    with pytest.raises(ConfigError, match="smoothing_half_life_s"):
        RoutingTimers(metric="babel", smoothing_half_life_s=2.5).validate()
