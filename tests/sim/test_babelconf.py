"""The routing model standing for babeld: timers from a babeld configuration (the
shipped configs/babeld.conf), its route switch after a cut after babeld's third missed
hello, and configurations it cannot read refused naming the key."""

from __future__ import annotations

import statistics
from pathlib import Path

import pytest

from manetd.sim.babelconf import HELLO_SLACK, MISSES_TO_SWITCH, BabelConfError, model_fields
from manetd.sim.routing_timers import RoutingTimers
from manetd.sim.switchtime import model_switch_times

SHIPPED = (Path(__file__).resolve().parents[2] / "configs" / "babeld.conf").read_text()


def test_the_shipped_files_timers() -> None:
    f = model_fields(SHIPPED)
    assert f["hello_interval_s"] == 1.0 and f["tc_interval_s"] == 4.0  # hello-interval 1 update-interval 4
    assert f["neighbour_hold_s"] == pytest.approx(5.75)
    assert f["topology_hold_s"] == 24.0 and f["metric"] == "hop_count" and f["daemon"] == "babeld"
    RoutingTimers(**f).validate()


def test_a_cut_link_is_left_after_babelds_third_missed_hello() -> None:
    """Each cut 40 s after the direct route is back (babeld's 16-hello register full
    again): the switch comes at the hold after the last hello, which the cut follows by
    up to one interval, and never before the third miss could be counted."""
    timers = RoutingTimers(**model_fields(SHIPPED))
    times = model_switch_times(timers, 10, rest_s=40.0)
    third_miss = (MISSES_TO_SWITCH + HELLO_SLACK) * timers.hello_interval_s
    assert min(times) > third_miss, times
    hold = timers.neighbour_hold_s
    assert hold - timers.hello_interval_s - 0.15 <= min(times) and max(times) <= hold + 0.05, times
    assert abs(statistics.median(times) - (hold - 0.5 * timers.hello_interval_s)) < 0.3, times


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
