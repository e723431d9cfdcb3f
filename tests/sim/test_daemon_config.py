"""A scenario's ``routing.daemon_config``: the routing model takes its timers, metric
and fisheye from the olsrd configuration it stands for (what the testbed runs, and
the robots); a file that cannot be used, or a timer given twice, is a ConfigError
naming the key. The simulator's route switch time after a cut follows the file."""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

import pytest

from manetd.sim.olsrconf import OlsrConfError, model_fields
from manetd.sim.routing_timers import SPF_BACKOFF_S, RoutingTimers
from manetd.sim.scenario import load_scenario
from manetd.sim.switchtime import model_switch_times
from manetd.yamlconf import ConfigError

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = (ROOT / "configs" / "olsrd.conf").read_text()


def test_model_fields_are_the_files() -> None:
    assert model_fields(SHIPPED) == {"hello_interval_s": 1.0, "neighbour_hold_s": 6.0, "tc_interval_s": 2.0,
                                     "topology_hold_s": 60.0, "metric": "etx", "lq_fisheye": False,
                                     "hellos_to_detect": 1}
    fast = SHIPPED.replace("HelloValidityTime   6.0", "HelloValidityTime   3.0").replace(
        "LinkQualityLevel    2", "LinkQualityLevel    0")
    assert model_fields(fast)["neighbour_hold_s"] == 3.0 and model_fields(fast)["metric"] == "hop_count"


@pytest.mark.parametrize(("edit", "problem"), [
    (lambda t: t.replace("LinkQualityLevel    2", "LinkQualityLevel    1"), "LinkQualityLevel 1"),
    (lambda t: t.replace('"etx_ff"', '"etx_fpm"'), "etx_ff"),
    (lambda t: t.replace("TcInterval          2.0", "TcInterval          soon"), "TcInterval 'soon'"),
    (lambda t: t.replace("TcInterval          2.0", "TcInterval          -1"), "TcInterval -1"),
    (lambda t: t + "UseHysteresis yes\n", "UseHysteresis"),
    (lambda t: t + "HelloInterval 2.0\n", "one HelloInterval line, found 2"),
])
def test_what_the_model_cannot_follow_is_an_error_naming_the_key(edit, problem: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(OlsrConfError, match=problem):
        model_fields(edit(SHIPPED))


def _with_conf(write_scenario, corridor_data: dict[str, Any], tmp_path: Path, conf: str | None,  # type: ignore[no-untyped-def]
               **routing: Any) -> Path:
    if conf is not None:
        (tmp_path / "olsrd.conf").write_text(conf)
    corridor_data["routing"] = {"daemon": "olsrd", "daemon_config": "olsrd.conf", **routing}
    return write_scenario(corridor_data)


def test_a_scenario_takes_the_timers_of_its_daemon_config(write_scenario, corridor_data,  # type: ignore[no-untyped-def]
                                                          tmp_path: Path) -> None:
    conf = SHIPPED.replace("HelloValidityTime   6.0", "HelloValidityTime   4.5")
    path = _with_conf(write_scenario, corridor_data, tmp_path, conf, hello_jitter_s=0.05)
    scn = load_scenario(path).scenario
    assert scn.routing == RoutingTimers(hello_interval_s=1.0, hello_jitter_s=0.05, neighbour_hold_s=4.5,
                                        metric="etx", daemon_config=str((tmp_path / "olsrd.conf").resolve()))


@pytest.mark.parametrize(("conf", "routing", "key", "problem"), [
    (None, {}, "routing.daemon_config", "No such file"),
    (SHIPPED.replace("LinkQualityLevel    2", "LinkQualityLevel    1"), {}, "routing.daemon_config",
     "LinkQualityLevel 1"),
    (SHIPPED, {"neighbour_hold_s": 3.0}, "routing.neighbour_hold_s", "olsrd.conf's"),
    (SHIPPED, {"metric": "hop_count"}, "routing.metric", "olsrd.conf's"),
    (SHIPPED, {"daemon": "babeld"}, "routing.daemon_config", "routing.daemon is babeld"),
    (SHIPPED.replace("HelloValidityTime   6.0", "HelloValidityTime   0.5"), {}, "routing.daemon_config",
     "neighbour_hold_s"),
])
def test_a_daemon_config_that_cannot_be_used_is_refused_naming_the_key(  # type: ignore[no-untyped-def]
        write_scenario, corridor_data, tmp_path: Path, conf: str | None, routing: dict[str, Any], key: str,
        problem: str) -> None:
    path = _with_conf(write_scenario, corridor_data, tmp_path, conf, **routing)
    with pytest.raises(ConfigError, match=problem) as err:
        load_scenario(path)
    assert err.value.key == key


def test_the_models_switch_time_after_a_cut_follows_the_hold_time() -> None:
    """Three nodes, the direct link cut 10 times: the model hands over to the relay
    once the neighbour hold has run out (it cannot know sooner with hop counts); with
    the file's etx, up to olsrd's SPF backoff and a hello later."""
    fast = RoutingTimers(hello_interval_s=0.2, hello_jitter_s=0.02, neighbour_hold_s=0.6, tc_interval_s=0.4,
                         topology_hold_s=1.2)
    times = model_switch_times(fast, 10)
    assert len(times) == 10 and all(0.6 - 0.25 <= t <= 0.6 + 0.05 for t in times), times
    shipped = model_switch_times(RoutingTimers(**model_fields(SHIPPED)), 10)
    assert 3.0 < statistics.median(shipped) < 6.0 + SPF_BACKOFF_S + 1.0, shipped
