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
3. split each cluster recursively at the point farthest from the chord while that
   distance exceeds ``split_dist_m`` and ``split_sigmas`` times that point's range
   sigma (iterative end-point fit);
4. merge neighbouring pieces whose joint fit has an rms residual below
   ``merge_rms_m`` or ``merge_sigmas`` times the pieces' rms range sigma;
5. fit each piece by total least squares (its two end points dropped: they are
   often corners or mixed pixels), keep those with ``min_points`` points and
   ``min_length_m`` length.

Covariance of a fit of ``n`` points with isotropic point variance ``sigma^2`` (the
mean of the laser's range variance over the points), along-line spread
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
    r = r_all[ok]
    a = a_all[ok]
    x = r * np.cos(a)
    y = r * np.sin(a)
    sig = np.maximum(laser.sigma_range_m, laser.sigma_range_frac * r)
    mom = _Moments(x, y, sig * sig)
    pieces = _split_and_merge(x, y, r, sig, mom, cfg)
    if not pieces:
        return empty_lines(n_valid, n_invalid)
    return _fit(x, y, mom, pieces, cfg, n_valid, n_invalid)


class _Moments:
    """Prefix sums of the point moments: sums over any index range in O(1)."""

    def __init__(self, x: FloatArray, y: FloatArray, var: FloatArray) -> None:
        z = np.zeros((6, x.shape[0] + 1))
        np.cumsum(np.stack((x, y, x * x, y * y, x * y, var)), axis=1, out=z[:, 1:])
        self.c = z

    def sums(self, lo: IntArray, hi: IntArray) -> FloatArray:
        """(6, k) sums of x, y, xx, yy, xy, var over inclusive ranges ``lo..hi``."""
        return np.asarray(self.c[:, hi + 1] - self.c[:, lo], dtype=np.float64)

    def rms_and_sigma(self, lo: int, hi: int) -> tuple[float, float]:
        """Rms perpendicular residual (m) of the total-least-squares line through
        points ``lo..hi`` and the rms range sigma (m) of those points."""
        c = self.c
        n = hi - lo + 1
        sx, sy, sxx, syy, sxy, sv = (c[:, hi + 1] - c[:, lo]).tolist()
        mx, my = sx / n, sy / n
        cxx, cyy, cxy = sxx - n * mx * mx, syy - n * my * my, sxy - n * mx * my
        lam = 0.5 * (cxx + cyy) - math.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy)
        return math.sqrt(max(lam, 0.0) / n), math.sqrt(sv / n)


def _clusters(x: FloatArray, y: FloatArray, r: FloatArray,
              cfg: LineExtraction) -> list[tuple[int, int]]:
    """Inclusive index ranges of runs of neighbouring points."""
    gap = np.hypot(np.diff(x), np.diff(y))
    limit = cfg.break_gap_m + cfg.break_gap_frac * np.minimum(r[:-1], r[1:])
    cuts = np.flatnonzero(gap > limit)
    starts = np.concatenate(([0], cuts + 1))
    ends = np.concatenate((cuts, [x.shape[0] - 1]))
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True)
            if e - s + 1 >= cfg.min_points]


def _split_and_merge(x: FloatArray, y: FloatArray, r: FloatArray, sig: FloatArray,
                     mom: _Moments, cfg: LineExtraction) -> list[tuple[int, int]]:
    """Inclusive index ranges of the pieces of every cluster after split and merge."""
    out: list[tuple[int, int]] = []
    min_pts = cfg.min_points
    split_m, split_k = cfg.split_dist_m, cfg.split_sigmas
    for c0, c1 in _clusters(x, y, r, cfg):
        pieces: list[tuple[int, int]] = []
        stack = [(c0, c1)]
        while stack:
            i0, i1 = stack.pop()
            if i1 - i0 + 1 < min_pts:
                continue
            x0, y0 = x[i0], y[i0]
            ex, ey = x[i1] - x0, y[i1] - y0
            cross = (x[i0:i1 + 1] - x0) * ey - (y[i0:i1 + 1] - y0) * ex
            cross *= cross  # squared distance from the chord times |chord|^2
            k = int(cross.argmax())
            limit = max(split_m, split_k * float(sig[i0 + k]))
            if 0 < k < i1 - i0 and cross[k] > limit * limit * (ex * ex + ey * ey):
                stack.append((i0 + k, i1))
                stack.append((i0, i0 + k))
            else:
                pieces.append((i0, i1))
        pieces.sort()
        out.extend(_merge(mom, pieces, cfg))
    return out


def _merge(mom: _Moments, pieces: list[tuple[int, int]],
           cfg: LineExtraction) -> list[tuple[int, int]]:
    """Join neighbouring pieces (sharing their split point) whose joint fit is good."""
    if len(pieces) < 2:
        return pieces
    merged = [pieces[0]]
    for p0, p1 in pieces[1:]:
        q0, q1 = merged[-1]
        if p0 <= q1 + 1:
            rms, sigma = mom.rms_and_sigma(q0, p1)
            if rms < max(cfg.merge_rms_m, cfg.merge_sigmas * sigma):
                merged[-1] = (q0, p1)
                continue
        merged.append((p0, p1))
    return merged


def _fit(x: FloatArray, y: FloatArray, mom: _Moments, pieces: list[tuple[int, int]],
         cfg: LineExtraction, n_valid: int, n_invalid: int) -> LineSet:
    """Total-least-squares fits of all pieces at once from the prefix sums."""
    seg = np.asarray(pieces, dtype=np.int64)
    lo, hi = seg[:, 0].copy(), seg[:, 1].copy()
    trim = (hi - lo + 1) >= cfg.min_points + 2
    lo[trim] += 1
    hi[trim] -= 1
    keep = (hi - lo + 1) >= cfg.min_points
    lo, hi = lo[keep], hi[keep]
    if lo.shape[0] == 0:
        return empty_lines(n_valid, n_invalid)
    n = (hi - lo + 1).astype(np.float64)
    sx, sy, sxx_, syy_, sxy_, sv = mom.sums(lo, hi)
    mx, my = sx / n, sy / n
    sxx = sxx_ - n * mx * mx
    syy = syy_ - n * my * my
    sxy = sxy_ - n * mx * my
    sig2 = sv / n
    alpha = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
    rr = mx * np.cos(alpha) + my * np.sin(alpha)
    neg = rr < 0.0
    rr = np.abs(rr)
    alpha = np.where(neg, alpha + math.pi, alpha)
    alpha = np.where(alpha > math.pi, alpha - 2.0 * math.pi, alpha)
    ca, sa = np.cos(alpha), np.sin(alpha)
    half = 0.5 * (sxx + syy)
    root = np.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
    spread = np.maximum(half + root, 1e-12)  # sum (t_i - t_mean)^2, m^2
    t_c = -mx * sa + my * ca
    var_a = sig2 / spread
    cov = np.empty((lo.shape[0], 2, 2))
    cov[:, 0, 0] = var_a
    cov[:, 0, 1] = cov[:, 1, 0] = t_c * var_a
    cov[:, 1, 1] = sig2 / n + t_c * t_c * var_a

    def foot(i: IntArray) -> tuple[FloatArray, FloatArray]:
        """Point ``i`` projected on its line."""
        off = x[i] * ca + y[i] * sa - rr
        return x[i] - off * ca, y[i] - off * sa

    x1, y1 = foot(lo)
    x2, y2 = foot(hi)
    ends = np.stack((x1, y1, x2, y2), axis=1)
    length = np.hypot(x2 - x1, y2 - y1)
    good = length >= cfg.min_length_m
    return LineSet(alpha[good], rr[good], cov[good], ends[good],
                   (hi - lo + 1)[good].astype(np.int64), n_valid, n_invalid)
