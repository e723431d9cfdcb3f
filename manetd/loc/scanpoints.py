"""One scan's valid points as moments, and split-and-merge over them
(:mod:`manetd.loc.lines` for the steps and the covariances).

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

import numpy as np

from manetd.geometry import FloatArray
from manetd.loc.params import LaserModel, LineExtraction

# rows of a point's column in ScanPoints.rows: its moments (their sums over a piece are
# the piece's Moments), p / lim for the chord distance (p = x, y, 1), its range
_X, _Y, _ONE, _XX, _XY, _YY, _V, _VCC, _VCS, _VSS = range(10)
_MOMENTS = 10
_CHORD = slice(10, 13)
_RANGE = 13
Moments = list[float]
"""A piece's sums of ``x, y, 1, x^2, x y, y^2, v, v ux^2, v ux uy, v uy^2`` over its
points (m, m^2; ``v`` the range variance, m^2)."""
Piece = tuple[int, int, Moments]
"""A piece of the scan: its first and last point (inclusive) and its moments."""


class ScanPoints:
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
        self._end_k2 = self.END_SIGMAS ** 2
        self._min_cos2 = self.MIN_COS ** 2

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
        flat: list[float] = []
        for _, _, m in pieces:
            flat += self._forms(m)
        # fromiter of a flat list: np.array of nested tuples costs ~2 us more a call
        forms = np.fromiter(flat, np.float64, len(flat)).reshape(-1, _MOMENTS)
        excess = forms @ self.moment_rows[:, g0:g1 + 1]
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
        return d * d > self._end_k2 * col[_V] * (cosb * cosb + self._min_cos2)

    def refined_lines(self, pieces: list[Piece]) -> list[float]:
        """The line of each piece ``lo..hi`` (moments ``m``) after its end refinement,
        as ``alpha, r, cov (aa, ar, ra, rr), x1, y1, x2, y2, n`` (module docstring),
        one after the other in one list (for one ``fromiter``); none for a piece of
        fewer than ``min_points`` or shorter than ``min_length_m`` after it.

        A piece's end points are dropped (always the first and last: split points
        are shared with the neighbouring piece), then, while an end lies off the
        refitted line (a corner's other wall or a mixed pixel), up to
        ``2 MAX_END_DROP`` points at its ends. The end columns of every piece and
        their neighbours come in one fetch (bench ``loc``: a fetch is a few numpy
        calls, the refinement of a line a few dozen float operations)."""
        ends = self.rows[:, [i for lo, hi, _ in pieces for i in (lo, lo + 1, hi - 1, hi)]]
        cols = ends.T.tolist()
        out: list[float] = []
        for j, (lo, hi, m) in enumerate(pieces):
            trimmed = self._trimmed(lo, hi, m, cols[4 * j:4 * j + 4])
            if trimmed is not None and (row := self._fitted(*trimmed)) is not None:
                out += row
        return out

    def _trimmed(self, lo: int, hi: int, m: Moments, cols: list[list[float]]
                 ) -> tuple[Moments, list[float], list[float]] | None:
        """The piece ``lo..hi`` (moments ``m``; ``cols``: the columns of its points
        ``lo, lo + 1, hi - 1, hi``) after :meth:`refined_lines`' end refinement: its
        moments and its first and last points' columns; None when fewer than
        ``min_points`` remain."""
        min_pts = self.cfg.min_points
        end, first, last, end2 = cols
        if hi - lo + 1 >= min_pts + 2:
            m = [a - b - c for a, b, c in zip(m, end, end2, strict=False)]
            lo, hi = lo + 1, hi - 1
        else:
            first, last = end, end2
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
        return m, first, last

    def _fitted(self, m: Moments, first: list[float], last: list[float]) -> list[float] | None:
        """The row of :meth:`refined_lines` for the trimmed piece of moments ``m`` and end
        columns ``first``, ``last``; None when shorter than ``min_length_m``."""
        cfg = self.cfg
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
