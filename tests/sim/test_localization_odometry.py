"""The simulator's odometry noise (:func:`manetd.sim.odometry.read_wheels`): the
distance error grows as documented, turning on the spot gets none, no noise draws
nothing."""

from __future__ import annotations

import numpy as np
import pytest

from manetd.sim.odometry import read_wheels

R_M = 0.021
DT_S = 0.1


def travelled_m(left: float, right: float, ticks: int, wheel_noise: float, sigma: float,
                rng: np.random.Generator) -> tuple[float, float]:
    dl = dr = 0.0
    for _ in range(ticks):
        a, b = read_wheels(left, right, DT_S, R_M, wheel_noise, sigma, rng)
        dl += a * R_M * DT_S
        dr += b * R_M * DT_S
    return dl, dr


def test_distance_error_after_one_metre_is_sigma_dist() -> None:
    rng = np.random.default_rng(7)
    w = 0.2 / R_M  # 0.2 m/s: 1 m in 50 ticks
    ends = np.array([sum(travelled_m(w, w, 50, 0.0, 0.02, rng)) / 2.0 for _ in range(1000)])
    assert ends.mean() == pytest.approx(1.0, abs=0.003)
    assert ends.std() == pytest.approx(0.02, rel=0.1)
    # after 4 m the random walk has doubled, not quadrupled
    ends4 = np.array([sum(travelled_m(w, w, 200, 0.0, 0.02, rng)) / 2.0 for _ in range(300)])
    assert ends4.std() == pytest.approx(0.04, rel=0.15)


def test_turning_on_the_spot_gets_no_distance_error() -> None:
    rng = np.random.default_rng(1)
    w = 2.0
    dl, dr = travelled_m(-w, w, 30, 0.0, 0.05, rng)
    assert dl + dr == pytest.approx(0.0, abs=1e-12)
    assert dr == pytest.approx(30 * w * R_M * DT_S)


def test_no_noise_reads_the_truth_and_draws_nothing() -> None:
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    assert read_wheels(1.5, -0.5, DT_S, R_M, 0.0, 0.0, rng) == (1.5, -0.5)
    assert rng.bit_generator.state == state
