"""The simulator's compiled line extraction (manetd/sim/lines_kernel.py) gives the
robot path's lines (manetd/loc/lines.py), and the EKF fed by it the same matches and
state, on simulated scans along the door-recessed corridor: with the localization
tests' laser model and with the simulator's (5 mm at any range, as corridor_ekf.yaml)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

from manetd.geometry import Pose
from manetd.loc.ekf import LineEkf
from manetd.loc.errors import LocInputError
from manetd.loc.health import LocHealth
from manetd.loc.lines import LineSet, extract_lines
from manetd.loc.matching import Matcher
from manetd.loc.odometry import relative_delta, sample_noisy_delta
from manetd.loc.params import LocParams
from manetd.sim import lines_kernel
from manetd.sim.jit import plain
from manetd.sim.lines_kernel import LineKernel, line_extractor
from manetd.yamlconf import build

from . import simrun
from .simrun import URG_ANGLES

WORLD = simrun.corridor_map()
PATH = simrun.true_path(Pose(1.0, 1.0, 0.0), simrun.corridor_waypoints(), 0.1)
PARAMS = {
    "urg": LocParams(),
    "sim_laser": build(LocParams, {"laser": {"sigma_range_m": 0.005, "sigma_range_frac": 0.0}},
                       "test", "loc"),
}


def same_lines(got: LineSet, want: LineSet) -> None:
    """The same pieces (points per line), and values within rounding: the kernel sums
    the point moments by prefix sums, numpy per piece (1e-10 rad and m near zero)."""
    assert len(got) == len(want)
    for name, atol in (("alpha_rad", 1e-10), ("r_m", 1e-10), ("cov", 1e-15), ("ends", 1e-10)):
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-9,
                                   atol=atol, err_msg=name)
    assert np.array_equal(got.n_points, want.n_points)
    assert (got.valid_returns, got.invalid_returns) == (want.valid_returns, want.invalid_returns)


def same_health(got: LocHealth, want: LocHealth) -> None:
    """Equal verdicts and counts, figures within rounding (the lines' 1e-10)."""
    for f in dataclasses.fields(LocHealth):
        a, b = getattr(got, f.name), getattr(want, f.name)
        if isinstance(b, float):
            assert a == pytest.approx(b, rel=1e-7, abs=1e-12, nan_ok=True), f.name
        else:
            assert a == b, f.name


def filters_agree_along_the_path(laser: str, seed: int,
                                 extractor: Callable[[object, object], LineSet] | None = None,
                                 matcher: Matcher | None = None) -> int:
    """Drive an EKF with the simulator's ``extractor`` or ``matcher`` and the robot
    path's along the first half of :data:`PATH` with the laser model ``PARAMS[laser]``,
    the same noisy odometry and a scan every second step (random ``seed``), asserting
    after each update the same lines, matches and fusion, and the same state and
    health within rounding; returns how many lines were fused."""
    params = PARAMS[laser]
    rng = np.random.default_rng(seed)
    ref = LineEkf(WORLD, PATH[0], params)
    fast = LineEkf(WORLD, PATH[0], params, extractor=extractor, matcher=matcher)
    fused = 0
    for i in range(1, len(PATH) // 2):
        d = sample_noisy_delta(relative_delta(PATH[i - 1], PATH[i]), params.odometry, rng)
        for f in (fast, ref):
            f.predict_delta(d.dx_m, d.dy_m, d.dtheta_rad)
        if i % 2:
            continue
        ranges = simrun.scan(WORLD, PATH[i], rng, params)
        a, b = fast.update(ranges, URG_ANGLES), ref.update(ranges, URG_ANGLES)
        assert (a.lines, a.matched, a.walls, a.fused) == (b.lines, b.matched, b.walls, b.fused)
        np.testing.assert_allclose(fast.covariance, ref.covariance, rtol=1e-7, atol=1e-15)
        np.testing.assert_allclose([fast.pose.x_m, fast.pose.y_m, fast.pose.theta_rad],
                                   [ref.pose.x_m, ref.pose.y_m, ref.pose.theta_rad], atol=1e-9)
        same_health(fast.health(), ref.health())
        fused += a.fused
    return fused


@pytest.mark.usefixtures("compiled_only")
@pytest.mark.parametrize("laser", sorted(PARAMS))
def test_the_kernel_gives_the_robots_lines_on_every_scan_of_the_path(laser: str) -> None:
    params = PARAMS[laser]
    rng = np.random.default_rng(3)
    kernel = line_extractor(params.laser, params.lines)
    assert kernel is not None
    total = 0
    for pose in PATH[::9]:
        ranges = simrun.scan(WORLD, pose, rng, params)
        want = extract_lines(ranges, URG_ANGLES, params.laser, params.lines)
        same_lines(kernel(ranges, URG_ANGLES), want)
        total += len(want)
    assert total > 3 * len(PATH[::9])  # the scans do hold lines


@pytest.mark.usefixtures("compiled_only")
@pytest.mark.parametrize("laser", sorted(PARAMS))
def test_the_ekf_on_the_kernel_makes_the_same_matches_and_state(laser: str) -> None:
    kernel = LineKernel(PARAMS[laser].laser, PARAMS[laser].lines)
    assert filters_agree_along_the_path(laser, 5, extractor=kernel) > 100


def test_a_malformed_scan_is_refused_as_by_the_robot_path() -> None:
    params = PARAMS["urg"]
    kernel = LineKernel(params.laser, params.lines)
    ranges = simrun.scan(WORLD, PATH[0], np.random.default_rng(0), params)
    assert len(kernel(ranges, URG_ANGLES))  # the angles are known from here on
    bent = URG_ANGLES.copy()
    bent[5] = math.nan
    for r, a, problem in ((ranges, URG_ANGLES[::-1].copy(), "increase strictly"),
                          (ranges, URG_ANGLES[:-1], "682 ranges but 681 angles"),
                          (ranges, bent, "finite"), ([["x"]] * 682, URG_ANGLES, "numeric")):
        with pytest.raises(LocInputError, match=problem):
            kernel(r, a)
        with pytest.raises(LocInputError, match=problem):
            extract_lines(r, a, params.laser, params.lines)
    same_lines(kernel(ranges, URG_ANGLES), extract_lines(ranges, URG_ANGLES, params.laser,
                                                           params.lines))


def test_the_plain_kernel_is_the_same_algorithm(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without compilation (``NUMBA_DISABLE_JIT``, debugging) the same lines."""
    for name, fn in list(vars(lines_kernel).items()):  # every compiled function
        if callable(fn) and plain(fn) is not fn:
            monkeypatch.setattr(lines_kernel, name, plain(fn))
    params = PARAMS["sim_laser"]
    rng = np.random.default_rng(7)
    kernel = LineKernel(params.laser, params.lines)
    for pose in PATH[::200]:
        ranges = simrun.scan(WORLD, pose, rng, params)
        same_lines(kernel(ranges, URG_ANGLES),
                   extract_lines(ranges, URG_ANGLES, params.laser, params.lines))
