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

The fits use prefix sums of the point moments, so every piece costs O(1) numpy
work after one pass over the scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.loc.errors import LocInputError
from manetd.loc.params import LaserModel, LineExtraction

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


def valid_mask(ranges_m: FloatArray, laser: LaserModel) -> npt.NDArray[np.bool_]:
    """Returns usable as distances: finite and within ``[min_range_m, max_range_m]``."""
    with np.errstate(invalid="ignore"):
        return np.asarray(np.isfinite(ranges_m) & (ranges_m >= laser.min_range_m)
                          & (ranges_m <= laser.max_range_m))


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


def extract_lines(ranges_m: object, angles_rad: object, laser: LaserModel,
                  cfg: LineExtraction) -> LineSet:
    """Lines in one scan: ``ranges_m`` (n,) in m at ``angles_rad`` (n,) in rad (laser
    frame, increasing). Invalid returns are skipped and counted; a malformed scan
    raises :class:`LocInputError`."""
    r_all, a_all = check_scan(ranges_m, angles_rad)
    ok = valid_mask(r_all, laser)
    n_valid = int(np.count_nonzero(ok))
    n_invalid = int(r_all.shape[0] - n_valid)
    if n_valid < cfg.min_points:
        return empty_lines(n_valid, n_invalid)
    pts = _Points(r_all[ok], a_all[ok], laser, cfg)
    pieces = pts.split_and_merge()
    if not pieces:
        return empty_lines(n_valid, n_invalid)
    return pts.fit(pieces, n_valid, n_invalid)


class _Points:
    """The valid points of one scan with prefix sums of their moments, so that the
    line through any index range ``lo..hi`` costs O(1).

    Each point's noise perpendicular to a line of normal ``alpha`` is its range
    noise projected on the normal, ``sigma^2 (cos^2 beta + MIN_COS^2)`` with ``beta``
    the angle between beam and normal (the floor keeps grazing returns from
    looking exact).
    """

    MIN_COS = 0.3
    END_SIGMAS = 2.0
    OUTLIERS = 1
    MAX_END_DROP = 4

    def __init__(self, r: FloatArray, a: FloatArray, laser: LaserModel,
                 cfg: LineExtraction) -> None:
        self.cfg = cfg
        self.r = r
        self.ux, self.uy = np.cos(a), np.sin(a)
        self.x, self.y = r * self.ux, r * self.uy
        sig = np.maximum(laser.sigma_range_m, laser.sigma_range_frac * r)
        self.var = sig * sig
        self.lim_iso = np.maximum(cfg.split_dist_m, cfg.split_sigmas * sig)
        self.xyu = np.stack((self.x, self.y, self.ux, self.uy), axis=1)  # (n, 4)
        self.kvar = cfg.split_sigmas ** 2 * self.var
        self.floor2 = cfg.split_dist_m ** 2
        x, y, v, ux, uy = self.x, self.y, self.var, self.ux, self.uy
        z = np.zeros((9, r.shape[0] + 1))
        np.cumsum(np.stack((x, y, x * x, y * y, x * y, v, v * ux * ux, v * ux * uy,
                            v * uy * uy)), axis=1, out=z[:, 1:])
        self.c = z

    def line(self, lo: int, hi: int) -> tuple[float, float, float]:
        """``cos alpha, sin alpha, r`` (m) of the total-least-squares line through
        points ``lo..hi``."""
        c = self.c
        n = hi - lo + 1
        sx, sy, sxx, syy, sxy = (c[:5, hi + 1] - c[:5, lo]).tolist()
        mx, my = sx / n, sy / n
        cxx, cyy, cxy = sxx - n * mx * mx, syy - n * my * my, sxy - n * mx * my
        alpha = 0.5 * math.atan2(-2.0 * cxy, cyy - cxx)
        ca, sa = math.cos(alpha), math.sin(alpha)
        return ca, sa, mx * ca + my * sa

    def fits_line(self, lo: int, hi: int) -> bool:
        """Whether the points ``lo..hi`` lie within their tolerance of the
        total-least-squares line through them, ``max(split_dist_m, split_sigmas *``
        perpendicular sigma ``)``, all but ``OUTLIERS`` of them (a single stray
        return does not split a wall; a corner's other leg has several)."""
        ca, sa, rr = self.line(lo, hi)
        proj = self.xyu[lo:hi + 1] @ np.array([[ca, 0.0], [sa, 0.0], [0.0, ca], [0.0, sa]])
        d = proj[:, 0] - rr
        cosb = proj[:, 1]
        tol2 = np.maximum(self.floor2, self.kvar[lo:hi + 1] * (cosb * cosb + self.MIN_COS ** 2))
        return int(np.count_nonzero(d * d > tol2)) <= self.OUTLIERS

    def _end_is_off(self, i: int, ca: float, sa: float, rr: float) -> bool:
        """Whether point ``i`` lies farther than ``END_SIGMAS`` perpendicular sigmas
        from the line ``(ca, sa, rr)``."""
        d = float(self.x[i]) * ca + float(self.y[i]) * sa - rr
        cosb = float(self.ux[i]) * ca + float(self.uy[i]) * sa
        tol2 = self.END_SIGMAS ** 2 * float(self.var[i]) * (cosb * cosb + self.MIN_COS ** 2)
        return d * d > tol2

    def refine_ends(self, lo: int, hi: int) -> tuple[int, int]:
        """Drop the piece's end points (always the first and last: split points are
        shared with the neighbouring piece), then while an end lies off the refitted
        line (a corner's other wall or a mixed pixel), up to ``MAX_END_DROP`` points
        at each end."""
        min_pts = self.cfg.min_points
        if hi - lo + 1 >= min_pts + 2:
            lo, hi = lo + 1, hi - 1
        for _ in range(2 * self.MAX_END_DROP):
            if hi - lo + 1 <= min_pts:
                break
            ca, sa, rr = self.line(lo, hi)
            if self._end_is_off(lo, ca, sa, rr):
                lo += 1
            elif self._end_is_off(hi, ca, sa, rr):
                hi -= 1
            else:
                break
        return lo, hi

    def clusters(self) -> list[tuple[int, int]]:
        """Inclusive index ranges of runs of neighbouring points."""
        x, y, r, cfg = self.x, self.y, self.r, self.cfg
        gap = np.hypot(np.diff(x), np.diff(y))
        limit = cfg.break_gap_m + cfg.break_gap_frac * np.minimum(r[:-1], r[1:])
        cuts = np.flatnonzero(gap > limit)
        starts = np.concatenate(([0], cuts + 1))
        ends = np.concatenate((cuts, [x.shape[0] - 1]))
        return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True)
                if e - s + 1 >= cfg.min_points]

    def split_and_merge(self) -> list[tuple[int, int]]:
        """Inclusive index ranges of the pieces of every cluster after split and merge."""
        out: list[tuple[int, int]] = []
        x, y, lim = self.x, self.y, self.lim_iso
        min_pts = self.cfg.min_points
        for c0, c1 in self.clusters():
            pieces: list[tuple[int, int]] = []
            stack = [(c0, c1)]
            while stack:
                i0, i1 = stack.pop()
                if i1 - i0 + 1 < min_pts:
                    continue
                if self.fits_line(i0, i1):
                    pieces.append((i0, i1))
                    continue
                x0, y0 = x[i0], y[i0]
                ex, ey = x[i1] - x0, y[i1] - y0
                cross = np.abs((x[i0:i1 + 1] - x0) * ey - (y[i0:i1 + 1] - y0) * ex)
                # distance from the chord times |chord|, relative to each point's noise
                k = int((cross / lim[i0:i1 + 1]).argmax())
                if 0 < k < i1 - i0:
                    stack.append((i0 + k, i1))
                    stack.append((i0, i0 + k))
                # else: no interior point to split at and no line: dropped
            pieces.sort()
            out.extend(self._merge(pieces))
        return out

    def _merge(self, pieces: list[tuple[int, int]]) -> list[tuple[int, int]]:
        """Join neighbouring pieces (sharing their split point) whose joint fit holds."""
        if len(pieces) < 2:
            return pieces
        merged = [pieces[0]]
        for p0, p1 in pieces[1:]:
            q0, q1 = merged[-1]
            if p0 <= q1 + 1 and self.fits_line(q0, p1):
                merged[-1] = (q0, p1)
            else:
                merged.append((p0, p1))
        return merged

    def fit(self, pieces: list[tuple[int, int]], n_valid: int, n_invalid: int) -> LineSet:
        """Total-least-squares fits of all pieces at once from the prefix sums."""
        cfg = self.cfg
        refined = [self.refine_ends(p0, p1) for p0, p1 in pieces]
        seg = np.asarray([p for p in refined if p[1] - p[0] + 1 >= cfg.min_points],
                         dtype=np.int64).reshape(-1, 2)
        if seg.shape[0] == 0:
            return empty_lines(n_valid, n_invalid)
        lo, hi = seg[:, 0], seg[:, 1]
        n = (hi - lo + 1).astype(np.float64)
        sx, sy, sxx_, syy_, sxy_, sv, vcc, vcs, vss = self.c[:, hi + 1] - self.c[:, lo]
        mx, my = sx / n, sy / n
        sxx = sxx_ - n * mx * mx
        syy = syy_ - n * my * my
        sxy = sxy_ - n * mx * my
        alpha = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
        rr = mx * np.cos(alpha) + my * np.sin(alpha)
        neg = rr < 0.0
        rr = np.abs(rr)
        alpha = np.where(neg, alpha + math.pi, alpha)
        alpha = np.where(alpha > math.pi, alpha - 2.0 * math.pi, alpha)
        ca, sa = np.cos(alpha), np.sin(alpha)
        # mean perpendicular variance: sigma^2 (cos^2 beta + MIN_COS^2)
        sig2 = (ca * ca * vcc + 2.0 * ca * sa * vcs + sa * sa * vss
                + self.MIN_COS ** 2 * sv) / n
        half = 0.5 * (sxx + syy)
        root = np.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
        spread = np.maximum(half + root, 1e-12)  # sum (t_i - t_mean)^2, m^2
        t_c = -mx * sa + my * ca
        var_a = sig2 / spread
        cov = np.empty((lo.shape[0], 2, 2))
        cov[:, 0, 0] = var_a
        cov[:, 0, 1] = cov[:, 1, 0] = t_c * var_a
        cov[:, 1, 1] = sig2 / n + t_c * t_c * var_a
        x, y = self.x, self.y

        def foot(i: IntArray) -> tuple[FloatArray, FloatArray]:
            """Point ``i`` projected on its line."""
            off = x[i] * ca + y[i] * sa - rr
            return x[i] - off * ca, y[i] - off * sa

        x1, y1 = foot(lo)
        x2, y2 = foot(hi)
        ends = np.stack((x1, y1, x2, y2), axis=1)
        # each end point's sideways error (see the module docstring)
        for xe, ye, ie in ((x1, y1, lo), (x2, y2, hi)):
            sig_e = np.maximum(cfg.end_sigma_m, cfg.end_sigma_frac * self.r[ie])
            t_e = -xe * sa + ye * ca - t_c
            ja = sig_e * t_e / spread
            jr = sig_e / n + t_c * ja
            cov[:, 0, 0] += ja * ja
            cov[:, 0, 1] += ja * jr
            cov[:, 1, 0] += ja * jr
            cov[:, 1, 1] += jr * jr
        length = np.hypot(x2 - x1, y2 - y1)
        good = length >= cfg.min_length_m
        return LineSet(alpha[good], rr[good], cov[good], ends[good],
                       (hi - lo + 1)[good].astype(np.int64), n_valid, n_invalid)
