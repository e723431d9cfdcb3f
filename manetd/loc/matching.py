"""Pairing a scan's lines with the map's walls (the EKF's data association; m, rad).

Every map wall ``(alpha_w, r_w)`` is predicted in the laser frame::

    alpha = alpha_w - theta_s,  r = r_w - (x_s cos alpha_w + y_s sin alpha_w)

(``x_s, y_s, theta_s``: laser pose in the world; a negative ``r`` flips the line,
``alpha + pi``), with the row ``h = d r / d (x, y, theta)`` of the Jacobian (the
alpha row is always ``(0, 0, -1)``). Each extracted line is paired with the wall of
least Mahalanobis distance ``d^2 = v^T S^-1 v``, ``v`` the innovation ``(alpha, r)``
and ``S = H P H^T + R`` (``R`` the line's covariance plus the map's own error,
``params.matching``), below the chi-square gate ``gate_chi2`` and whose extent the
segment, placed with the estimate, overlaps by at least half its length (margin
``overlap_margin_m`` plus three position sigmas).

:func:`associate` is the robot path's numpy code: one array operation over every
(line, wall) pair, as numpy's calls, not the pairs, are the cost (bench ``loc``).
The simulator may pass a compiled equivalent to :class:`manetd.loc.ekf.LineEkf`
(``matcher``, :mod:`manetd.sim.matching_kernel`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manetd.loc.lines import LineSet
from manetd.loc.maplines import MapLines
from manetd.loc.params import LaserModel, LocParams
from manetd.loc.smallmat import largest_eigenvalue_2x2

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class Pair:
    """One line paired with a wall: innovation ``va`` (rad, wrapped to [-pi, pi]),
    ``vr`` (m), the Jacobian row ``h`` of ``r`` (1, 1, m) and the measurement
    covariance ``raa, rar, rrr`` (rad^2, rad m, m^2)."""

    va: float
    vr: float
    h: tuple[float, float, float]
    raa: float
    rar: float
    rrr: float


@dataclass(frozen=True, slots=True)
class Association:
    """``best`` wall row of each line (-1: none), its ``nis`` (``d^2``; nan without a
    wall) and the ``pairs`` of the matched lines in line order."""

    best: list[int]
    nis: list[float]
    pairs: list[Pair]


Matcher = Callable[[LineSet, MapLines, list[float], list[list[float]], LocParams], Association]
"""``matcher(lines, walls, x, P, params)``: :func:`associate` or an equivalent."""


def sensor_pose(x: list[float], laser: LaserModel) -> tuple[float, float, float, float, float]:
    """Laser pose ``x_s, y_s, theta_s`` in the world for the robot pose ``x`` (m, m,
    rad) and ``d x_s / d theta``, ``d y_s / d theta`` (m)."""
    c, s = math.cos(x[2]), math.sin(x[2])
    mx, my = laser.mount_x_m, laser.mount_y_m
    return (x[0] + c * mx - s * my, x[1] + s * mx + c * my, x[2] + laser.mount_theta_rad,
            -s * mx - c * my, c * mx - s * my)


def overlap_margin_m(P: list[list[float]], params: LocParams) -> float:
    """The extent margin (m): ``overlap_margin_m`` plus three sigmas of the position
    covariance's largest axis."""
    big = largest_eigenvalue_2x2(P[0][0], P[0][1], P[1][1])
    return params.matching.overlap_margin_m + 3.0 * math.sqrt(max(big, 0.0))


def associate(lines: LineSet, walls: MapLines, x: list[float], P: list[list[float]],
              params: LocParams) -> Association:
    """Pair ``lines`` (laser frame) with ``walls`` for the estimate ``x`` (m, m, rad)
    of covariance ``P`` (3x3) (module docstring)."""
    k, w = len(lines), len(walls)
    if k == 0 or w == 0:
        return Association([-1] * k, [math.nan] * k, [])
    m = params.matching
    xs, ys, ths, dxs, dys = sensor_pose(x, params.laser)
    (p00, p01, p02), (_, p11, p12), (_, _, p22) = P
    # h = -sign (c, s, c dxs + s dys) for a wall of normal (c, s); over the wall
    # features (c, s, c^2, 2 c s, s^2): x_s c + y_s s, (h P)[2] / -sign, h P h^T
    coef = np.array(((xs, p02 + dxs * p22, 0.0), (ys, p12 + dys * p22, 0.0),
                     (0.0, 0.0, p00 + 2.0 * dxs * p02 + dxs * dxs * p22),
                     (0.0, 0.0, p01 + dxs * p12 + dys * p02 + dxs * dys * p22),
                     (0.0, 0.0, p11 + 2.0 * dys * p12 + dys * dys * p22)))
    pred = walls.features @ coef
    r_signed = walls.r_m - pred[:, 0]
    sign = np.copysign(1.0, r_signed)
    # innovations (k, w); the predicted alpha_w - theta_s, + pi if flipped
    alpha = (walls.alpha_rad - (ths - 0.5 * math.pi)) - (0.5 * math.pi) * sign
    va = lines.alpha_rad[:, None] - alpha
    va -= TWO_PI * np.rint(va * (1.0 / TWO_PI))
    vr = lines.r_m[:, None] - np.abs(r_signed)
    R = lines.cov
    raa = R[:, 0, 0] + m.map_sigma_alpha_rad ** 2
    rar = R[:, 0, 1]
    rrr = R[:, 1, 1] + m.map_sigma_r_m ** 2
    # S = [[a, b], [b, d]] with H = [[0, 0, -1], h]
    a = (p22 + raa)[:, None]
    b = rar[:, None] + sign * pred[:, 1]  # R_ar - (h P)[2]
    d = pred[:, 2] + rrr[:, None]
    det = a * d - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        d2 = (va * (d * va - 2.0 * b * vr) + a * vr * vr) / det
    ok = (d2 < m.gate_chi2) & (det > 0.0) & _overlaps(lines, walls, xs, ys, ths,
                                                       overlap_margin_m(P, params))
    d2 = np.where(ok, d2, np.inf)
    best = d2.argmin(axis=1).tolist()
    nis = d2.min(axis=1).tolist()
    pairs = []
    la, lr = lines.alpha_rad.tolist(), lines.r_m.tolist()
    for i in range(k):
        if nis[i] == math.inf:
            best[i], nis[i] = -1, math.nan
            continue
        j = best[i]
        rs, c, s = float(r_signed[j]), float(walls.cos_alpha[j]), float(walls.sin_alpha[j])
        v = la[i] - float(alpha[j])
        sg = math.copysign(1.0, rs)
        pairs.append(Pair(v - TWO_PI * round(v * (1.0 / TWO_PI)), lr[i] - abs(rs),
                          (-sg * c, -sg * s, -sg * (c * dxs + s * dys)),
                          float(raa[i]), float(rar[i]), float(rrr[i])))
    return Association(best, nis, pairs)


def _overlaps(lines: LineSet, walls: MapLines, xs: float, ys: float, ths: float,
              margin_m: float) -> npt.NDArray[np.bool_]:
    """(k, w): whether each extracted segment, placed in the world with the laser at
    ``xs, ys, ths``, overlaps each wall's extent (``margin_m`` beyond each end) by at
    least half its length."""
    c, s = math.cos(ths), math.sin(ths)
    # along-wall coordinate t = (p_world - start) . u, p_world = sensor + Rot p
    g = np.array(((c, s, 0.0), (-s, c, 0.0), (xs, ys, 1.0))) @ walls.along  # (3, w)
    k = len(lines)
    t = (lines.ends.reshape(2 * k, 2) @ g[:2] + g[2]).reshape(k, 2, -1)
    lo, hi = np.minimum(t[:, 0], t[:, 1]), np.maximum(t[:, 0], t[:, 1])
    inter = np.minimum(hi, walls.length_m + margin_m) - np.maximum(lo, -margin_m)
    return np.asarray(inter >= 0.5 * (hi - lo))
