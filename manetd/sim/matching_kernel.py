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


@compiled
def _kernel(la: FloatArray, lr: FloatArray, cov: FloatArray, ends: FloatArray,
            walls: FloatArray, q: FloatArray) -> FloatArray:
    """(k, ``_COLUMNS``) for the lines ``la, lr, cov, ends`` against the ``walls``
    (:attr:`~manetd.loc.maplines.MapLines.packed`), ``q`` the laser pose ``xs, ys,
    ths`` and its motion per heading ``dxs, dys``, the covariance entries ``p00, p01,
    p02, p11, p12, p22``, the map's variances ``var_a, var_r``, the gate and the
    extent margin (m)."""
    xs, ys, ths, dxs, dys = q[0], q[1], q[2], q[3], q[4]
    p00, p01, p02, p11, p12, p22 = q[5], q[6], q[7], q[8], q[9], q[10]
    map_var_a, map_var_r, gate, margin = q[11], q[12], q[13], q[14]
    wa, wr, wc, ws = walls[:, 0], walls[:, 1], walls[:, 2], walls[:, 3]
    length = walls[:, 7]
    k, w = la.shape[0], walls.shape[0]
    out = np.empty((k, _COLUMNS))
    c, s = math.cos(ths), math.sin(ths)
    # per wall: predicted alpha, |r|, sign, (h P)[2] / -sign, h P h^T, extent axes
    alpha = np.empty(w)
    r_abs = np.empty(w)
    sign = np.empty(w)
    hp2 = np.empty(w)
    hph = np.empty(w)
    gx = np.empty(w)
    gy = np.empty(w)
    base = np.empty(w)
    q0, q1 = p02 + dxs * p22, p12 + dys * p22
    f2 = p00 + 2.0 * dxs * p02 + dxs * dxs * p22
    f3 = p01 + dxs * p12 + dys * p02 + dxs * dys * p22
    f4 = p11 + 2.0 * dys * p12 + dys * dys * p22
    for j in range(w):
        cj, sj = wc[j], ws[j]
        r_signed = wr[j] - (cj * xs + sj * ys)
        sg = math.copysign(1.0, r_signed)
        sign[j] = sg
        r_abs[j] = abs(r_signed)
        alpha[j] = (wa[j] - (ths - 0.5 * math.pi)) - (0.5 * math.pi) * sg
        hp2[j] = cj * q0 + sj * q1
        hph[j] = cj * cj * f2 + 2.0 * cj * sj * f3 + sj * sj * f4
        ux, uy = walls[j, 4], walls[j, 5]
        gx[j] = c * ux + s * uy
        gy[j] = -s * ux + c * uy
        base[j] = xs * ux + ys * uy + walls[j, 6]
    for i in range(k):
        raa = cov[i, 0, 0] + map_var_a
        rar = cov[i, 0, 1]
        rrr = cov[i, 1, 1] + map_var_r
        a = p22 + raa
        best, best_d2, best_va, best_vr = -1, math.inf, 0.0, 0.0
        for j in range(w):
            va = la[i] - alpha[j]
            va -= TWO_PI * np.rint(va * (1.0 / TWO_PI))
            vr = lr[i] - r_abs[j]
            b = rar + sign[j] * hp2[j]
            d = hph[j] + rrr
            det = a * d - b * b
            if not det > 0.0:
                continue
            d2 = (va * (d * va - 2.0 * b * vr) + a * vr * vr) / det
            if not (d2 < gate and d2 < best_d2):
                continue
            t1 = base[j] + ends[i, 0] * gx[j] + ends[i, 1] * gy[j]
            t2 = base[j] + ends[i, 2] * gx[j] + ends[i, 3] * gy[j]
            lo, hi = min(t1, t2), max(t1, t2)
            if min(hi, length[j] + margin) - max(lo, -margin) >= 0.5 * (hi - lo):
                best, best_d2, best_va, best_vr = j, d2, va, vr
        out[i, 0] = best
        out[i, 1] = best_d2
        out[i, 2] = best_va
        out[i, 3] = best_vr
        if best >= 0:
            sg = sign[best]
            out[i, 4] = -sg * wc[best]
            out[i, 5] = -sg * ws[best]
            out[i, 6] = -sg * (wc[best] * dxs + ws[best] * dys)
    return out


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
