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


def test_a_disk_radio_prior_ignores_walls_for_links_not_for_placement() -> None:
    disk = LinkPrior(L_WALLS, wall_loss_db=0.0)
    a, b = (10.0, 0.0), (20.0, 10.0)
    assert disk.effective_distance(a, b) == pytest.approx(math.hypot(10, 10))
    # the midpoint (15, 5) is behind the inner wall: the relay stands on the bisector,
    # in the corridor, clearance_m off the walls
    p = disk.relay_point(a, b)
    assert p[1] < 2.0 and disk.clear_of_walls(p)
    assert disk.free_point(p, a, b) and math.dist(p, a) == pytest.approx(math.dist(p, b), abs=1e-9)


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
    assert PRIOR.clear_of_walls(p)  # at least clearance_m from every wall
    # on the perpendicular bisector: both links equally long ...
    assert math.dist(p, a) == pytest.approx(math.dist(p, b), abs=1e-9)
    # ... and shorter than from the corner point (1 m off the vertex (18, 2)), where
    # the old rule pinned the relay
    c = min(PRIOR.corner_points, key=lambda q: math.dist(q, (18.0, 2.0)))
    assert math.dist(c, (18.0, 2.0)) == pytest.approx(1.0)
    assert max(math.dist(p, a), math.dist(p, b)) < max(math.dist(c, a), math.dist(c, b)) - 0.5


def test_a_relay_slides_with_its_ends_round_the_corner() -> None:
    # the far end walks 8 m up the second leg: the relay point moves with it, a little at
    # a time, always in sight of both ends (no jump back to a fixed corner point)
    a = (8.0, 0.0)
    last = None
    for k in range(33):
        b = (20.0, 8.0 + 0.25 * k)
        p = PRIOR.relay_point(a, b)
        assert PRIOR.sees(p, a) and PRIOR.sees(p, b)
        assert math.dist(p, a) == pytest.approx(math.dist(p, b), abs=1e-9)
        if last is not None:
            assert math.dist(p, last) < 1.0
        last = p


def test_a_relay_stands_off_the_midpoint_to_see_past_a_corner_with_a_margin() -> None:
    # the midpoint sees both ends, but its line to b grazes the vertex (18, 2) by 0.2 m
    a, b = (6.0, -1.0), (21.0, 2.5)
    mid = (13.5, 0.75)
    assert PRIOR.sees(mid, a) and PRIOR.sees(mid, b)
    assert PRIOR.sight_margin(mid, b) < 0.3
    p = PRIOR.relay_point(a, b)
    assert p != mid
    assert math.dist(p, a) == pytest.approx(math.dist(p, b), abs=1e-9)
    assert min(PRIOR.sight_margin(p, a), PRIOR.sight_margin(p, b)) == pytest.approx(PRIOR.los_margin_m)
    # at a cost of at most 30 % of the link sideways: both links at most 4.4 % longer
    assert math.dist(p, a) <= 1.045 * math.dist(mid, a)
    # a link far from every corner keeps its midpoint
    assert PRIOR.relay_point((2.0, 0.0), (12.0, 0.0)) == (7.0, 0.0)


def test_sight_margin_counts_only_the_corner_a_line_grazes() -> None:
    assert PRIOR.sight_margin((8.0, 0.0), (20.0, 14.0)) == -1.0  # through the walls
    # along the first leg, far from the corner: the full margin
    assert PRIOR.sight_margin((2.0, 0.0), (12.0, 0.0)) == PRIOR.los_margin_m
    # past the outer (concave) corner (22, -2) from inside: it does not occlude
    assert PRIOR.sight_margin((20.0, 10.0), (21.0, -1.0)) == PRIOR.los_margin_m


def test_a_node_heads_round_the_corner_not_into_the_wall() -> None:
    here, goal = (8.0, 0.0), (20.0, 14.0)
    step = PRIOR.via(here, goal)
    assert step != goal and PRIOR.sees(here, step) and PRIOR.sees(step, goal)
    assert PRIOR.via((19.0, 5.0), goal) == goal  # in sight: straight there


def test_bad_prior_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="path_loss_exponent"):
        LinkPrior(L_WALLS, path_loss_exponent=0.0)


def test_keep_sight_steps_to_the_outer_line_of_a_turn_while_one_exists() -> None:
    pred, here = (6.0, 0.0), (19.5, 1.0)
    ahead = (19.54, 2.0)  # 1 m on towards the second leg: the line to pred grazes (18, 2)
    assert PRIOR.sight_margin(ahead, pred) < 0.3
    aside = PRIOR.keep_sight(here, ahead, pred, 0.3, 1.5)
    assert aside is not None and aside[0] > ahead[0]  # towards the outer wall
    assert PRIOR.sight_margin(aside, pred) >= 0.3 and PRIOR.clear_of_walls(aside)
    assert math.dist(aside, ahead) <= 1.5 + 1e-9
    # the nearest such point: a quarter step less aside does not keep the margin
    nearer = (ahead[0] + (aside[0] - ahead[0]) - 0.25, aside[1])
    assert PRIOR.sight_margin(nearer, pred) < 0.3
    # in sight with the margin to spare: straight on; far up the second leg: no point
    assert PRIOR.keep_sight((10.0, 0.0), (11.0, 0.0), pred, 0.3, 1.5) == (11.0, 0.0)
    assert PRIOR.keep_sight((20.0, 3.0), (20.0, 4.0), pred, 0.3, 1.5) is None
