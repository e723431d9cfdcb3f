"""The one fixed-rate schedule (manetd.fixedrate): deadlines on a grid from the
origin, and each loop's policy when it falls behind."""

from __future__ import annotations

import math

import pytest

from manetd.fixedrate import FixedRate


def test_deadlines_come_from_the_origin_not_from_summing_periods() -> None:
    rate = FixedRate(0.1, 5.0)
    for _ in range(10_000):
        rate.next_after()
    assert rate.deadline() == 5.0 + 10_000 * 0.1  # the same float, not 10k rounded sums
    total = 5.0
    for _ in range(10_000):
        total += 0.1
    assert total != rate.deadline()  # (what summing gives: the drift this avoids)


def test_nanoseconds_stay_exact_integers() -> None:
    rate = FixedRate(10_000_000, 1_000)
    assert rate.deadline(6000) == 1_000 + 6000 * 10_000_000
    assert isinstance(rate.deadline(6000), int)
    rate.reanchor(5_000_000_000, index=4)
    assert (rate.index, rate.deadline(), rate.deadline(5)) == (4, 5_000_000_000, 5_010_000_000)


def test_skip_late_jumps_to_the_latest_deadline_passed_and_keeps_the_grid() -> None:
    rate = FixedRate(0.1, 0.0)
    rate.next_after()  # next due 0.1
    assert rate.skip_late(0.05) == 0 and rate.deadline() == pytest.approx(0.1)
    assert rate.skip_late(0.13) == 0  # past the next one only: it runs late, nothing skipped
    assert rate.skip_late(0.55) == 4 and rate.deadline() == pytest.approx(0.5)
    assert rate.next_after() == pytest.approx(0.6)  # still on the grid of the origin


def test_fired_keeps_the_grid_while_on_time() -> None:
    rate = FixedRate(0.1, -math.inf)
    assert rate.deadline() == -math.inf  # not anchored: due at once
    first = rate.fired(3.0, 1e-9)
    assert first == pytest.approx(3.1)
    # events a little late (under a period) keep the deadlines of the first anchor
    nxt = [rate.fired(3.1 + k * 0.1 + 0.04, 1e-9) for k in range(5)]
    assert nxt == pytest.approx([3.2, 3.3, 3.4, 3.5, 3.6])


def test_fired_moves_the_schedule_after_a_gap_instead_of_bursting() -> None:
    rate = FixedRate(0.1, 0.0)
    assert rate.fired(0.0, 1e-9) == pytest.approx(0.1)
    # nothing ran for 2 s: the next event is one period after the late one, not 0.2
    assert rate.fired(2.0, 1e-9) == pytest.approx(2.1)
    assert rate.fired(2.1, 1e-9) == pytest.approx(2.2)


def test_fired_moves_the_schedule_when_the_clock_went_back() -> None:
    rate = FixedRate(0.1, 0.0)
    rate.fired(10.0, 1e-9)  # anchored at 10.1
    # the caller's clock restarted near 0: waiting for 10.2 would stall for 10 s
    assert rate.fired(0.5, 1e-9) == pytest.approx(0.6)


def test_fired_tolerates_float_drift_of_the_caller_within_the_slack() -> None:
    rate = FixedRate(0.1, 0.0)
    rate.fired(0.0, 1e-9)
    rate.fired(0.1, 1e-9)  # next due 0.2
    # the event due at 0.2 ran at the caller's "0.3", a hair past the deadline after it:
    # that one is still kept (due at once), the grid does not move
    assert rate.fired(0.3 + 1e-12, 1e-9) == 0.0 + 3 * 0.1
    # a microsecond past it is past: the schedule moves to a period after the event
    assert rate.fired(0.4 + 1e-6, 1e-9) == pytest.approx(0.5 + 1e-6, abs=1e-12)


@pytest.mark.parametrize("bad", [0.0, -1.0, 0])
def test_a_period_that_is_not_positive_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="period"):
        FixedRate(bad, 0.0)
