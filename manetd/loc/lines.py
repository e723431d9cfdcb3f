"""Line extraction from one laser scan: split-and-merge into ``(alpha, r)`` lines with
covariances (laser frame; m, rad).

A line is the set of points ``p`` with ``p . (cos alpha, sin alpha) = r``, ``r >= 0``
(m) the distance from the laser origin and ``alpha`` (rad, (-pi, pi]) the direction
of its normal pointing away from the laser.

Steps (all thresholds in :class:`manetd.loc.params.LineExtraction`):

1. skip invalid returns: not finite, below ``min_range_m`` (the URG's error codes
   0..19 mm) or above ``max_range_m``;
2. cut the scan into clusters where neighbouring points are farther apart than
   ``break_gap_m + break_gap_frac * range``;
3. a piece is a line when all its points but one lie within their tolerance of
   the piece's total-least-squares line: ``max(split_dist_m, split_sigmas * sigma_perp)`` with
   ``sigma_perp`` the point's range noise seen across the line (below);
   otherwise split it at the point farthest from its chord (relative to its range
   noise) and repeat (iterative end-point fit);
4. merge neighbouring pieces whose joint fit holds by the same test;
5. drop each piece's end points (split points are shared by two pieces), then,
   up to 4 at each end, those farther than 2 sigma from the refitted line (corner
   points of the other wall, mixed pixels); fit each piece by total least squares
   and keep those with ``min_points`` points and ``min_length_m`` length.

Near a corner a few points of the other wall lie within noise of the line's
extension, so a short segment may keep one at an end however its ends are refined,
and that error is the same in every scan of the scene. Each end therefore adds a
sideways error of standard deviation ``sigma_e = max(end_sigma_m, end_sigma_frac *
range)`` (m) at its along-line offset ``t_e`` from the centroid (1/n of it shifts the
centroid, ``t_e / S`` of it turns the line)::

    d alpha = sigma_e t_e / S,   d r = sigma_e (1 / n + t_c t_e / S)

which matters for short lines of few points (a door jamb) and not for long walls.

A point's noise across a line of normal ``alpha`` is its range noise projected on
the normal: ``sigma_perp^2 = sigma_r^2 (cos^2 beta + 0.3^2)``, ``beta`` the angle
between the beam and the normal (the floor keeps grazing returns from looking
exact). Covariance of a fit of ``n`` points with ``sigma^2`` the mean of
``sigma_perp^2`` over the points, along-line spread
``S = sum (t_i - t_mean)^2`` and centroid at along-line coordinate ``t_c``::

    var(alpha) = sigma^2 / S
    cov(alpha, r) = t_c sigma^2 / S
    var(r) = sigma^2 / n + t_c^2 sigma^2 / S

How it is computed: :mod:`manetd.loc.scanpoints` (moments per point, numpy calls
counted, not points).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.loc.errors import LocInputError
from manetd.loc.params import LaserModel, LineExtraction
from manetd.loc.scanpoints import ScanPoints

IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class LineSet:
    """Lines extracted from one scan (laser frame).

    ``alpha_rad`` (k,), ``r_m`` (k,), ``cov`` (k, 2, 2) covariance of ``(alpha, r)``
    (rad^2, rad m, m^2), ``ends`` (k, 4) end points ``x1, y1, x2, y2`` (m) projected on
    the line, ``n_points`` (k,); ``valid_returns`` and ``invalid_returns`` count the
    scan's returns used and skipped.
    """

    alpha_rad: FloatArray = field(repr=False)
    r_m: FloatArray = field(repr=False)
    cov: FloatArray = field(repr=False)
    ends: FloatArray = field(repr=False)
    n_points: IntArray = field(repr=False)
    valid_returns: int = 0
    invalid_returns: int = 0

    def __len__(self) -> int:
        return int(self.r_m.shape[0])

    @property
    def length_m(self) -> FloatArray:
        """Length (m) of each line between its end points."""
        e = self.ends
        return np.asarray(np.hypot(e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]), dtype=np.float64)


def empty_lines(valid: int = 0, invalid: int = 0) -> LineSet:
    """A :class:`LineSet` without lines."""
    return LineSet(np.zeros(0), np.zeros(0), np.zeros((0, 2, 2)), np.zeros((0, 4)),
                   np.zeros(0, dtype=np.int64), valid, invalid)


def check_scan(ranges_m: object, angles_rad: object) -> tuple[FloatArray, FloatArray]:
    """Both arrays as float64 1-D of equal length with finite, strictly increasing
    angles; :class:`LocInputError` naming the problem otherwise."""
    try:
        r = np.asarray(ranges_m, dtype=np.float64)
        a = np.asarray(angles_rad, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise LocInputError(f"scan is not numeric: {exc}") from exc
    if r.ndim != 1 or a.ndim != 1:
        raise LocInputError(f"ranges and angles must be 1-D, got shapes {r.shape} and {a.shape}")
    if r.shape != a.shape:
        raise LocInputError(f"{r.shape[0]} ranges but {a.shape[0]} angles")
    if not np.all(np.isfinite(a)):
        raise LocInputError("angles must be finite")
    if a.shape[0] > 1 and not np.all(np.diff(a) > 0.0):
        raise LocInputError("angles must increase strictly along the scan")
    if a.shape[0] and (a[-1] - a[0]) >= 2.0 * math.pi:
        raise LocInputError(f"angles span {a[-1] - a[0]:.3f} rad, more than one turn")
    return r, a


class ScanBeams:
    """A scan's ranges checked with :func:`check_scan` against its angles; the angle
    checks and the beam directions are kept from the last call and done again only
    when the angles change (a laser's are the same every scan).

    ``ux``, ``uy`` (n,): unit beam directions; ``dirs`` (5, n): ``ux, uy, ux^2,
    ux uy, uy^2``.
    """

    def __init__(self) -> None:
        self._angles = b""
        self.ux = self.uy = np.zeros(0)
        self.dirs = np.zeros((5, 0))

    def ranges(self, ranges_m: object, angles_rad: object) -> FloatArray:
        """The ranges (m) as float64 1-D, the same length as the angles (rad);
        :class:`LocInputError` naming the problem otherwise."""
        try:
            r = np.asarray(ranges_m, dtype=np.float64)
            a = np.asarray(angles_rad, dtype=np.float64)
        except (TypeError, ValueError):
            r = a = np.zeros((0, 0))  # check_scan names the problem
        if r.ndim == 1 and r.shape == a.shape == self.ux.shape and a.tobytes() == self._angles:
            return r
        r, a = check_scan(r, a) if r.ndim == a.ndim == 1 else check_scan(ranges_m, angles_rad)
        self._angles = a.tobytes()
        ux, uy = np.cos(a), np.sin(a)
        self.ux, self.uy = ux, uy
        self.dirs = np.stack((ux, uy, ux * ux, ux * uy, uy * uy))
        return r


class LineExtractor:
    """:func:`extract_lines` with ``laser`` and ``cfg``; the beam directions of the last
    angle array are kept (:class:`ScanBeams`). The default extractor of
    :class:`manetd.loc.ekf.LineEkf`."""

    def __init__(self, laser: LaserModel, cfg: LineExtraction) -> None:
        self.laser = laser
        self.cfg = cfg
        self.beams = ScanBeams()

    def __call__(self, ranges_m: object, angles_rad: object) -> LineSet:
        """Lines of one scan (see :func:`extract_lines`)."""
        b, lz = self.beams, self.laser
        r = b.ranges(ranges_m, angles_rad)
        # NaN fails both comparisons, as +-inf fails one: no isfinite needed
        ok = (r >= lz.min_range_m) & (r <= lz.max_range_m)
        n_valid = int(np.count_nonzero(ok))
        n_invalid = int(r.shape[0] - n_valid)
        if n_valid < self.cfg.min_points:
            return empty_lines(n_valid, n_invalid)
        dirs = b.dirs
        if n_invalid:
            r, dirs = r[ok], dirs.compress(ok, axis=1)
        return line_set(ScanPoints(r, dirs, lz, self.cfg), n_valid, n_invalid)


def extract_lines(ranges_m: object, angles_rad: object, laser: LaserModel,
                  cfg: LineExtraction) -> LineSet:
    """Lines in one scan: ``ranges_m`` (n,) in m at ``angles_rad`` (n,) in rad (laser
    frame, increasing). Invalid returns are skipped and counted; a malformed scan
    raises :class:`LocInputError`. (A :class:`LineExtractor` keeps the angles' checks
    and directions from scan to scan.)"""
    return LineExtractor(laser, cfg)(ranges_m, angles_rad)


def line_set(points: ScanPoints, n_valid: int, n_invalid: int) -> LineSet:
    """Every line of one scan's valid ``points`` (``n_valid`` of them; ``n_invalid``
    returns skipped)."""
    pieces = points.split_and_merge()
    flat = points.refined_lines(pieces) if pieces else []
    if not flat:
        return empty_lines(n_valid, n_invalid)
    out = np.fromiter(flat, np.float64, len(flat)).reshape(-1, 11)
    return LineSet(out[:, 0], out[:, 1], out[:, 2:6].reshape(-1, 2, 2), out[:, 6:10],
                   out[:, 10].astype(np.int64), n_valid, n_invalid)
