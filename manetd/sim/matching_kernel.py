"""The EKF's pairing of lines with walls as a loop kernel (compiled by
:mod:`manetd.sim.jit`) for the simulator's filters.

The robot path is the numpy code of :func:`manetd.loc.matching.associate` (the daemon
needs no compiler); this is the same prediction, gate and overlap test, one loop over
the (line, wall) pairs instead of some forty numpy calls over all of them (they made
most of the simulator's localization stage). :func:`match_lines` takes and returns
what :func:`~manetd.loc.matching.associate` does and is a ``matcher`` of
:class:`manetd.loc.ekf.LineEkf`. ``tests/loc/test_matching_kernel.py`` checks that
both give the same pairs (and the filter the same state) along the localization
tests' corridor; not bit for bit (numpy sums in another order), so a pair could
differ only where two walls' distances tie to rounding.
"""

from __future__ import annotations

import math

import numpy as np

from manetd.geometry import FloatArray
from manetd.loc.lines import LineSet
from manetd.loc.maplines import MapLines
from manetd.loc.matching import TWO_PI, Association, Matcher, Pair, overlap_margin_m, sensor_pose
from manetd.loc.params import LocParams
from manetd.sim.jit import compiled, is_compiled

_COLUMNS = 7
"""Per line: best wall row (-1: none), NIS, va, vr, h (3)."""
_ALPHA, _R_ABS, _SIGN, _HP2, _HPH, _GX, _GY, _BASE = range(8)
"""The columns of :func:`_predicted_walls`."""


@compiled
def _kernel(la: FloatArray, lr: FloatArray, cov: FloatArray, ends: FloatArray,
            walls: FloatArray, q: FloatArray) -> FloatArray:
    """(k, ``_COLUMNS``) for the lines ``la, lr, cov, ends`` against the ``walls``
    (:attr:`~manetd.loc.maplines.MapLines.packed`), ``q`` the laser pose ``xs, ys,
    ths`` and its motion per heading ``dxs, dys``, the covariance entries ``p00, p01,
    p02, p11, p12, p22``, the map's variances ``var_a, var_r``, the gate and the
    extent margin (m). Each wall is predicted once (:func:`_predicted_walls`), then
    each line paired with its best wall (:func:`_best_wall`)."""
    dxs, dys = q[3], q[4]
    pred = _predicted_walls(walls, q)
    k = la.shape[0]
    out = np.empty((k, _COLUMNS))
    for i in range(k):
        best, best_d2, best_va, best_vr = _best_wall(la[i], lr[i], cov[i], ends[i], walls, pred, q)
        out[i, 0] = best
        out[i, 1] = best_d2
        out[i, 2] = best_va
        out[i, 3] = best_vr
        if best >= 0:
            sg = pred[best, _SIGN]
            wc, ws = walls[best, 2], walls[best, 3]
            out[i, 4] = -sg * wc
            out[i, 5] = -sg * ws
            out[i, 6] = -sg * (wc * dxs + ws * dys)
    return out


@compiled
def _predicted_walls(walls: FloatArray, q: FloatArray) -> FloatArray:
    """Per wall (w, 8), as seen from the laser pose in ``q`` (:func:`_kernel`): the
    predicted alpha (rad), |r| (m) and the sign of r, (h P)[2] / -sign, h P h^T, and
    the wall's extent axis in the laser frame (gx, gy) with its offset (m)."""
    xs, ys, ths, dxs, dys = q[0], q[1], q[2], q[3], q[4]
    p00, p01, p02, p11, p12, p22 = q[5], q[6], q[7], q[8], q[9], q[10]
    w = walls.shape[0]
    pred = np.empty((w, 8))
    c, s = math.cos(ths), math.sin(ths)
    q0, q1 = p02 + dxs * p22, p12 + dys * p22
    f2 = p00 + 2.0 * dxs * p02 + dxs * dxs * p22
    f3 = p01 + dxs * p12 + dys * p02 + dxs * dys * p22
    f4 = p11 + 2.0 * dys * p12 + dys * dys * p22
    for j in range(w):
        cj, sj = walls[j, 2], walls[j, 3]
        r_signed = walls[j, 1] - (cj * xs + sj * ys)
        sg = math.copysign(1.0, r_signed)
        pred[j, _SIGN] = sg
        pred[j, _R_ABS] = abs(r_signed)
        pred[j, _ALPHA] = (walls[j, 0] - (ths - 0.5 * math.pi)) - (0.5 * math.pi) * sg
        pred[j, _HP2] = cj * q0 + sj * q1
        pred[j, _HPH] = cj * cj * f2 + 2.0 * cj * sj * f3 + sj * sj * f4
        ux, uy = walls[j, 4], walls[j, 5]
        pred[j, _GX] = c * ux + s * uy
        pred[j, _GY] = -s * ux + c * uy
        pred[j, _BASE] = xs * ux + ys * uy + walls[j, 6]
    return pred


@compiled
def _best_wall(la: float, lr: float, cov: FloatArray, ends: FloatArray, walls: FloatArray,
               pred: FloatArray, q: FloatArray) -> tuple[int, float, float, float]:
    """The wall (row, -1: none) a line ``la`` (rad), ``lr`` (m) with covariance
    ``cov`` and end points ``ends`` pairs with: the smallest NIS in the gate whose
    extent overlaps the line's by half; its NIS and innovations ``va`` (rad), ``vr``
    (m)."""
    p22, map_var_a, map_var_r, gate, margin = q[10], q[11], q[12], q[13], q[14]
    raa = cov[0, 0] + map_var_a
    rar = cov[0, 1]
    rrr = cov[1, 1] + map_var_r
    a = p22 + raa
    best, best_d2, best_va, best_vr = -1, math.inf, 0.0, 0.0
    for j in range(walls.shape[0]):
        va = la - pred[j, _ALPHA]
        va -= TWO_PI * np.rint(va * (1.0 / TWO_PI))
        vr = lr - pred[j, _R_ABS]
        b = rar + pred[j, _SIGN] * pred[j, _HP2]
        d = pred[j, _HPH] + rrr
        det = a * d - b * b
        if not det > 0.0:
            continue
        d2 = (va * (d * va - 2.0 * b * vr) + a * vr * vr) / det
        if not (d2 < gate and d2 < best_d2):
            continue
        gx, gy, base = pred[j, _GX], pred[j, _GY], pred[j, _BASE]
        t1 = base + ends[0] * gx + ends[1] * gy
        t2 = base + ends[2] * gx + ends[3] * gy
        lo, hi = min(t1, t2), max(t1, t2)
        if min(hi, walls[j, 7] + margin) - max(lo, -margin) >= 0.5 * (hi - lo):
            best, best_d2, best_va, best_vr = j, d2, va, vr
    return best, best_d2, best_va, best_vr


def match_lines(lines: LineSet, walls: MapLines, x: list[float], P: list[list[float]],
                params: LocParams) -> Association:
    """:func:`manetd.loc.matching.associate`, compiled."""
    k = len(lines)
    if k == 0 or len(walls) == 0:
        return Association([-1] * k, [math.nan] * k, [])
    m = params.matching
    xs, ys, ths, dxs, dys = sensor_pose(x, params.laser)
    (p00, p01, p02), (_, p11, p12), (_, _, p22) = P
    q = np.array((xs, ys, ths, dxs, dys, p00, p01, p02, p11, p12, p22,
                  m.map_sigma_alpha_rad ** 2, m.map_sigma_r_m ** 2, m.gate_chi2,
                  overlap_margin_m(P, params)))
    out = _kernel(lines.alpha_rad, lines.r_m, lines.cov, lines.ends, walls.packed, q).tolist()
    cov = lines.cov.tolist()
    best, nis, pairs = [], [], []
    for (j, d2, va, vr, h0, h1, h2), ((raa, rar), (_, rrr)) in zip(out, cov, strict=True):
        if j < 0:
            best.append(-1)
            nis.append(math.nan)
            continue
        best.append(int(j))
        nis.append(d2)
        pairs.append(Pair(va, vr, (h0, h1, h2), raa + m.map_sigma_alpha_rad ** 2, rar,
                          rrr + m.map_sigma_r_m ** 2))
    return Association(best, nis, pairs)


def line_matcher() -> Matcher | None:
    """:func:`match_lines` when numba compiles it, else None (the EKF's numpy pairing:
    the kernel as plain Python would be slower than numpy)."""
    return match_lines if is_compiled(_kernel) else None
