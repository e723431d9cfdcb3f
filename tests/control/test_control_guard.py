"""The guard between the Brain and the wheels (:mod:`manetd.control.guard`)."""

from __future__ import annotations

import math

import pytest

from manetd.control.guard import BlindGuard, guard_velocity, laser_state


def test_a_node_that_sees_drives_the_brains_velocity() -> None:
    assert guard_velocity(0.1, -0.05, True, BlindGuard()) == (0.1, -0.05, False, False)


def test_blind_stop_halts_and_blind_creep_caps_the_point_speed_keeping_its_direction() -> None:
    assert guard_velocity(0.1, 0.1, False, BlindGuard(blind="stop"))[:2] == (0.0, 0.0)
    vx, vy, _, blind = guard_velocity(0.3, 0.4, False, BlindGuard(blind="creep", creep_speed_mps=0.02))
    assert blind and math.hypot(vx, vy) == pytest.approx(0.02) and vy / vx == pytest.approx(4 / 3)
    slow = guard_velocity(0.01, 0.0, False, BlindGuard(blind="creep", creep_speed_mps=0.02))
    assert slow[:2] == (0.01, 0.0)  # slower than the cap: unchanged


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_velocity_becomes_zero_and_says_so(bad: float) -> None:
    for sees in (True, False):
        out = guard_velocity(bad, 0.1, sees, BlindGuard(blind="creep"))
        assert (out.vx_mps, out.vy_mps, out.non_finite) == (0.0, 0.0, True)


def test_laser_state_by_the_age_of_the_latest_scan() -> None:
    assert laser_state(10.0, None, 0.5) == "missing"
    assert laser_state(10.0, 9.5, 0.5) == "fresh"
    assert laser_state(10.0, 9.49, 0.5) == "stale"
