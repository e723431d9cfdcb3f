"""Extended Kalman filter on a known map of walls: odometry prediction, laser line
update (m, rad, world frame).

State ``(x, y, theta)`` of the robot in the world frame, covariance ``P`` (3x3).

- :meth:`LineEkf.predict` / :meth:`LineEkf.predict_delta`: compose the odometry
  increment, ``P <- F P F^T + G Q G^T`` with ``Q`` from
  :func:`manetd.loc.odometry.delta_covariance`.
- :meth:`LineEkf.update`: extract lines from the scan (:mod:`manetd.loc.lines`),
  pair each with the map wall of smallest Mahalanobis distance below the chi-square
  gate whose extent the segment overlaps (:mod:`manetd.loc.matching`), and apply
  all pairs in one update (information form, the same as the Kalman form for a
  batch). A scan with no pair leaves the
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

from manetd.geometry import FloatArray, Pose, wrap_angle
from manetd.loc.errors import LocInputError
from manetd.loc.health import HealthMonitor, LocHealth, ScanFigures
from manetd.loc.lines import LineExtractor, LineSet
from manetd.loc.maplines import MapLines, map_lines
from manetd.loc.matching import Matcher, Pair, associate
from manetd.loc.odometry import OdometryDelta, delta_covariance_terms, delta_from_wheels
from manetd.loc.params import LocParams
from manetd.loc.smallmat import inverse_sym3, largest_eigenvalue_2x2
from manetd.worldmap import WorldMap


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
    ``extractor(ranges_m, angles_rad)`` turns a scan into lines: by default a
    :class:`manetd.loc.lines.LineExtractor` with the params; ``matcher`` pairs them
    with the walls: by default :func:`manetd.loc.matching.associate` (the simulator
    passes compiled equivalents of both, :mod:`manetd.sim.lines_kernel` and
    :mod:`manetd.sim.matching_kernel`).
    """

    def __init__(self, world_map: WorldMap, initial: Pose, params: LocParams | None = None,
                 initial_cov: FloatArray | None = None,
                 extractor: Callable[[object, object], LineSet] | None = None,
                 matcher: Matcher | None = None) -> None:
        self.params = params if params is not None else LocParams()
        self._match = matcher if matcher is not None else associate
        self._extract = extractor if extractor is not None else LineExtractor(
            self.params.laser, self.params.lines)
        self.map_lines: MapLines = map_lines(world_map)
        self._wall_index: list[int] = self.map_lines.wall_index.tolist()
        self._health = HealthMonitor(self.params.health)
        # state as plain floats: the 3-vector and 3x3 algebra costs less than numpy's
        # calls (bench loc, "extraction + update")
        self._x = [0.0, 0.0, 0.0]
        self._P = [[0.0] * 3 for _ in range(3)]
        self.last_report: UpdateReport | None = None
        self.reset(initial, initial_cov)

    # -- state ------------------------------------------------------------------------

    @property
    def pose(self) -> Pose:
        """Estimated pose (m, m, rad)."""
        return Pose(self._x[0], self._x[1], self._x[2])

    @property
    def covariance(self) -> FloatArray:
        """Covariance (3x3) of ``(x, y, theta)``: m^2, m rad, rad^2 (a copy)."""
        return np.array(self._P)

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
        self._x = [vals[0], vals[1], wrap_angle(vals[2])]
        self._P = p.tolist()
        self._fused_at: tuple[float, float, float] | None = None  # the first scan is fused
        self._health.restart()

    def health(self) -> LocHealth:
        """Health figures and verdict (see :mod:`manetd.loc.health`)."""
        return self._health.health(np.array(self._P))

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
        x, y, th = self._x
        c, s = math.cos(th), math.sin(th)
        self._x = [x + c * d.dx_m - s * d.dy_m, y + s * d.dx_m + c * d.dy_m,
                   wrap_angle(th + d.dtheta_rad)]
        # P <- F P F^T + G Q G^T, F = I + f e_theta^T, G = rotation by theta in (x, y)
        f0, f1 = -s * d.dx_m - c * d.dy_m, c * d.dx_m - s * d.dy_m
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = self._P
        a0, a1 = p02 + f0 * p22, p12 + f1 * p22  # (F P)[i][2]
        q00, q01, q02, q11, q12, q22 = delta_covariance_terms(d, self.params.odometry, axle_m)
        g00 = c * c * q00 - 2.0 * c * s * q01 + s * s * q11
        g01 = c * s * (q00 - q11) + (c * c - s * s) * q01
        g11 = s * s * q00 + 2.0 * c * s * q01 + c * c * q11
        g02, g12 = c * q02 - s * q12, s * q02 + c * q12
        n00 = p00 + 2.0 * f0 * p02 + f0 * f0 * p22 + g00
        n01 = p01 + f0 * p12 + f1 * p02 + f0 * f1 * p22 + g01
        n11 = p11 + 2.0 * f1 * p12 + f1 * f1 * p22 + g11
        n02, n12, n22 = a0 + g02, a1 + g12, p22 + q22
        self._P = [[n00, n01, n02], [n01, n11, n12], [n02, n12, n22]]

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

    def update_lines(self, lines: LineSet) -> UpdateReport:
        """Correct the estimate with lines already extracted from a scan."""
        k = len(lines)
        found = self._match(lines, self.map_lines, self._x, self._P, self.params)
        best, nis, pairs = found.best, found.nis, found.pairs
        matched = [i for i in range(k) if best[i] >= 0]
        corr_m = corr_rad = 0.0
        fused = bool(matched) and self._fuse_now()
        if fused:
            corr_m, corr_rad = self._correct(pairs)
            self._fused_at = (self._x[0], self._x[1], self._x[2])
        matched_nis = [nis[i] for i in matched]
        info_all, info_matched = self._direction_info(lines, best)
        long_m = self.params.health.long_line_m
        long_length = long_matched = 0.0
        for (x1, y1, x2, y2), b in zip(lines.ends.tolist(), best, strict=True):
            length = math.hypot(x2 - x1, y2 - y1)
            if length >= long_m:
                long_length += length
                long_matched += length if b >= 0 else 0.0
        figures = ScanFigures(
            lines=k, matched=len(matched), nis_sum=math.fsum(matched_nis),
            info_all=info_all, info_matched=info_matched,
            long_length_m=long_length, long_matched_length_m=long_matched)
        self._health.record(figures, lines.invalid_returns)
        wall_index = self._wall_index
        report = UpdateReport(
            lines=k, matched=len(matched), rejected=k - len(matched),
            valid_returns=lines.valid_returns, invalid_returns=lines.invalid_returns,
            mean_nis=math.fsum(matched_nis) / len(matched) if matched else math.nan,
            max_nis=max(matched_nis) if matched else math.nan,
            correction_m=corr_m, correction_rad=corr_rad,
            walls=tuple(wall_index[best[i]] for i in matched), fused=fused)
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
        x, y, th = self._x
        if (math.hypot(x - x0, y - y0) >= st.min_travel_m
                or abs(wrap_angle(th - th0)) >= st.min_turn_rad):
            return True
        return bool(self._largest_position_variance() > st.sigma_xy_m ** 2
                    or self._P[2][2] > st.sigma_theta_rad ** 2)

    def _largest_position_variance(self) -> float:
        """Largest eigenvalue (m^2) of the position covariance (closed form, 2 x 2)."""
        (p00, p01, _), (_, p11, _), _ = self._P
        return largest_eigenvalue_2x2(p00, p01, p11)

    def _direction_info(self, lines: LineSet,
                        best: list[int]) -> tuple[tuple[float, float, float],
                                                  tuple[float, float, float]]:
        """Position information ``sum n n^T / var(r)`` as ``(xx, xy, yy)`` (1/m^2) over
        all and over the matched lines whose direction is known to
        ``health.weak_max_sigma_alpha_rad``, ``n`` the world normal of each line
        (health rule 6)."""
        turn = self._x[2] + self.params.laser.mount_theta_rad
        map_var_r = self.params.matching.map_sigma_r_m ** 2
        max_var_a = self.params.health.weak_max_sigma_alpha_rad ** 2
        axx = axy = ayy = mxx = mxy = myy = 0.0
        for alpha, ((var_a, _), (_, var_r)), b in zip(lines.alpha_rad.tolist(),
                                                      lines.cov.tolist(), best, strict=True):
            # lines of uncertain direction (short, far) do not say which way they constrain
            if var_a > max_var_a:
                continue
            c, s = math.cos(alpha + turn), math.sin(alpha + turn)
            w = 1.0 / (var_r + map_var_r)
            txx, txy, tyy = w * c * c, w * c * s, w * s * s
            axx, axy, ayy = axx + txx, axy + txy, ayy + tyy
            if b >= 0:
                mxx, mxy, myy = mxx + txx, mxy + txy, myy + tyy
        return (axx, axy, ayy), (mxx, mxy, myy)

    def _correct(self, pairs: list[Pair]) -> tuple[float, float]:
        """One batch update with all pairs, in information form (the same as the
        Kalman form for a batch; 3 x 3 algebra, plain floats)::

            P+ = (P^-1 + sum H_i^T R_i^-1 H_i)^-1,  dx = P+ sum H_i^T R_i^-1 v_i
        """
        y00, y01, y02, y11, y12, y22 = inverse_sym3(self._P)
        z0 = z1 = z2 = 0.0
        for p in pairs:
            h0, h1, h2 = p.h
            det = p.raa * p.rrr - p.rar * p.rar
            # R^-1 = [[ia, ib], [ib, ir]]; H rows e = (0, 0, -1) and h
            ia, ib, ir = p.rrr / det, -p.rar / det, p.raa / det
            y00 += ir * h0 * h0
            y01 += ir * h0 * h1
            y11 += ir * h1 * h1
            y02 += ir * h0 * h2 - ib * h0
            y12 += ir * h1 * h2 - ib * h1
            y22 += ir * h2 * h2 - 2.0 * ib * h2 + ia
            # H^T R^-1 v = e (ia va + ib vr) + h (ib va + ir vr)
            zh = ib * p.va + ir * p.vr
            z0 += zh * h0
            z1 += zh * h1
            z2 += zh * h2 - (ia * p.va + ib * p.vr)
        n00, n01, n02, n11, n12, n22 = inverse_sym3(
            [[y00, y01, y02], [y01, y11, y12], [y02, y12, y22]])
        dx = n00 * z0 + n01 * z1 + n02 * z2
        dy = n01 * z0 + n11 * z1 + n12 * z2
        dth = n02 * z0 + n12 * z1 + n22 * z2
        x, y, th = self._x
        self._x = [x + dx, y + dy, wrap_angle(th + dth)]
        self._P = [[n00, n01, n02], [n01, n11, n12], [n02, n12, n22]]
        return math.hypot(dx, dy), abs(dth)

