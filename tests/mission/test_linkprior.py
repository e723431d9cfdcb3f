"""The known map as a link prior (manetd.mission.linkprior): walls lengthen a link
by the log-distance model, relays stand where they see both ends, and a node heads
round a corner rather than into it."""

from __future__ import annotations

import math

import pytest

from manetd.mission.linkprior import LinkPrior

# an L-shaped corridor 4 m wide: along +x to x = 20, then up +y (inner corner (18, 2))
L_WALLS = [(0.0, -2.0, 22.0, -2.0), (0.0, 2.0, 18.0, 2.0), (18.0, 2.0, 18.0, 30.0),
           (22.0, -2.0, 22.0, 30.0)]
PRIOR = LinkPrior(L_WALLS, wall_loss_db=6.0, path_loss_exponent=3.0, corner_offset_m=1.0)


def test_effective_distance_is_the_distance_in_line_of_sight() -> None:
    assert PRIOR.effective_distance((2.0, 0.0), (15.0, 0.0)) == pytest.approx(13.0)


def test_each_wall_crossed_costs_its_loss_under_the_path_loss_exponent() -> None:
    a, b = (10.0, 0.0), (10.0, 5.0)  # through the corridor's side wall (y = 2)
    assert PRIOR.walls_crossed(*a, *b) == 1
    d = 5.0
    # round the corner's solid block: in through one wall, out through the other
    assert PRIOR.walls_crossed(16.0, 0.0, 20.0, 6.0) == 2
    assert PRIOR.effective_distance(a, b) == pytest.approx(d * 10 ** (6.0 / 30.0), rel=1e-3)
    # 6 dB more path loss is what the extra distance costs in free space
    assert 30.0 * math.log10(PRIOR.effective_distance(a, b) / d) == pytest.approx(6.0, rel=1e-3)


def test_a_disk_radio_prior_ignores_walls() -> None:
    disk = LinkPrior(L_WALLS, wall_loss_db=0.0)
    assert disk.effective_distance((10.0, 0.0), (20.0, 10.0)) == pytest.approx(math.hypot(10, 10))
    assert disk.relay_point((10.0, 0.0), (20.0, 10.0)) == (15.0, 5.0)


def test_a_line_through_a_corner_vertex_crosses_at_most_one_wall() -> None:
    # (18, 2) is where two walls meet; a line through it exactly crosses neither
    assert PRIOR.walls_crossed(14.0, 0.0, 22.0, 4.0) <= 1


def test_the_relay_of_a_link_in_line_of_sight_stands_at_its_midpoint() -> None:
    assert PRIOR.relay_point((2.0, 0.0), (16.0, 0.0)) == (9.0, 0.0)


def test_the_relay_of_a_link_round_the_corner_stands_where_it_sees_both_ends() -> None:
    a, b = (8.0, 0.0), (20.0, 14.0)
    mid = (14.0, 7.0)  # behind the inner wall: outside the corridor
    assert not PRIOR.sees(mid, a) or not PRIOR.sees(mid, b)
    p = PRIOR.relay_point(a, b)
    assert PRIOR.sees(p, a) and PRIOR.sees(p, b)
    assert (-2.0 < p[1] < 2.0 + 4.0 and 18.0 < p[0] < 22.0) or 0 < p[1] < 2.0  # in the bend
    assert math.hypot(p[0] - 18.0, p[1] - 2.0) == pytest.approx(1.0, abs=1e-6)  # 1 m off the vertex


def test_a_node_heads_round_the_corner_not_into_the_wall() -> None:
    here, goal = (8.0, 0.0), (20.0, 14.0)
    step = PRIOR.via(here, goal)
    assert step != goal and PRIOR.sees(here, step) and PRIOR.sees(step, goal)
    assert PRIOR.via((19.0, 5.0), goal) == goal  # in sight: straight there


def test_bad_prior_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="path_loss_exponent"):
        LinkPrior(L_WALLS, path_loss_exponent=0.0)
