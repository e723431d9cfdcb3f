"""The shadowing radio: correlation in space, symmetry, determinism, the transitional
region, the fading curve, calibration, walls and the scenario keys."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from manetd.sim.radio import ShadowingRadio, nakagami_delivery_table
from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario
from manetd.yamlconf import ConfigError

NO_WALLS = np.zeros((0, 4))
SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


def spread(n: int) -> np.ndarray:
    """n nodes on a 1 km grid: only the shadowing is looked at."""
    k = math.ceil(math.sqrt(n))
    return np.array([[1000.0 * (i % k), 1000.0 * (i // k)] for i in range(n)])


def upper(a: np.ndarray) -> np.ndarray:
    iu, ju = np.triu_indices(a.shape[0], 1)
    return a[iu, ju]


@pytest.mark.parametrize("moved_m", [0.1, 2.0, 10.0, 25.0])
def test_shadowing_correlation_is_exp_of_distance_moved(moved_m: float) -> None:
    """Both ends of every link move moved_m / 2 in small steps: the correlation of the
    shadowing before and after is exp(-moved / d_corr) (Gudmundson), its std sigma."""
    d_corr, sigma = 10.0, 6.0
    before, after = [], []
    for seed in range(6):
        radio = ShadowingRadio(25.0, NO_WALLS, np.random.default_rng(seed), sigma_db=sigma,
                               d_corr_m=d_corr)
        xy = spread(40)
        radio.quality(xy)
        s0 = upper(radio.shadow_db)
        steps = 20
        for _ in range(steps):
            xy = xy + np.array([moved_m / 2.0 / steps, 0.0])
            radio.quality(xy)
        before.append(s0)
        after.append(upper(radio.shadow_db))
    a, b = np.concatenate(before), np.concatenate(after)
    rho = float(np.corrcoef(a, b)[0, 1])
    assert rho == pytest.approx(math.exp(-moved_m / d_corr), abs=0.05)
    assert float(np.std(b)) == pytest.approx(sigma, rel=0.06)
    if moved_m <= 0.1:
        assert rho > 0.98  # a robot that moves 0.1 m sees nearly the same value


def test_static_links_keep_their_shadowing_and_only_moved_ends_change() -> None:
    radio = ShadowingRadio(25.0, NO_WALLS, np.random.default_rng(3), sigma_db=5.0)
    xy = spread(5)
    radio.quality(xy)
    s0 = radio.shadow_db.copy()
    radio.quality(xy)
    assert np.array_equal(radio.shadow_db, s0)
    xy2 = xy.copy()
    xy2[4] += [30.0, 0.0]  # node 4 moves 3 d_corr
    radio.quality(xy2)
    s1 = radio.shadow_db
    assert np.array_equal(s1[:4, :4], s0[:4, :4])  # links between still nodes untouched
    assert not np.any(s1[4, :4] == s0[4, :4])


def test_a_robot_back_where_it_stood_finds_the_same_shadowing() -> None:
    """Shadowing is a field of where the ends stand (walls, furniture), not a walk:
    a robot that dithers round its spot, or goes 30 m away and comes back, meets the
    value it left there; a robot standing 10 m on meets a new one."""
    radio = ShadowingRadio(25.0, NO_WALLS, np.random.default_rng(7), sigma_db=6.0)
    xy = spread(12)
    radio.quality(xy)
    s0 = radio.shadow_db.copy()
    rng = np.random.default_rng(1)
    for _ in range(200):  # dithering: 200 steps of 5 cm each, every node
        radio.quality(xy + rng.normal(0.0, 0.05, xy.shape))
    for k in range(31):  # node 3 walks 30 m out and back
        moved = xy.copy()
        moved[3] += [float(min(k, 30 - k)) * 2.0, 0.0]
        radio.quality(moved)
    radio.quality(xy)
    assert np.allclose(radio.shadow_db, s0, rtol=0.0, atol=1e-9)
    far = xy.copy()
    far[:, 0] += 10.0
    radio.quality(far)
    rho = float(np.corrcoef(upper(s0), upper(radio.shadow_db))[0, 1])
    assert rho < 0.6  # both ends 10 m on: exp(-2) ~ 0.14 expected


def test_shadowing_is_symmetric_and_the_matrix_too() -> None:
    radio = ShadowingRadio(25.0, np.array([[10.0, -50.0, 10.0, 50.0]]),
                           np.random.default_rng(1), sigma_db=8.0)
    rng = np.random.default_rng(0)
    xy = rng.uniform(0.0, 30.0, (7, 2))
    for _ in range(5):
        xy = xy + rng.normal(0.0, 0.5, xy.shape)
        q = radio.quality(xy)
        assert np.array_equal(q, q.T)
        assert np.array_equal(radio.shadow_db, radio.shadow_db.T)
        assert np.all(np.diag(q) == 0.0)


def test_shadowing_is_deterministic_for_a_seed() -> None:
    def run(seed: int) -> list[np.ndarray]:
        radio = ShadowingRadio(25.0, NO_WALLS, np.random.default_rng(seed))
        xy = np.array([[0.0, 0.0], [15.0, 0.0], [30.0, 5.0]])
        out = []
        for k in range(10):
            out.append(radio.quality(xy + np.array([0.2 * k, 0.0])))
        return out

    a, b, c = run(4), run(4), run(5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_every_link_has_a_transitional_region() -> None:
    """Free space without shadowing: q falls with distance through a band of metres
    where frames are lost sometimes (0.1 < q < 0.9), not at one edge as the disk."""
    radio = ShadowingRadio(33.0, NO_WALLS, np.random.default_rng(0), sigma_db=0.0,
                           fading_m=3.3)
    d = np.arange(1.0, 45.0, 0.25)
    xy = np.column_stack([np.concatenate([[0.0], d]), np.zeros(d.size + 1)])
    q = radio.quality(xy)[0, 1:]
    assert np.all(np.diff(q) <= 0.0) and q[0] > 0.999
    band = d[(q > 0.1) & (q < 0.9)]
    assert band.size and band.max() - band.min() > 8.0
    # calibration: r_max is where min_quality is delivered, and distance_for_delivery
    # gives the distance of any other ratio
    assert float(np.interp(33.0, d, q)) == pytest.approx(0.05, abs=0.005)
    d50 = radio.distance_for_delivery(0.5)
    assert float(np.interp(d50, d, q)) == pytest.approx(0.5, abs=0.01)
    assert 22.0 < d50 < 27.0  # the paper's 20-25 m direct range (corridor_realistic)
    # with shadowing, the same distance gives links of very different quality
    shadowed = ShadowingRadio(33.0, NO_WALLS, np.random.default_rng(0), sigma_db=6.0)
    ring = np.array([[0.0, 0.0]] + [[22.0 * math.cos(a), 22.0 * math.sin(a)]
                                    for a in np.linspace(0.0, 6.0, 30)])
    qs = shadowed.quality(ring)[0, 1:]
    assert qs.min() < 0.3 and qs.max() > 0.8


@pytest.mark.parametrize("m", [1.0, 2.0])
def test_fading_curve_matches_the_closed_forms(m: float) -> None:
    """Nakagami-m with integer m is Erlang: P(received) = e^-x sum_k<m x^k / k!, with
    x = m 10^(-margin / 10) (m = 1: Rayleigh, exp(-10^(-M/10)))."""
    margins = np.array([-10.0, -3.0, 0.0, 3.0, 10.0, 20.0])
    x = m * 10.0 ** (-margins / 10.0)
    exact = np.exp(-x) * sum(x**k / math.factorial(k) for k in range(int(m)))
    assert np.allclose(nakagami_delivery_table(m, margins), exact, atol=1e-6)


def test_milder_fading_narrows_the_transitional_region() -> None:
    def width(m: float) -> float:
        r = ShadowingRadio(30.0, NO_WALLS, np.random.default_rng(0), sigma_db=0.0, fading_m=m)
        return r.distance_for_delivery(0.1) - r.distance_for_delivery(0.9)

    assert width(1.0) > width(3.3) > width(10.0) > 0.0


def test_a_wall_costs_its_loss_in_margin() -> None:
    wall = np.array([[10.0, -5.0, 10.0, 5.0]])
    walled = ShadowingRadio(33.0, wall, np.random.default_rng(0), sigma_db=0.0)
    free = ShadowingRadio(33.0, NO_WALLS, np.random.default_rng(0), sigma_db=0.0)
    xy = np.array([[0.0, 0.0], [20.0, 0.0]])
    # one wall of 6 dB at n = 3 costs what 10^(6/30) times the distance costs
    far = np.array([[0.0, 0.0], [20.0 * 10 ** (6.0 / 30.0), 0.0]])
    assert walled.quality(xy)[0, 1] == pytest.approx(free.quality(far)[0, 1], abs=1e-3)
    assert walled.quality(xy)[0, 1] < free.quality(xy)[0, 1]


def test_radio_keys_out_of_range_are_rejected_naming_the_key(write_scenario: Any,
                                                             corridor_data: dict[str, Any]
                                                             ) -> None:
    cases = [({"model": "shadowing", "sigma_db": 31.0}, "radio.sigma_db", "<= 30"),
             ({"model": "shadowing", "d_corr_m": 0.0}, "radio.d_corr_m", "> 0"),
             ({"model": "shadowing", "fading_m": 0.4}, "radio.fading_m", ">= 0.5"),
             ({"model": "shadowing", "path_loss_exponent": 0.5}, "radio.path_loss_exponent",
              ">= 1"),
             ({"model": "shadowing", "wall_loss_db": -1.0}, "radio.wall_loss_db", ">= 0"),
             ({"sigma_db": 4.0}, "radio.sigma_db", "only the shadowing model")]
    for change, key, problem in cases:
        data = dict(corridor_data)
        data["radio"] = {**corridor_data["radio"], **change}
        with pytest.raises(ConfigError) as exc:
            load_scenario(write_scenario(data))
        assert exc.value.key == key and problem in exc.value.problem, (change, exc.value)


def test_an_unreachable_radio_still_runs_to_the_end() -> None:
    """sigma 30 dB and r_max 2 m: no chain can work; the mission still runs its whole
    duration (no hang, no crash) and every figure is a number."""
    loaded = load_scenario(SCENARIOS / "corridor_realistic.yaml")
    radio = dataclasses.replace(loaded.scenario.radio, sigma_db=30.0, r_max_m=2.0)
    scn = dataclasses.replace(loaded.scenario, radio=radio, duration_s=120.0)
    sim = Simulation(dataclasses.replace(loaded, scenario=scn))
    m = sim.run()
    assert m["sim_time_s"] == pytest.approx(120.0)
    assert m["packets_sent"] == 1200
    assert all(math.isfinite(m[k]) for k in ("loss_ratio", "longest_outage_s",
                                             "max_agent_distance_m", "min_clearance_m"))


def test_shipped_realistic_scenarios_use_the_shadowing_radio_and_etx() -> None:
    for name in ("corridor_realistic", "two_turns"):
        loaded = load_scenario(SCENARIOS / f"{name}.yaml")
        scn = loaded.scenario
        assert scn.radio.model == "shadowing" and scn.routing.metric == "etx"
        assert len(scn.robots) == 4
        assert loaded.brain_params.r_max_m == 25.0
    corridor = load_scenario(SCENARIOS / "corridor.yaml").scenario
    realistic = load_scenario(SCENARIOS / "corridor_realistic.yaml").scenario
    assert realistic.robots == corridor.robots and realistic.agent == corridor.agent
    assert realistic.base == corridor.base
