"""Today's EKF step, frozen: the line extraction and the EKF update as they were
before the bench's "extraction + update" target was met (manetd/loc before the
rewrite: numpy on every piece of the scan, a 2n x 2n batch update in Joseph form,
the health window summed anew each scan). The bench ``loc`` times it in the same
run as the robot path's step, on the same scans, for the ratio the target asks
(>= 5x); ``tests/loc/test_reference_step.py`` checks that both give the same lines,
matches and estimate. Do not edit: it is the yardstick, not code that runs.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray, Pose, wrap_angle
from manetd.loc.ekf import UpdateReport
from manetd.loc.health import ScanFigures
from manetd.loc.lines import LineSet, check_scan, empty_lines
from manetd.loc.maplines import MapLines, map_lines
from manetd.loc.params import HealthLimits, LaserModel, LineExtraction, LocParams
from manetd.worldmap import WorldMap

IntArray = npt.NDArray[np.int64]
_TWO_PI = 2.0 * math.pi


def valid_mask(ranges_m: FloatArray, laser: LaserModel) -> npt.NDArray[np.bool_]:
    """Returns usable as distances: finite and within ``[min_range_m, max_range_m]``."""
    with np.errstate(invalid="ignore"):
        return np.asarray(np.isfinite(ranges_m) & (ranges_m >= laser.min_range_m)
                          & (ranges_m <= laser.max_range_m))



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



class ReferenceHealth:
    """The health window of today's HealthMonitor (its per-scan part)."""

    def __init__(self, limits: HealthLimits) -> None:
        self._limits = limits
        self._window: deque[ScanFigures] = deque(maxlen=limits.window_scans)
        self.scans = 0
        self.scans_since_match = 0
        self.invalid_returns = 0
        self._soft_streak = 0
        self._soft_reason = ""
        self._matched_lines = 0.0
        self._mean_nis = self._unmatched = self._weak = math.nan

    def record(self, figures: ScanFigures, invalid_returns: int) -> None:
        """Add one processed scan and evaluate the window rules (4 to 6)."""
        self._window.append(figures)
        self.scans += 1
        self.invalid_returns += invalid_returns
        self.scans_since_match = 0 if figures.matched else self.scans_since_match + 1
        self._evaluate_window()

    def _evaluate_window(self) -> None:
        lim = self._limits
        win = list(self._window)
        n = len(win)
        matched = sum(f.matched for f in win)
        long_length = sum(f.long_length_m for f in win)
        long_matched = sum(f.long_matched_length_m for f in win)
        self._matched_lines = matched / n if n else 0.0
        self._mean_nis = sum(f.nis_sum for f in win) / matched if matched else math.nan
        self._unmatched = 1.0 - long_matched / long_length if long_length > 0.0 else math.nan
        self._weak = self._weak_unmatched(win)
        if matched and self._mean_nis > lim.max_mean_nis:
            soft = (f"innovations too large: mean NIS {self._mean_nis:.1f} > "
                    f"{lim.max_mean_nis:.1f}")
        elif long_length > 0.0 and self._unmatched > lim.max_unmatched_frac:
            soft = (f"{100.0 * self._unmatched:.0f} % of the long lines' length fits no wall "
                    f"(limit {100.0 * lim.max_unmatched_frac:.0f} %)")
        elif self._weak > lim.max_weak_unmatched_frac:
            soft = (f"{100.0 * self._weak:.0f} % of the lines across the weakest direction "
                    f"fit no wall (limit {100.0 * lim.max_weak_unmatched_frac:.0f} %)")
        else:
            soft = ""
        self._soft_streak = self._soft_streak + 1 if soft and n else 0
        self._soft_reason = soft

    def _weak_unmatched(self, win: list[ScanFigures]) -> float:
        """Rule 6's unmatched share (nan when too little line is seen across)."""
        if not win:
            return math.nan
        ia = np.array([f.info_all for f in win]).sum(axis=0)
        im = np.array([f.info_matched for f in win]).sum(axis=0)
        w, v = np.linalg.eigh(np.array([[im[0], im[1]], [im[1], im[2]]]))
        u = v[:, 0]
        across_all = float(u[0] * u[0] * ia[0] + 2.0 * u[0] * u[1] * ia[1] + u[1] * u[1] * ia[2])
        if across_all * self._limits.min_weak_sigma_m ** 2 < 1.0:
            return math.nan
        return max(0.0, 1.0 - float(w[0]) / across_all)



class ReferenceEkf:
    """Today's LineEkf.update: state ``x`` (3,), ``P`` (3, 3) numpy, from a pose."""

    def __init__(self, world_map: WorldMap, initial: Pose, params: LocParams) -> None:
        self.params = params
        self.map_lines: MapLines = map_lines(world_map)
        self._health = ReferenceHealth(params.health)
        sxy, sth = params.initial_sigma_xy_m, params.initial_sigma_theta_rad
        self._x = np.array([initial.x_m, initial.y_m, wrap_angle(initial.theta_rad)])
        self._P = np.diag([sxy * sxy, sxy * sxy, sth * sth])
        self._fused_at = None
        self.last_report: UpdateReport | None = None

    @property
    def pose(self) -> Pose:
        return Pose(float(self._x[0]), float(self._x[1]), float(self._x[2]))

    @property
    def covariance(self) -> FloatArray:
        return self._P.copy()

    def update(self, ranges_m: object, angles_rad: object) -> UpdateReport:
        lines = extract_lines(ranges_m, angles_rad, self.params.laser, self.params.lines)
        return self.update_lines(lines)

    def update_lines(self, lines: LineSet) -> UpdateReport:
        """Correct the estimate with lines already extracted from a scan."""
        k = len(lines)
        pred = self._predicted()
        best, nis = self._associate(lines, *pred)
        obs = np.flatnonzero(best >= 0)
        walls = best[obs]
        corr_m = corr_rad = 0.0
        fused = bool(obs.shape[0]) and self._fuse_now()
        if fused:
            corr_m, corr_rad = self._correct(lines, obs, walls, *pred)
            self._fused_at = (float(self._x[0]), float(self._x[1]), float(self._x[2]))
        length = lines.length_m
        long_mask = length >= self.params.health.long_line_m
        matched_nis = nis[obs]
        info_all, info_matched = self._direction_info(lines, best >= 0)
        figures = ScanFigures(
            lines=k, matched=int(obs.shape[0]), nis_sum=float(matched_nis.sum()),
            info_all=info_all, info_matched=info_matched,
            long_length_m=float(length[long_mask].sum()),
            long_matched_length_m=float(length[long_mask & (best >= 0)].sum()))
        self._health.record(figures, lines.invalid_returns)
        report = UpdateReport(
            lines=k, matched=int(obs.shape[0]), rejected=k - int(obs.shape[0]),
            valid_returns=lines.valid_returns, invalid_returns=lines.invalid_returns,
            mean_nis=float(matched_nis.mean()) if obs.shape[0] else math.nan,
            max_nis=float(matched_nis.max()) if obs.shape[0] else math.nan,
            correction_m=corr_m, correction_rad=corr_rad,
            walls=tuple(self.map_lines.wall_index[walls].tolist()), fused=fused)
        self.last_report = report
        return report

    def _fuse_now(self) -> bool:
        """Whether to fuse this scan's pairs: the estimate moved away from where the
        last scan was fused (net, so jitter on the spot stays at rest), or the
        covariance is still above the at-rest floor."""
        st = self.params.still
        if self._fused_at is None:
            return True
        x0, y0, th0 = self._fused_at
        x, y, th = self._x.tolist()
        if (math.hypot(x - x0, y - y0) >= st.min_travel_m
                or abs(wrap_angle(th - th0)) >= st.min_turn_rad):
            return True
        return bool(self._largest_position_variance() > st.sigma_xy_m ** 2
                    or self._P[2, 2] > st.sigma_theta_rad ** 2)

    def _largest_position_variance(self) -> float:
        """Largest eigenvalue (m^2) of the position covariance (closed form, 2 x 2)."""
        p = self._P
        tr, det = p[0, 0] + p[1, 1], p[0, 0] * p[1, 1] - p[0, 1] * p[1, 0]
        return float(0.5 * tr + math.sqrt(max(0.25 * tr * tr - det, 0.0)))

    def _direction_info(self, lines: LineSet,
                        matched: npt.NDArray[np.bool_]) -> tuple[tuple[float, float, float],
                                                                 tuple[float, float, float]]:
        """Position information ``sum n n^T / var(r)`` as ``(xx, xy, yy)`` (1/m^2) over
        all and over the matched lines whose direction is known to
        ``health.weak_max_sigma_alpha_rad``, ``n`` the world normal of each line
        (health rule 6)."""
        phi = lines.alpha_rad + (float(self._x[2]) + self.params.laser.mount_theta_rad)
        c, s = np.cos(phi), np.sin(phi)
        w = 1.0 / (lines.cov[:, 1, 1] + self.params.matching.map_sigma_r_m ** 2)
        # lines of uncertain direction (short, far) do not say which way they constrain
        w = np.where(lines.cov[:, 0, 0] <= self.params.health.weak_max_sigma_alpha_rad ** 2,
                     w, 0.0)
        terms = np.stack((w * c * c, w * c * s, w * s * s))
        a = terms.sum(axis=1).tolist()
        m = terms[:, matched].sum(axis=1).tolist()
        return (a[0], a[1], a[2]), (m[0], m[1], m[2])

    def _sensor_pose(self) -> tuple[float, float, float, float, float]:
        """Laser pose ``x_s, y_s, theta_s`` in the world and ``d x_s / d theta``,
        ``d y_s / d theta``."""
        lz = self.params.laser
        x, y, th = self._x.tolist()
        c, s = math.cos(th), math.sin(th)
        xs = x + c * lz.mount_x_m - s * lz.mount_y_m
        ys = y + s * lz.mount_x_m + c * lz.mount_y_m
        return xs, ys, th + lz.mount_theta_rad, -s * lz.mount_x_m - c * lz.mount_y_m, \
            c * lz.mount_x_m - s * lz.mount_y_m

    def _predicted(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Every map line in the laser frame: ``alpha`` (w,) rad, ``r`` (w,) m and the row
        ``d r / d (x, y, theta)`` (w, 3) of the Jacobian; the alpha row is always
        ``(0, 0, -1)``."""
        ml = self.map_lines
        xs, ys, ths, dxs, dys = self._sensor_pose()
        ca, sa = ml.cos_alpha, ml.sin_alpha
        r = ml.r_m - (xs * ca + ys * sa)
        flip = r < 0.0
        sign = np.where(flip, -1.0, 1.0)
        alpha = ml.alpha_rad - ths + np.where(flip, math.pi, 0.0)
        alpha = np.mod(alpha + math.pi, _TWO_PI) - math.pi
        hr = np.empty((r.shape[0], 3))
        hr[:, 0] = -sign * ca
        hr[:, 1] = -sign * sa
        hr[:, 2] = -sign * (ca * dxs + sa * dys)
        return alpha, np.abs(r), hr

    def _measurement_cov(self, lines: LineSet) -> FloatArray:
        """(k, 2, 2) covariance of each line plus the map's own error."""
        m = self.params.matching
        R = lines.cov.copy()
        R[:, 0, 0] += m.map_sigma_alpha_rad ** 2
        R[:, 1, 1] += m.map_sigma_r_m ** 2
        return R

    def _associate(self, lines: LineSet, alpha_p: FloatArray, r_p: FloatArray,
                   hr: FloatArray) -> tuple[npt.NDArray[np.int64], FloatArray]:
        """Best wall row for each line (-1: none within the gate) and its NIS."""
        k, m = len(lines), len(self.map_lines)
        if k == 0 or m == 0:
            return np.full(k, -1, dtype=np.int64), np.full(k, math.nan)
        P = self._P
        va = lines.alpha_rad[:, None] - alpha_p[None, :]
        va = np.mod(va + math.pi, _TWO_PI) - math.pi
        vr = lines.r_m[:, None] - r_p[None, :]
        R = self._measurement_cov(lines)
        # S = H P H^T + R with H = [[0, 0, -1], hr]
        a = P[2, 2] + R[:, 0, 0][:, None]
        b = -(hr @ P[:, 2])[None, :] + R[:, 0, 1][:, None]
        d = ((hr @ P) * hr).sum(axis=1)[None, :] + R[:, 1, 1][:, None]
        det = a * d - b * b
        with np.errstate(divide="ignore", invalid="ignore"):
            d2 = (d * va * va - 2.0 * b * va * vr + a * vr * vr) / det
        ok = (det > 0.0) & (d2 < self.params.matching.gate_chi2) & self._overlaps(lines)
        d2m = np.where(ok, d2, np.inf)
        best = np.argmin(d2m, axis=1)
        nis = d2m[np.arange(k), best]
        found = np.isfinite(nis)
        return np.where(found, best, -1).astype(np.int64), np.where(found, nis, math.nan)

    def _overlaps(self, lines: LineSet) -> npt.NDArray[np.bool_]:
        """(k, w): whether each extracted segment, placed in the world with the current
        estimate, overlaps each wall's extent by at least half its length."""
        ml = self.map_lines
        xs, ys, ths, _, _ = self._sensor_pose()
        c, s = math.cos(ths), math.sin(ths)
        e = lines.ends
        ux, uy = ml.direction[:, 0], ml.direction[:, 1]
        # along-wall coordinate t = (p_world - start) . u, p_world = sensor + Rot p
        base = (xs - ml.start[:, 0]) * ux + (ys - ml.start[:, 1]) * uy  # (m,)
        gx, gy = c * ux + s * uy, -s * ux + c * uy  # u in the laser frame, (m,)
        t1 = base[None, :] + e[:, 0:1] * gx[None, :] + e[:, 1:2] * gy[None, :]
        t2 = base[None, :] + e[:, 2:3] * gx[None, :] + e[:, 3:4] * gy[None, :]
        lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
        big = self._largest_position_variance()
        margin = self.params.matching.overlap_margin_m + 3.0 * math.sqrt(max(big, 0.0))
        inter = np.minimum(hi, ml.length_m[None, :] + margin) - np.maximum(lo, -margin)
        return np.asarray(inter >= 0.5 * (hi - lo))

    def _correct(self, lines: LineSet, obs: npt.NDArray[np.int64],
                 walls: npt.NDArray[np.int64], alpha_p: FloatArray, r_p: FloatArray,
                 hr: FloatArray) -> tuple[float, float]:
        """One batch update with the pairs (line ``obs[i]``, wall row ``walls[i]``)."""
        n = obs.shape[0]
        v = np.empty(2 * n)
        v[0::2] = np.mod(lines.alpha_rad[obs] - alpha_p[walls] + math.pi, _TWO_PI) - math.pi
        v[1::2] = lines.r_m[obs] - r_p[walls]
        H = np.zeros((2 * n, 3))
        H[0::2, 2] = -1.0
        H[1::2] = hr[walls]
        Rb = self._measurement_cov(lines)[obs]
        R = np.zeros((2 * n, 2 * n))
        i = np.arange(n)
        R[2 * i, 2 * i] = Rb[:, 0, 0]
        R[2 * i, 2 * i + 1] = Rb[:, 0, 1]
        R[2 * i + 1, 2 * i] = Rb[:, 1, 0]
        R[2 * i + 1, 2 * i + 1] = Rb[:, 1, 1]
        P = self._P
        PHt = P @ H.T
        S = H @ PHt + R
        K = np.linalg.solve(S, PHt.T).T
        dx = K @ v
        self._x += dx
        self._x[2] = wrap_angle(float(self._x[2]))
        IKH = np.eye(3) - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        self._P = 0.5 * (P + P.T)
        return math.hypot(float(dx[0]), float(dx[1])), abs(float(dx[2]))

