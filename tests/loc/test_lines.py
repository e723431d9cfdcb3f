"""Line extraction on synthetic scans of known walls."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manetd.geometry import raycast
from manetd.loc.errors import LocInputError
from manetd.loc.lines import extract_lines
from manetd.loc.params import LaserModel, LineExtraction

from .simrun import URG_ANGLES

LASER = LaserModel()
CFG = LineExtraction()


def wall_line(x1: float, y1: float, x2: float, y2: float) -> tuple[float, float]:
    """(alpha, r) of the infinite line through a wall, seen from the origin."""
    nx, ny = y2 - y1, -(x2 - x1)
    norm = math.hypot(nx, ny)
    nx, ny = nx / norm, ny / norm
    r = x1 * nx + y1 * ny
    if r < 0:
        nx, ny, r = -nx, -ny, -r
    return math.atan2(ny, nx), r


def noisy_scan(walls: np.ndarray, rng: np.random.Generator, laser: LaserModel = LASER) -> np.ndarray:
    r = raycast(0.0, 0.0, URG_ANGLES, walls, laser.max_range_m)
    sig = np.maximum(laser.sigma_range_m, laser.sigma_range_frac * np.where(np.isfinite(r), r, 0))
    return np.asarray(r + sig * rng.standard_normal(r.shape[0]))


def angle_diff(a: float, b: float) -> float:
    return math.remainder(a - b, 2 * math.pi)


@pytest.mark.parametrize("wall", [
    (1.0, -3.0, 1.0, 3.0),        # straight ahead, 1 m
    (-2.0, 1.5, 3.0, 1.5),        # to the left, 1.5 m
    (0.5, -2.0, 3.5, 1.0),        # oblique
    (-3.0, -0.8, 3.0, -2.5),      # right side, oblique, partly behind the scan's start
])
def test_single_wall_found_within_tolerance(wall: tuple[float, float, float, float]) -> None:
    """One straight wall gives one line: alpha within 1 deg, r within 2 cm, and its
    covariance explains the error (|error| < 4 sigma)."""
    alpha, r = wall_line(*wall)
    rng = np.random.default_rng(11)
    walls = np.array([wall])
    for _ in range(20):
        lines = extract_lines(noisy_scan(walls, rng), URG_ANGLES, LASER, CFG)
        assert len(lines) == 1
        da = angle_diff(float(lines.alpha_rad[0]), alpha)
        dr = float(lines.r_m[0]) - r
        assert abs(da) < math.radians(1.0)
        assert abs(dr) < 0.02
        assert abs(da) < 4 * math.sqrt(lines.cov[0, 0, 0])
        assert abs(dr) < 4 * math.sqrt(lines.cov[0, 1, 1])


def test_room_corner_gives_two_lines_at_the_walls() -> None:
    """A corner of two walls is split into the two walls, each within tolerance."""
    walls = np.array([[2.0, -3.0, 2.0, 1.0], [2.0, 1.0, -3.0, 1.0]])
    truth = [wall_line(*w) for w in walls]
    rng = np.random.default_rng(3)
    lines = extract_lines(noisy_scan(walls, rng), URG_ANGLES, LASER, CFG)
    assert len(lines) == 2
    for a, r in truth:
        errs = [(abs(angle_diff(float(la), a)), abs(float(lr) - r))
                for la, lr in zip(lines.alpha_rad, lines.r_m, strict=True)]
        da, dr = min(errs)
        assert da < math.radians(1.0) and dr < 0.02
    # the end points lie near the true corner
    ends = lines.ends.reshape(-1, 2)
    assert np.min(np.hypot(ends[:, 0] - 2.0, ends[:, 1] - 1.0)) < 0.08


def test_covariance_is_consistent_over_many_scans() -> None:
    """The mean normalised error (alpha, r) of one wall over many noisy scans stays
    near its expectation 2 (chi-square, 2 dof): neither over- nor badly
    under-confident."""
    wall = (0.8, -2.0, 2.6, 2.2)
    alpha, r = wall_line(*wall)
    rng = np.random.default_rng(5)
    walls = np.array([wall])
    d2 = []
    for _ in range(200):
        lines = extract_lines(noisy_scan(walls, rng), URG_ANGLES, LASER, CFG)
        assert len(lines) == 1
        e = np.array([angle_diff(float(lines.alpha_rad[0]), alpha), float(lines.r_m[0]) - r])
        d2.append(float(e @ np.linalg.solve(lines.cov[0], e)))
    mean = float(np.mean(d2))
    # the perpendicular noise floor makes the model somewhat conservative
    assert 0.3 < mean < 3.0, mean


def test_invalid_returns_are_skipped_and_counted() -> None:
    """Error codes (< 20 mm), NaN, inf and out-of-range returns are skipped: the wall
    is still found at its place, and the count of skipped returns is exact."""
    wall = (1.5, -3.0, 1.5, 3.0)
    alpha, r = wall_line(*wall)
    rng = np.random.default_rng(7)
    ranges = noisy_scan(np.array([wall]), rng)
    n_inf = int(np.count_nonzero(~np.isfinite(ranges)))
    bad = rng.choice(np.flatnonzero(np.isfinite(ranges)), size=60, replace=False)
    ranges[bad[:20]] = rng.integers(0, 20, 20) / 1000.0  # URG error codes
    ranges[bad[20:35]] = np.nan
    ranges[bad[35:50]] = -1.0
    ranges[bad[50:]] = 30.0  # beyond max range
    lines = extract_lines(ranges, URG_ANGLES, LASER, CFG)
    assert lines.invalid_returns == 60 + n_inf
    assert lines.valid_returns == URG_ANGLES.shape[0] - lines.invalid_returns
    assert len(lines) == 1
    assert abs(angle_diff(float(lines.alpha_rad[0]), alpha)) < math.radians(1.0)
    assert abs(float(lines.r_m[0]) - r) < 0.02


def test_scan_of_error_codes_only_gives_no_lines() -> None:
    lines = extract_lines(np.full(682, 0.007), URG_ANGLES, LASER, CFG)
    assert len(lines) == 0 and lines.invalid_returns == 682


def test_scattered_points_give_no_lines() -> None:
    """Random clutter (no straight surface) is not turned into lines."""
    rng = np.random.default_rng(9)
    ranges = rng.uniform(0.5, 5.0, URG_ANGLES.shape[0])
    assert len(extract_lines(ranges, URG_ANGLES, LASER, CFG)) == 0


@pytest.mark.parametrize("ranges, angles, what", [
    (np.ones(10), np.linspace(0, 1, 11), "10 ranges but 11 angles"),
    (np.ones((2, 5)), np.ones((2, 5)), "1-D"),
    (np.ones(5), np.array([0.0, 0.1, np.nan, 0.3, 0.4]), "finite"),
    (np.ones(5), np.array([0.0, 0.2, 0.1, 0.3, 0.4]), "increase"),
    (np.ones(3), np.array([0.0, 3.0, 7.0]), "more than one turn"),
    (["a", "b"], [0.0, 0.1], "not numeric"),
])
def test_malformed_scan_raises_loc_input_error(ranges: object, angles: object, what: str) -> None:
    with pytest.raises(LocInputError, match=what):
        extract_lines(ranges, angles, LASER, CFG)
