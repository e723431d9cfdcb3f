"""The simulator's compiled pairing of lines with walls (manetd/sim/matching_kernel.py)
gives the robot path's pairs (manetd/loc/matching.py), and the EKF on it the same
matches and state, along the door-recessed corridor with both laser models of the
localization tests; also from an estimate off the truth, where the gate and the
extent test reject pairs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manetd.geometry import Pose
from manetd.loc.lines import extract_lines
from manetd.loc.maplines import map_lines
from manetd.loc.matching import Association, associate
from manetd.sim import matching_kernel
from manetd.sim.jit import plain
from manetd.sim.matching_kernel import line_matcher, match_lines
from manetd.worldmap import WorldMap

from . import simrun
from .simrun import URG_ANGLES
from .test_lines_kernel import PARAMS, PATH, WORLD, filters_agree_along_the_path

WALLS = map_lines(WORLD)


def same_pairs(got: Association, want: Association) -> None:
    assert got.best == want.best
    np.testing.assert_allclose(got.nis, want.nis, rtol=1e-9, atol=1e-12)
    assert len(got.pairs) == len(want.pairs)
    for a, b in zip(got.pairs, want.pairs, strict=True):
        np.testing.assert_allclose([a.va, a.vr, *a.h, a.raa, a.rar, a.rrr],
                                   [b.va, b.vr, *b.h, b.raa, b.rar, b.rrr],
                                   rtol=1e-9, atol=1e-12)


@pytest.mark.usefixtures("compiled_only")
@pytest.mark.parametrize("laser", sorted(PARAMS))
def test_the_kernel_makes_the_robots_pairs(laser: str) -> None:
    params = PARAMS[laser]
    rng = np.random.default_rng(17)
    assert line_matcher() is match_lines
    pairs = rejected = 0
    for pose in PATH[::9]:
        lines = extract_lines(simrun.scan(WORLD, pose, rng, params), URG_ANGLES,
                              params.laser, params.lines)
        # the estimate off the truth by up to 0.3 m and 5 deg, and uncertain
        off = rng.normal(0.0, [0.1, 0.1, 0.03])
        x = [pose.x_m + off[0], pose.y_m + off[1], pose.theta_rad + off[2]]
        sd = rng.uniform([0.01, 0.01, 0.005], [0.2, 0.2, 0.05])
        P = np.diag(sd * sd).tolist()
        P[0][1] = P[1][0] = 0.3 * sd[0] * sd[1]
        want = associate(lines, WALLS, x, P, params)
        same_pairs(match_lines(lines, WALLS, x, P, params), want)
        pairs += len(want.pairs)
        rejected += len(lines) - len(want.pairs)
    assert pairs > 3 * len(PATH[::9]) and rejected > 50


@pytest.mark.usefixtures("compiled_only")
@pytest.mark.parametrize("laser", sorted(PARAMS))
def test_the_ekf_on_the_kernel_keeps_the_same_state(laser: str) -> None:
    assert filters_agree_along_the_path(laser, 19, matcher=match_lines) > 100


def test_the_plain_kernel_is_the_same_algorithm(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without compilation (``NUMBA_DISABLE_JIT``, debugging) the same pairs; no lines
    or no walls pair nothing."""
    for name, fn in list(vars(matching_kernel).items()):  # every compiled function
        if callable(fn) and plain(fn) is not fn:
            monkeypatch.setattr(matching_kernel, name, plain(fn))
    params = PARAMS["sim_laser"]
    rng = np.random.default_rng(23)
    x, P = [PATH[0].x_m, PATH[0].y_m, PATH[0].theta_rad], np.diag([1e-4, 1e-4, 1e-4]).tolist()
    for pose in PATH[::200]:
        lines = extract_lines(simrun.scan(WORLD, pose, rng, params), URG_ANGLES,
                              params.laser, params.lines)
        x = [pose.x_m, pose.y_m, pose.theta_rad]
        same_pairs(match_lines(lines, WALLS, x, P, params), associate(lines, WALLS, x, P, params))
    empty = extract_lines(np.full(682, math.inf), URG_ANGLES, params.laser, params.lines)
    assert match_lines(empty, WALLS, x, P, params) == Association([], [], [])
    lines = extract_lines(simrun.scan(WORLD, Pose(*x), rng, params), URG_ANGLES,
                          params.laser, params.lines)
    none = map_lines(WorldMap("empty", np.zeros((0, 4))))
    got = match_lines(lines, none, x, P, params)
    assert got == associate(lines, none, x, P, params) and got.best == [-1] * len(lines)
