"""Extended Kalman filter on a known map of walls: odometry prediction, laser line
update (m, rad, world frame).

State ``(x, y, theta)`` of the robot in the world frame, covariance ``P`` (3x3).

- :meth:`LineEkf.predict` / :meth:`LineEkf.predict_delta`: compose the odometry
  increment, ``P <- F P F^T + G Q G^T`` with ``Q`` from
  :func:`manetd.loc.odometry.delta_covariance`.
- :meth:`LineEkf.update`: extract lines from the scan (:mod:`manetd.loc.lines`),
  predict every map wall ``(alpha_w, r_w)`` in the laser frame::

      alpha = alpha_w - theta_s,  r = r_w - (x_s cos alpha_w + y_s sin alpha_w)

  (``x_s, y_s, theta_s``: laser pose in the world; a negative ``r`` flips the line),
  pair each extracted line with the wall of smallest Mahalanobis distance
  ``d^2 = v^T S^-1 v`` below the chi-square gate whose extent the segment overlaps,
  and apply all pairs in one update (Joseph form). A scan with no pair leaves the
  estimate to odometry; :meth:`LineEkf.health` says so. A scan taken at rest (less
  travel and turn since the last fused scan than ``params.still`` says) is paired
  but fused only while the covariance is above ``params.still``'s floor (see
  :class:`manetd.loc.params.StillUpdate`).

Typical use from a simulator or daemon loop::

    ekf = LineEkf(world_map, Pose(1.0, 1.0, 0.0), LocParams())
    ekf.predict(d_left_m, d_right_m, axle_m)      # every odometry reading
    report = ekf.update(ranges_m, angles_rad)     # every laser scan
    pose, cov, health = ekf.pose, ekf.covariance, ekf.health()
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray, Pose, wrap_angle
from manetd.loc.errors import LocInputError
from manetd.loc.health import HealthMonitor, LocHealth, ScanFigures
from manetd.loc.lines import LineSet, extract_lines
from manetd.loc.maplines import MapLines, map_lines
from manetd.loc.odometry import OdometryDelta, delta_covariance, delta_from_wheels
from manetd.loc.params import LocParams
from manetd.worldmap import WorldMap

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class UpdateReport:
    """What one scan did: ``lines`` extracted, ``matched`` to walls, ``rejected`` (no
    wall within the gate), ``valid_returns`` / ``invalid_returns`` of the scan,
    ``mean_nis`` / ``max_nis`` of the matched lines before the update (nan without a
    match), ``correction_m`` / ``correction_rad`` the change of position (m) and
    heading (rad) the update made, ``walls`` the map wall index of each match."""

    lines: int
    matched: int
    rejected: int
    valid_returns: int
    invalid_returns: int
    mean_nis: float
    max_nis: float
    correction_m: float
    correction_rad: float
    walls: tuple[int, ...]
    fused: bool = True
    """Whether the pairs corrected the estimate (False: none, or a scan at rest with
    the covariance already at ``params.still``'s floor)."""


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise LocInputError(f"{name} is not a number: {value!r}") from exc
    if not math.isfinite(v):
        raise LocInputError(f"{name} must be finite, got {v}")
    return v


class LineEkf:
    """Line-feature EKF localization of one robot on ``world_map``.

    ``initial`` is the starting pose; ``initial_cov`` (3x3) its covariance, by default
    diagonal from ``params.initial_sigma_xy_m`` and ``params.initial_sigma_theta_rad``.
    ``extractor(ranges_m, angles_rad)`` turns a scan into lines: by default
    :func:`manetd.loc.lines.extract_lines` with the params (the simulator may pass
    a compiled equivalent, :class:`manetd.sim.lines_kernel.LineKernel`).
    """

    def __init__(self, world_map: WorldMap, initial: Pose, params: LocParams | None = None,
                 initial_cov: FloatArray | None = None,
                 extractor: Callable[[object, object], LineSet] | None = None) -> None:
        self.params = params if params is not None else LocParams()
        self._extract = extractor if extractor is not None else self._numpy_lines
        self.map_lines: MapLines = map_lines(world_map)
        self._health = HealthMonitor(self.params.health)
        self._x = np.zeros(3)
        self._P = np.zeros((3, 3))
        self.last_report: UpdateReport | None = None
        self.reset(initial, initial_cov)

    # -- state ------------------------------------------------------------------------

    @property
    def pose(self) -> Pose:
        """Estimated pose (m, m, rad)."""
        return Pose(float(self._x[0]), float(self._x[1]), float(self._x[2]))

    @property
    def covariance(self) -> FloatArray:
        """Covariance (3x3) of ``(x, y, theta)``: m^2, m rad, rad^2 (a copy)."""
        return self._P.copy()

    def reset(self, pose: Pose, cov: FloatArray | None = None) -> None:
        """Restart from ``pose`` with covariance ``cov`` (default from the params)."""
        vals = [_finite("pose.x_m", pose.x_m), _finite("pose.y_m", pose.y_m),
                _finite("pose.theta_rad", pose.theta_rad)]
        if cov is None:
            sxy, sth = self.params.initial_sigma_xy_m, self.params.initial_sigma_theta_rad
            p = np.diag([sxy * sxy, sxy * sxy, sth * sth])
        else:
            p = np.array(cov, dtype=np.float64)
            if p.shape != (3, 3) or not np.all(np.isfinite(p)):
                raise LocInputError(f"initial covariance must be a finite 3x3, got {p.shape}")
            p = 0.5 * (p + p.T)
            if np.linalg.eigvalsh(p)[0] <= 0.0:
                raise LocInputError("initial covariance must be positive definite")
        self._x = np.array([vals[0], vals[1], wrap_angle(vals[2])])
        self._P = p
        self._fused_at: tuple[float, float, float] | None = None  # the first scan is fused
        self._health.restart()

    def health(self) -> LocHealth:
        """Health figures and verdict (see :mod:`manetd.loc.health`)."""
        return self._health.health(self._P)

    # -- prediction -------------------------------------------------------------------

    def predict(self, d_left_m: float, d_right_m: float, axle_m: float) -> None:
        """Odometry step from wheel travels (m) since the last call on an axle of
        ``axle_m`` (m)."""
        try:
            dl, dr = _finite("d_left_m", d_left_m), _finite("d_right_m", d_right_m)
            ax = _finite("axle_m", axle_m)
            if ax <= 0.0:
                raise LocInputError(f"axle_m must be > 0 m, got {ax}")
        except LocInputError:
            self._health.record_bad_input()
            raise
        self._predict(delta_from_wheels(dl, dr, ax), ax)

    def predict_delta(self, dx_m: float, dy_m: float, dtheta_rad: float) -> None:
        """Odometry step from a displacement ``(dx_m, dy_m)`` (m) and rotation
        ``dtheta_rad`` (rad) in the robot frame at the previous pose."""
        try:
            d = OdometryDelta(_finite("dx_m", dx_m), _finite("dy_m", dy_m),
                              _finite("dtheta_rad", dtheta_rad))
        except LocInputError:
            self._health.record_bad_input()
            raise
        self._predict(d)

    def _predict(self, d: OdometryDelta, axle_m: float | None = None) -> None:
        th = self._x[2]
        c, s = math.cos(th), math.sin(th)
        self._x[0] += c * d.dx_m - s * d.dy_m
        self._x[1] += s * d.dx_m + c * d.dy_m
        self._x[2] = wrap_angle(th + d.dtheta_rad)
        F = np.array([[1.0, 0.0, -s * d.dx_m - c * d.dy_m],
                      [0.0, 1.0, c * d.dx_m - s * d.dy_m],
                      [0.0, 0.0, 1.0]])
        G = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        P = F @ self._P @ F.T + G @ delta_covariance(d, self.params.odometry, axle_m) @ G.T
        self._P = 0.5 * (P + P.T)

    # -- update -----------------------------------------------------------------------

    def update(self, ranges_m: object, angles_rad: object) -> UpdateReport:
        """Correct the estimate with one scan: ``ranges_m`` (n,) in m at ``angles_rad``
        (n,) in rad, laser frame, increasing. Invalid returns (not finite, error codes
        below ``laser.min_range_m``, beyond ``laser.max_range_m``) are skipped; a
        malformed scan raises :class:`LocInputError` and changes nothing."""
        try:
            lines = self._extract(ranges_m, angles_rad)
        except LocInputError:
            self._health.record_bad_input()
            raise
        return self.update_lines(lines)

    def _numpy_lines(self, ranges_m: object, angles_rad: object) -> LineSet:
        return extract_lines(ranges_m, angles_rad, self.params.laser, self.params.lines)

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
