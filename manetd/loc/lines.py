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

How it is computed (bench ``loc``, "extraction + update"): numpy costs about a
microsecond a call whatever the size of a small array, so the code counts calls, not
points. Each valid point gets one row of moments (``x^2, xy, y^2, x, y, 1`` and its
noise ``v ux^2, v ux uy, v uy^2, v``), and the tolerance test of a piece is one matrix
product of its rows with the coefficients of two quadratic forms in the line,
``d^2 - split_dist_m^2`` and ``d^2 - split_sigmas^2 sigma_perp^2``; a point is off
when both are positive. A piece's moments are the sum of its rows, kept as pieces
split (one side summed, the other by difference), merge (added) and lose end points
(subtracted), so the line of every piece is O(1) Python arithmetic; a merge that
rebuilds a piece already tested (the parent of a split) reuses that verdict. The
end refinement and the covariances are plain Python floats, a handful per line.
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
        return _Points(r, dirs, lz, self.cfg).lines(n_valid, n_invalid)


def extract_lines(ranges_m: object, angles_rad: object, laser: LaserModel,
                  cfg: LineExtraction) -> LineSet:
    """Lines in one scan: ``ranges_m`` (n,) in m at ``angles_rad`` (n,) in rad (laser
    frame, increasing). Invalid returns are skipped and counted; a malformed scan
    raises :class:`LocInputError`. (A :class:`LineExtractor` keeps the angles' checks
    and directions from scan to scan.)"""
    return LineExtractor(laser, cfg)(ranges_m, angles_rad)


# rows of a point's column in _Points.rows: its moments (their sums over a piece are
# the piece's Moments), p / lim for the chord distance (p = x, y, 1), its range
_X, _Y, _ONE, _XX, _XY, _YY, _V, _VCC, _VCS, _VSS = range(10)
_MOMENTS = 10
_CHORD = slice(10, 13)
_RANGE = 13
Moments = list[float]
"""A piece's sums of ``x, y, 1, x^2, x y, y^2, v, v ux^2, v ux uy, v uy^2`` over its
points (m, m^2; ``v`` the range variance, m^2)."""


class _Points:
    """The valid points of one scan, one column of moments each (module docstring;
    one row a moment, so that numpy runs along the points).

    Each point's noise perpendicular to a line of normal ``alpha`` is its range
    noise projected on the normal, ``sigma^2 (cos^2 beta + MIN_COS^2)`` with ``beta``
    the angle between beam and normal (the floor keeps grazing returns from
    looking exact).
    """

    MIN_COS = 0.3
    END_SIGMAS = 2.0
    OUTLIERS = 1
    MAX_END_DROP = 4

    def __init__(self, r: FloatArray, dirs: FloatArray, laser: LaserModel,
                 cfg: LineExtraction) -> None:
        self.cfg = cfg
        self.r = r
        rows = np.empty((14, r.shape[0]))
        np.multiply(dirs[:2], r, out=rows[_X:_Y + 1])
        rows[_ONE] = 1.0
        np.multiply(rows[_X:_Y + 1], rows[_X], out=rows[_XX:_XY + 1])
        np.multiply(rows[_Y], rows[_Y], out=rows[_YY])
        sig = np.maximum(laser.sigma_range_m, laser.sigma_range_frac * r)
        np.multiply(sig, sig, out=rows[_V])
        np.multiply(dirs[2:5], rows[_V], out=rows[_VCC:_VSS + 1])
        inv_lim = 1.0 / np.maximum(cfg.split_dist_m, cfg.split_sigmas * sig)
        np.multiply(rows[_X:_ONE + 1], inv_lim, out=rows[_CHORD])
        rows[_RANGE] = r
        self.rows = rows
        self.moment_rows = rows[:_MOMENTS]
        self.tested: dict[tuple[int, int], bool] = {}
        self._k2 = cfg.split_sigmas ** 2
        self._floor2 = cfg.split_dist_m ** 2

    def column(self, i: int) -> list[float]:
        """Point ``i``'s column: moments, chord terms, range (added to or taken from
        a piece's moments by ``zip``, which stops at the moments)."""
        return self.rows[:, i].tolist()  # type: ignore[no-any-return]

    def moments(self, lo: int, hi: int) -> Moments:
        """Sums over the points ``lo..hi``."""
        return self.moment_rows[:, lo:hi + 1].sum(axis=1).tolist()  # type: ignore[no-any-return]

    @staticmethod
    def line(m: Moments) -> tuple[float, float, float]:
        """``cos alpha, sin alpha, r`` (m) of the total-least-squares line of the
        points with moments ``m``."""
        n = m[_ONE]
        mx, my = m[_X] / n, m[_Y] / n
        cxx, cyy, cxy = m[_XX] - n * mx * mx, m[_YY] - n * my * my, m[_XY] - n * mx * my
        alpha = 0.5 * math.atan2(-2.0 * cxy, cyy - cxx)
        ca, sa = math.cos(alpha), math.sin(alpha)
        return ca, sa, mx * ca + my * sa

    def _forms(self, m: Moments) -> tuple[float, ...]:
        """The two quadratic forms of the tolerance test over the moment rows for the
        total-least-squares line of the moments ``m``: ``d^2 - split_dist_m^2`` and
        ``d^2 - split_sigmas^2 sigma_perp^2`` with ``d = x ca + y sa - rr`` and
        ``sigma_perp^2 = v ((ux ca + uy sa)^2 + MIN_COS^2)``; a point is off the
        line when both are positive."""
        ca, sa, rr = self.line(m)
        cc, cs2, ss = ca * ca, 2.0 * ca * sa, sa * sa
        cr, sr, r2 = -2.0 * ca * rr, -2.0 * sa * rr, rr * rr
        k2 = self._k2
        return (cr, sr, r2 - self._floor2, cc, cs2, ss, 0.0, 0.0, 0.0, 0.0,
                cr, sr, r2, cc, cs2, ss, -k2 * self.MIN_COS ** 2, -k2 * cc, -k2 * cs2, -k2 * ss)

    def fit_lines(self, pieces: list[tuple[int, int, Moments]]) -> list[bool]:
        """Whether the points of each piece ``lo..hi`` (moments) lie within their
        tolerance of the total-least-squares line through them, ``max(split_dist_m,
        split_sigmas *`` perpendicular sigma ``)``, all but ``OUTLIERS`` of them (a
        single stray return does not split a wall; a corner's other leg has several).

        One matrix product over the span of all the pieces (the clusters of a scan,
        the two halves of a split) rather than one a piece: numpy's calls, not the
        points, are the cost. The verdicts are kept for the merge step."""
        g0, g1 = pieces[0][0], pieces[-1][1]
        forms = np.array([self._forms(m) for _, _, m in pieces])
        excess = forms.reshape(-1, _MOMENTS) @ self.moment_rows[:, g0:g1 + 1]
        off = np.minimum(excess[0::2], excess[1::2]) > 0.0
        verdicts = []
        for row, (lo, hi, _) in zip(off, pieces, strict=True):
            ok = bool(np.count_nonzero(row[lo - g0:hi - g0 + 1]) <= self.OUTLIERS)
            self.tested[(lo, hi)] = ok
            verdicts.append(ok)
        return verdicts

    def split_point(self, i0: int, i1: int) -> int:
        """Offset from ``i0`` of the point of ``i0..i1`` farthest from the chord
        through its end points, relative to each point's noise."""
        x0, y0 = self.rows[_X:_Y + 1, i0].tolist()
        x1, y1 = self.rows[_X:_Y + 1, i1].tolist()
        ex, ey = x1 - x0, y1 - y0
        # (x - x0) ey - (y - y0) ex: distance from the chord times |chord|
        cross = np.array((ey, -ex, y0 * ex - x0 * ey)) @ self.rows[_CHORD, i0:i1 + 1]
        return int(np.abs(cross).argmax())

    def clusters(self) -> list[tuple[int, int, Moments]]:
        """Inclusive index ranges of runs of neighbouring points, with their moments."""
        rows, r, cfg = self.rows, self.r, self.cfg
        gap = rows[_X:_Y + 1, 1:] - rows[_X:_Y + 1, :-1]
        gap *= gap
        limit = cfg.break_gap_m + cfg.break_gap_frac * np.minimum(r[:-1], r[1:])
        limit *= limit
        cuts = np.flatnonzero(gap[0] + gap[1] > limit).tolist()
        n = r.shape[0]
        starts = [0, *(c + 1 for c in cuts)]
        ends = [*cuts, n - 1]
        keep = [(s, e) for s, e in zip(starts, ends, strict=True)
                if e - s + 1 >= cfg.min_points]
        if not keep:
            return []
        bounds = [i for s, e in keep for i in (s, e + 1)]
        if bounds[-1] == n:
            bounds.pop()
        sums = np.add.reduceat(self.moment_rows, bounds, axis=1)[:, ::2].T.tolist()
        return [(s, e, m) for (s, e), m in zip(keep, sums, strict=True)]

    def split_and_merge(self) -> list[tuple[int, int, Moments]]:
        """Inclusive index ranges of the pieces of every cluster after split and
        merge, with their moments."""
        out: list[tuple[int, int, Moments]] = []
        clusters = self.clusters()
        if not clusters:
            return out
        for cluster, ok in zip(clusters, self.fit_lines(clusters), strict=True):
            if ok:
                out.append(cluster)
                continue
            pieces: list[tuple[int, int, Moments]] = []
            stack = [self._split(*cluster)]
            while stack:
                halves = stack.pop()
                if not halves:
                    continue
                for half, fits in zip(halves, self.fit_lines(halves), strict=True):
                    if fits:
                        pieces.append(half)
                    else:
                        stack.append(self._split(*half))
            pieces.sort(key=lambda q: (q[0], q[1]))
            out.extend(self._merge(pieces))
        return out

    def _split(self, i0: int, i1: int, m: Moments) -> list[tuple[int, int, Moments]]:
        """The halves of a piece that is no line (split at :meth:`split_point`) that
        have ``min_points`` points, with their moments; none without an interior
        point to split at (the piece is dropped)."""
        k = self.split_point(i0, i1)
        if not 0 < k < i1 - i0:
            return []
        j = i0 + k
        # sum the shorter side, the other by difference (j is in both)
        mj = self.column(j)
        if 2 * k < i1 - i0:
            left = self.moments(i0, j)
            right = [a - b + c for a, b, c in zip(m, left, mj, strict=False)]
        else:
            right = self.moments(j, i1)
            left = [a - b + c for a, b, c in zip(m, right, mj, strict=False)]
        min_pts = self.cfg.min_points
        return [q for q in ((i0, j, left), (j, i1, right)) if q[1] - q[0] + 1 >= min_pts]

    def _merge(self, pieces: list[tuple[int, int, Moments]]) -> list[tuple[int, int, Moments]]:
        """Join neighbouring pieces (sharing their split point) whose joint fit holds."""
        if len(pieces) < 2:
            return pieces
        merged = [pieces[0]]
        for p0, p1, pm in pieces[1:]:
            q0, q1, qm = merged[-1]
            if p0 <= q1 + 1 and self.tested.get((q0, p1)) is not False:
                if p0 == q1:
                    jm = [a + b - c for a, b, c in zip(qm, pm, self.column(p0), strict=False)]
                elif p0 == q1 + 1:
                    jm = [a + b for a, b in zip(qm, pm, strict=False)]
                else:
                    jm = self.moments(q0, p1)
                if self.tested.get((q0, p1)) or self.fit_lines([(q0, p1, jm)])[0]:
                    merged[-1] = (q0, p1, jm)
                    continue
            merged.append((p0, p1, pm))
        return merged

    def _end_is_off(self, col: list[float], ca: float, sa: float, rr: float) -> bool:
        """Whether the point of column ``col`` lies farther than ``END_SIGMAS``
        perpendicular sigmas from the line ``(ca, sa, rr)``."""
        proj = col[_X] * ca + col[_Y] * sa
        d = proj - rr
        cosb = proj / col[_RANGE]
        return d * d > self.END_SIGMAS ** 2 * col[_V] * (cosb * cosb + self.MIN_COS ** 2)

    def refined_line(self, lo: int, hi: int, m: Moments) -> list[float] | None:
        """The line of the piece ``lo..hi`` (moments ``m``) after its end refinement,
        as ``alpha, r, cov (aa, ar, ra, rr), x1, y1, x2, y2, n`` (module docstring);
        None when fewer than ``min_points`` or shorter than ``min_length_m`` remain.

        The piece's end points are dropped (always the first and last: split points
        are shared with the neighbouring piece), then, while an end lies off the
        refitted line (a corner's other wall or a mixed pixel), up to
        ``MAX_END_DROP`` points at each end."""
        cfg = self.cfg
        min_pts = cfg.min_points
        if hi - lo + 1 >= min_pts + 2:
            # the end columns and their neighbours in one fetch
            end, first, last, end2 = self.rows[:, [lo, lo + 1, hi - 1, hi]].T.tolist()
            m = [a - b - c for a, b, c in zip(m, end, end2, strict=False)]
            lo, hi = lo + 1, hi - 1
        else:
            first, last = self.column(lo), self.column(hi)
        for _ in range(2 * self.MAX_END_DROP):
            if hi - lo + 1 <= min_pts:
                break
            ca, sa, rr = self.line(m)
            if self._end_is_off(first, ca, sa, rr):
                m = [a - b for a, b in zip(m, first, strict=False)]
                lo += 1
                first = self.column(lo)
            elif self._end_is_off(last, ca, sa, rr):
                m = [a - b for a, b in zip(m, last, strict=False)]
                hi -= 1
                last = self.column(hi)
            else:
                break
        if hi - lo + 1 < min_pts:
            return None
        n = m[_ONE]
        mx, my = m[_X] / n, m[_Y] / n
        sxx = m[_XX] - n * mx * mx
        syy = m[_YY] - n * my * my
        sxy = m[_XY] - n * mx * my
        alpha = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)
        rr = mx * math.cos(alpha) + my * math.sin(alpha)
        if rr < 0.0:
            rr, alpha = -rr, alpha + math.pi
        if alpha > math.pi:
            alpha -= 2.0 * math.pi
        ca, sa = math.cos(alpha), math.sin(alpha)
        # mean perpendicular variance: sigma^2 (cos^2 beta + MIN_COS^2)
        sig2 = (ca * ca * m[_VCC] + 2.0 * ca * sa * m[_VCS] + sa * sa * m[_VSS]
                + self.MIN_COS ** 2 * m[_V]) / n
        half = 0.5 * (sxx + syy)
        root = math.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
        spread = max(half + root, 1e-12)  # sum (t_i - t_mean)^2, m^2
        t_c = -mx * sa + my * ca
        var_a = sig2 / spread
        caa, car, crr = var_a, t_c * var_a, sig2 / n + t_c * t_c * var_a
        ends: list[float] = []
        for col in (first, last):
            x, y = col[_X], col[_Y]
            off = x * ca + y * sa - rr
            xe, ye = x - off * ca, y - off * sa  # the point projected on its line
            ends += (xe, ye)
            # the end point's sideways error (see the module docstring)
            sig_e = max(cfg.end_sigma_m, cfg.end_sigma_frac * col[_RANGE])
            t_e = -xe * sa + ye * ca - t_c
            ja = sig_e * t_e / spread
            jr = sig_e / n + t_c * ja
            caa += ja * ja
            car += ja * jr
            crr += jr * jr
        if math.hypot(ends[2] - ends[0], ends[3] - ends[1]) < cfg.min_length_m:
            return None
        return [alpha, rr, caa, car, car, crr, *ends, n]

    def lines(self, n_valid: int, n_invalid: int) -> LineSet:
        """Every line of the scan."""
        rows = [row for piece in self.split_and_merge()
                if (row := self.refined_line(*piece)) is not None]
        if not rows:
            return empty_lines(n_valid, n_invalid)
        out = np.array(rows)
        return LineSet(out[:, 0], out[:, 1], out[:, 2:6].reshape(-1, 2, 2), out[:, 6:10],
                       out[:, 10].astype(np.int64), n_valid, n_invalid)
