"""Health rules on hand-made scan figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manetd.loc.health import HealthMonitor, ScanFigures
from manetd.loc.params import HealthLimits

SMALL = np.diag([0.01 ** 2, 0.01 ** 2, math.radians(1.0) ** 2])


def good(nis: float = 2.0) -> ScanFigures:
    """Four matched lines, two of them long, lateral and across information matched."""
    return ScanFigures(lines=4, matched=4, nis_sum=4 * nis,
                       info_all=(5000.0, 0.0, 20000.0), info_matched=(5000.0, 0.0, 20000.0),
                       long_length_m=4.0, long_matched_length_m=4.0)


def test_before_any_scan_it_says_odometry_only() -> None:
    h = HealthMonitor(HealthLimits()).health(SMALL)
    assert not h.healthy and h.mode == "odometry" and "no laser scan" in h.reason


def test_good_scans_are_healthy() -> None:
    mon = HealthMonitor(HealthLimits())
    for _ in range(5):
        mon.record(good(), invalid_returns=3)
    h = mon.health(SMALL)
    assert h.healthy and h.reason == "ok" and h.mode == "map"
    assert h.matched_lines == 4.0 and h.mean_nis == 2.0 and h.invalid_returns == 15


def test_window_rule_needs_confirm_scans_in_a_row() -> None:
    lim = HealthLimits(confirm_scans=3, window_scans=1)
    mon = HealthMonitor(lim)
    mon.record(good(), 0)
    for i in range(3):
        mon.record(good(nis=20.0), 0)
        assert mon.health(SMALL).healthy == (i < 2)
    assert "mean NIS" in mon.health(SMALL).reason
    mon.record(good(), 0)
    assert mon.health(SMALL).healthy


def test_unmatched_across_lines_flag_the_weak_direction() -> None:
    lim = HealthLimits(confirm_scans=1)
    mon = HealthMonitor(lim)
    # side walls matched (y information), strong lines across (x) all unmatched
    f = ScanFigures(lines=4, matched=2, nis_sum=2.0,
                    info_all=(8000.0, 0.0, 20000.0), info_matched=(0.0, 0.0, 20000.0))
    mon.record(f, 0)
    h = mon.health(SMALL)
    assert not h.healthy and "weakest direction" in h.reason
    assert h.weak_unmatched_frac == 1.0
    # the same with only a weak line across: not enough to judge
    mon2 = HealthMonitor(lim)
    mon2.record(ScanFigures(4, 2, 2.0, (100.0, 0.0, 20000.0), (0.0, 0.0, 20000.0)), 0)
    assert mon2.health(SMALL).healthy


def test_unmatched_long_lines_and_uncertainty() -> None:
    mon = HealthMonitor(HealthLimits(confirm_scans=1))
    mon.record(ScanFigures(4, 1, 2.0, long_length_m=3.0, long_matched_length_m=0.0), 0)
    assert "long lines' length fits no wall" in mon.health(SMALL).reason
    mon.restart()
    mon.record(good(), 0)
    big = np.diag([0.5 ** 2, 0.01, 0.001])
    h = mon.health(big)
    assert not h.healthy and "position uncertain" in h.reason and h.position_sigma_m == 0.5


def test_unmatched_share_is_by_length() -> None:
    """A short spurious line beside a long matched wall does not flag the estimate;
    the long wall unmatched does (three long lines each time)."""
    lim = HealthLimits(confirm_scans=1)
    spurious = HealthMonitor(lim)
    spurious.record(ScanFigures(3, 2, 2.0, long_length_m=6.0,
                                long_matched_length_m=5.0), 0)
    h = spurious.health(SMALL)
    assert h.healthy and h.unmatched_frac == pytest.approx(1.0 / 6.0)
    wall_off = HealthMonitor(lim)
    wall_off.record(ScanFigures(3, 2, 2.0, long_length_m=6.0,
                                long_matched_length_m=1.0), 0)
    h = wall_off.health(SMALL)
    assert not h.healthy and h.unmatched_frac == pytest.approx(5.0 / 6.0)


def test_no_match_for_long_enough_is_odometry_only() -> None:
    lim = HealthLimits(max_scans_unmatched=4)
    mon = HealthMonitor(lim)
    mon.record(good(), 0)
    for i in range(4):
        mon.record(ScanFigures(3, 0, 0.0), 0)
        assert (mon.health(SMALL).mode == "odometry") == (i == 3)
    assert "no map line matched for 4 scans" in mon.health(SMALL).reason
