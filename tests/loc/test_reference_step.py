"""The robot path's EKF step (manetd/loc: line extraction, matching, update) gives
what today's implementation, frozen for the bench (tests/bench/loc_reference.py),
gives on the same scans: the same lines, matches and fused scans, and the same
estimate to rounding, along the door-recessed corridor with both laser models of
the localization tests. The rewrite for speed changed no result."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from manetd.loc.ekf import LineEkf
from manetd.loc.lines import extract_lines
from manetd.loc.odometry import relative_delta, sample_noisy_delta

from . import simrun
from .simrun import URG_ANGLES
from .test_lines_kernel import PARAMS, PATH, WORLD, same_lines


def _reference() -> ModuleType:
    path = Path(__file__).resolve().parent.parent / "bench" / "loc_reference.py"
    spec = importlib.util.spec_from_file_location("loc_reference_test", path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


REF = _reference()


@pytest.mark.parametrize("laser", sorted(PARAMS))
def test_the_same_lines_as_todays_extraction(laser: str) -> None:
    params = PARAMS[laser]
    rng = np.random.default_rng(11)
    total = 0
    for pose in PATH[::7]:
        ranges = simrun.scan(WORLD, pose, rng, params)
        want = REF.extract_lines(ranges, URG_ANGLES, params.laser, params.lines)
        same_lines(extract_lines(ranges, URG_ANGLES, params.laser, params.lines), want)
        total += len(want)
    assert total > 3 * len(PATH[::7])


@pytest.mark.parametrize("laser", sorted(PARAMS))
def test_the_same_matches_and_estimate_as_todays_update(laser: str) -> None:
    """Each scan from the same prior (the reference takes the robot path's estimate
    and covariance before it): odometry noise drives the estimate off the true
    path, so the scans hold real corrections."""
    params = PARAMS[laser]
    rng = np.random.default_rng(13)
    ref = REF.ReferenceEkf(WORLD, PATH[0], params)
    new = LineEkf(WORLD, PATH[0], params)
    corrected = 0
    for i in range(1, len(PATH) // 2):
        d = sample_noisy_delta(relative_delta(PATH[i - 1], PATH[i]), params.odometry, rng)
        new.predict_delta(d.dx_m, d.dy_m, d.dtheta_rad)
        if i % 2:
            continue
        ref._x = np.array([new.pose.x_m, new.pose.y_m, new.pose.theta_rad])
        ref._P = new.covariance
        ranges = simrun.scan(WORLD, PATH[i], rng, params)
        a, b = new.update(ranges, URG_ANGLES), ref.update(ranges, URG_ANGLES)
        assert (a.lines, a.matched, a.walls, a.fused) == (b.lines, b.matched, b.walls, b.fused)
        assert (a.mean_nis, a.max_nis) == pytest.approx((b.mean_nis, b.max_nis), rel=1e-7,
                                                        nan_ok=True)
        assert (a.correction_m, a.correction_rad) == pytest.approx(
            (b.correction_m, b.correction_rad), rel=1e-6, abs=1e-12)
        np.testing.assert_allclose(new.covariance, ref.covariance, rtol=1e-7, atol=1e-15)
        np.testing.assert_allclose([new.pose.x_m, new.pose.y_m, new.pose.theta_rad],
                                   [ref.pose.x_m, ref.pose.y_m, ref.pose.theta_rad], atol=1e-9)
        corrected += a.correction_m > 1e-4
    assert corrected > 20
