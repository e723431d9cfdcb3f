"""Radio models: range, walls, symmetry, unicast retries."""

from __future__ import annotations

import numpy as np
import pytest

from manetd.sim.radio import DiskRadio, LogDistanceRadio, links, pair_delivery, unicast_delivery


def test_disk_links_exactly_within_r_max() -> None:
    xy = np.array([[0.0, 0.0], [24.9, 0.0], [25.1, 0.0], [0.0, -10.0]])
    q = DiskRadio(25.0).quality(xy)
    assert q[0, 1] == 1.0 and q[1, 0] == 1.0
    assert q[0, 2] == 0.0 and q[2, 0] == 0.0
    assert q[1, 2] == 1.0  # 0.2 m apart
    assert np.all(np.diag(q) == 0.0)
    assert np.array_equal(q, q.T)


def test_disk_ignores_walls_and_applies_uniform_loss() -> None:
    xy = np.array([[0.0, 0.0], [10.0, 0.0]])
    q = DiskRadio(25.0, loss_probability=0.2).quality(xy)
    assert q[0, 1] == pytest.approx(0.8)


def test_log_distance_r_max_is_where_the_link_is_lost() -> None:
    walls = np.zeros((0, 4))
    radio = LogDistanceRadio(25.0, walls, fade_db=0.3, min_quality=0.05)
    d = np.array([5.0, 20.0, 24.0, 25.0, 26.0])
    xy = np.column_stack([np.concatenate([[0.0], d]), np.zeros(d.size + 1)])
    q = radio.quality(xy)[0, 1:]
    assert q[0] > 0.999
    assert np.all(np.diff(q) < 0)  # fades with distance
    assert q[3] == pytest.approx(0.05)
    lk = links(radio.quality(xy), radio.min_quality)
    assert lk[0, 1:4].all() and not lk[0, 5]


def test_a_wall_between_two_radios_cuts_the_range() -> None:
    wall = np.array([[10.0, -5.0, 10.0, 5.0]])
    radio = LogDistanceRadio(25.0, wall, wall_loss_db=6.0)
    free = LogDistanceRadio(25.0, np.zeros((0, 4)), wall_loss_db=6.0)
    xy = np.array([[0.0, 0.0], [20.0, 0.0], [0.0, 20.0]])  # 0-1 crosses the wall, 0-2 not
    q, qf = radio.quality(xy), free.quality(xy)
    assert qf[0, 1] > 0.9
    assert q[0, 1] < radio.min_quality  # 6 dB less: range ~ 25 * 10**(-6/30) = 15.8 m
    assert q[0, 2] == pytest.approx(qf[0, 2])
    assert np.array_equal(q, q.T)
    # one wall shrinks the range by 10**(-wall_loss / (10 n))
    short = np.array([[0.0, 0.0], [15.0, 0.0]])
    assert links(radio.quality(short), radio.min_quality)[0, 1]


def test_unicast_retries_raise_delivery() -> None:
    assert unicast_delivery(0.5, 0) == pytest.approx(0.5)
    assert unicast_delivery(0.5, 3) == pytest.approx(1 - 0.5**4)


def test_pair_delivery_lists_only_pairs_in_range() -> None:
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [40.0, 0.0]])
    q = DiskRadio(25.0).quality(xy)
    pairs = pair_delivery(["a", "b", "c"], q, 0.05)
    assert pairs == {("a", "b"): 1.0, ("b", "a"): 1.0}


def test_the_corridor_turn_hides_the_base() -> None:
    """Shipped map: 21 m apart along the corridor a link is good; 21 m apart across
    the turn's inner wall it is lost with the wall model (the disk keeps it)."""
    from pathlib import Path

    from manetd.worldmap import load_map

    wmap = load_map(Path(__file__).resolve().parents[2] / "configs/maps/corridor.yaml")
    radio = LogDistanceRadio(25.0, wmap.walls)
    a = (19.0, -1.5)
    along = (40.0, -1.5)  # 21 m further down the straight part
    past_turn = (60.39, 4.5)  # 12 m into the turned part, 21.25 m from `along`
    at_corner = (49.0, 0.0)  # a relay at the turn sees both
    xy = np.array([a, along, past_turn, at_corner])
    q = radio.quality(xy)
    assert q[0, 1] > 0.99
    assert q[1, 2] < radio.min_quality  # across the inner wall: out
    assert q[1, 3] > 0.99 and q[3, 2] > 0.99  # round the corner through the relay
    assert DiskRadio(25.0).quality(xy)[1, 2] == 1.0  # the disk ignores the wall


def _walls_crossed_oracle(a: np.ndarray, b: np.ndarray, walls: np.ndarray) -> int:
    """The walls the link a-b crosses, one :func:`manetd.geometry.crosses` a wall."""
    from manetd.geometry import crosses
    return sum(crosses(a[0], a[1], b[0] - a[0], b[1] - a[1], x1, y1, x2 - x1, y2 - y1)
               for x1, y1, x2, y2 in walls.tolist())


def test_margin_kernel_counts_every_wall_between_every_pair(monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled margin kernel (and its plain Python form, what runs without numba)
    charges every pair the walls between them, as the wall test counts them one by one."""
    from manetd.sim import radio_kernel
    from manetd.sim.jit import plain
    from manetd.sim.radio import path_margin_db

    rng = np.random.default_rng(11)
    xy = rng.uniform(0.0, 40.0, (9, 2))
    walls = rng.uniform(0.0, 40.0, (14, 4))
    n = xy.shape[0]
    oracle = np.full((n, n), np.inf)
    crossed = 0
    for i in range(n):
        for j in range(n):
            if i != j:
                k = _walls_crossed_oracle(xy[i], xy[j], walls)
                crossed = max(crossed, k)
                oracle[i, j] = 30.0 * np.log10(25.0 / np.hypot(*(xy[i] - xy[j]))) - 6.0 * k
    assert crossed >= 2  # walls do get in the way
    got = path_margin_db(xy, 25.0, 3.0, walls, 6.0)
    assert np.allclose(got, oracle, rtol=0.0, atol=1e-9)
    for name in ("pair_margins", "walls_crossed", "_crosses"):
        monkeypatch.setattr(radio_kernel, name, plain(getattr(radio_kernel, name)))
    out = np.empty((n, n))
    radio_kernel.pair_margins(xy, 25.0, 3.0, walls, 6.0, out)
    assert np.allclose(out, oracle, rtol=0.0, atol=1e-9)


def test_the_radio_and_the_link_prior_count_a_wall_end_alike() -> None:
    """One wall test for the simulator's radio and the Brain's link prior: a link
    through the vertex of an L of two walls crosses neither there, one that ends on a
    wall does not cross it, one through a wall's middle does."""
    from manetd.mission.linkprior import LinkPrior
    from manetd.sim.radio_kernel import walls_crossed

    walls = np.array([[0.0, 0.0, 10.0, 0.0], [0.0, 0.0, 0.0, 10.0]])  # an L, vertex (0, 0)
    prior = LinkPrior([tuple(w) for w in walls.tolist()], wall_loss_db=6.0)
    cases = {  # (a, b) -> walls crossed
        ((-2.0, 2.0), (2.0, -2.0)): 0,  # through the vertex
        ((-3.0, -1.0), (3.0, 1.0)): 0,  # through the vertex, from outside the L
        ((5.0, 3.0), (5.0, 0.0)): 0,  # ends on the wall
        ((10.0, 3.0), (10.0, -3.0)): 0,  # through the wall's far end
        ((5.0, 3.0), (5.0, -3.0)): 1,  # through its middle
        ((-1.0, 2.0), (2.0, -1.0)): 2,  # through both walls, past the vertex
    }
    for (a, b), want in cases.items():
        assert walls_crossed(a[0], a[1], b[0] - a[0], b[1] - a[1], walls) == want, (a, b)
        assert prior.walls_crossed(*a, *b) == want, (a, b)
