"""The line extraction of one scan as a loop kernel (compiled by :mod:`manetd.sim.jit`)
for the simulator's EKF.

The robot path is the numpy code of :mod:`manetd.loc.lines` (the daemon needs no
compiler); this is the same split-and-merge with the same thresholds and formulas,
one loop per step instead of a few numpy calls for every piece of the scan (bench
``loc``, "the simulator's compiled extraction"). :class:`LineKernel` takes and
returns what :func:`manetd.loc.lines.extract_lines` does and is an ``extractor`` of
:class:`manetd.loc.ekf.LineEkf`. ``tests/loc/test_lines_kernel.py`` checks that both
give the same lines (and the EKF the same matches and state) over the localization
tests' corridor.

Not bit for bit: the kernel sums the points' moments by prefix sums, numpy piece by
piece, so values agree to about 1e-10 (m, rad); a piece then differs only if a
return lies exactly on a tolerance, which those tests never saw."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.loc.lines import LineSet, ScanBeams, empty_lines
from manetd.loc.params import LaserModel, LineExtraction
from manetd.sim.jit import compiled, inlined, is_compiled

_MIN_COS = 0.3
"""As ``manetd.loc.scanpoints.ScanPoints``: the floor of a return's noise across a line."""
_END_SIGMAS = 2.0
_OUTLIERS = 1
_MAX_END_DROP = 4
_COLUMNS = 10
"""Per line: alpha, r, cov (aa, ar, rr), end points x1, y1, x2, y2, points."""
_COV_COLUMNS = [2, 3, 3, 4]
"""The columns of the covariance (aa, ar, ra, rr)."""
IntArray = npt.NDArray[np.int64]


@compiled
def _line(c: FloatArray, lo: int, hi: int) -> tuple[float, float, float]:
    """``cos alpha, sin alpha, r`` of the total-least-squares line of points ``lo..hi``
    (``ScanPoints.line``)."""
    n = hi - lo + 1
    sx = c[hi + 1, 0] - c[lo, 0]
    sy = c[hi + 1, 1] - c[lo, 1]
    sxx = c[hi + 1, 2] - c[lo, 2]
    syy = c[hi + 1, 3] - c[lo, 3]
    sxy = c[hi + 1, 4] - c[lo, 4]
    mx, my = sx / n, sy / n
    cxx, cyy, cxy = sxx - n * mx * mx, syy - n * my * my, sxy - n * mx * my
    alpha = 0.5 * math.atan2(-2.0 * cxy, cyy - cxx)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return ca, sa, mx * ca + my * sa


@compiled
def _fits(x: FloatArray, y: FloatArray, ux: FloatArray, uy: FloatArray, kvar: FloatArray,
          floor2: float, c: FloatArray, lo: int, hi: int) -> bool:
    """``ScanPoints.fit_lines`` of one piece: all but ``_OUTLIERS`` points within tolerance."""
    ca, sa, rr = _line(c, lo, hi)
    off = 0
    for i in range(lo, hi + 1):
        d = x[i] * ca + y[i] * sa - rr
        cosb = ux[i] * ca + uy[i] * sa
        tol2 = max(floor2, kvar[i] * (cosb * cosb + _MIN_COS ** 2))
        if d * d > tol2:
            off += 1
            if off > _OUTLIERS:
                return False
    return True


@compiled
def _end_is_off(x: FloatArray, y: FloatArray, ux: FloatArray, uy: FloatArray,
                var: FloatArray, i: int, ca: float, sa: float, rr: float) -> bool:
    """``ScanPoints._end_is_off``: return ``i`` beyond ``_END_SIGMAS`` sigmas of the line."""
    d = x[i] * ca + y[i] * sa - rr
    cosb = ux[i] * ca + uy[i] * sa
    return bool(d * d > _END_SIGMAS ** 2 * var[i] * (cosb * cosb + _MIN_COS ** 2))


@compiled
def _kernel(r_all: FloatArray, ux_all: FloatArray, uy_all: FloatArray,
            q: FloatArray) -> tuple[FloatArray, int]:
    """Lines (k, ``_COLUMNS``) of the returns ``r_all`` (m) along beams ``(ux, uy)``
    and the number of valid returns (finite, within ``min_range_m..max_range_m``);
    ``q`` holds the laser model and extraction settings in :meth:`LineKernel.settings`'s
    order. The steps: the valid returns, their moments (:func:`_moments`), the pieces
    after split and merge (:func:`_pieces`), each trimmed (:func:`_trimmed`) and fitted
    (:func:`_fitted`)."""
    min_range_m, max_range_m, min_points = q[0], q[1], int(q[8])
    n_all = r_all.shape[0]
    r = np.empty(n_all)
    ux = np.empty(n_all)
    uy = np.empty(n_all)
    n = 0
    for i in range(n_all):
        ri = r_all[i]
        if math.isfinite(ri) and ri >= min_range_m and ri <= max_range_m:
            r[n], ux[n], uy[n] = ri, ux_all[i], uy_all[i]
            n += 1
    if n < min_points:
        return np.empty((0, _COLUMNS)), n
    r, ux, uy = r[:n], ux[:n], uy[:n]
    x = r * ux
    y = r * uy
    var, lim, kvar, c = _moments(x, y, r, ux, uy, q)
    plo, phi, npieces = _pieces(x, y, r, ux, uy, kvar, lim, c, q)
    out = np.empty((npieces, _COLUMNS))
    k_out = 0
    for p in range(npieces):
        lo, hi = _trimmed(x, y, ux, uy, var, c, plo[p], phi[p], min_points)
        if hi - lo + 1 < min_points:
            continue
        ok, row = _fitted(x, y, r, c, lo, hi, q)
        if ok:
            for j in range(_COLUMNS):
                out[k_out, j] = row[j]
            k_out += 1
    return out[:k_out], n


@inlined
def _moments(x: FloatArray, y: FloatArray, r: FloatArray, ux: FloatArray, uy: FloatArray,
             q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per return ``x, y`` (m) at range ``r`` along ``(ux, uy)``: its range variance
    (m^2), split tolerance (m) and squared tolerance factor (``ScanPoints``), and the
    prefix sums of the points' moments (n + 1, 9): row ``i`` sums returns ``0..i-1``."""
    sigma_range_m, sigma_range_frac, split_dist_m, split_sigmas = q[2], q[3], q[6], q[7]
    n = x.size
    var = np.empty(n)
    lim = np.empty(n)
    kvar = np.empty(n)
    c = np.zeros((n + 1, 9))
    for i in range(n):
        s = max(sigma_range_m, sigma_range_frac * r[i])
        v = s * s
        var[i] = v
        lim[i] = max(split_dist_m, split_sigmas * s)
        kvar[i] = split_sigmas ** 2 * v
        xi, yi = x[i], y[i]
        m = (xi, yi, xi * xi, yi * yi, xi * yi, v, v * ux[i] * ux[i], v * ux[i] * uy[i],
             v * uy[i] * uy[i])
        for j in range(9):
            c[i + 1, j] = c[i, j] + m[j]
    return var, lim, kvar, c


@inlined
def _pieces(x: FloatArray, y: FloatArray, r: FloatArray, ux: FloatArray, uy: FloatArray,
            kvar: FloatArray, lim: FloatArray, c: FloatArray,
            q: FloatArray) -> tuple[IntArray, IntArray, int]:
    """``ScanPoints.split_and_merge``: the clusters of neighbouring returns (a gap over
    ``break_gap_m + break_gap_frac * range`` starts one), each split (:func:`_split`)
    and merged (:func:`_merge`); the pieces' first and last returns, in scan order,
    and how many."""
    break_gap_m, break_gap_frac, min_points = q[4], q[5], int(q[8])
    floor2 = q[6] ** 2
    n = x.size
    plo = np.empty(n, dtype=np.int64)
    phi = np.empty(n, dtype=np.int64)
    npieces = 0
    stack_lo = np.empty(2 * n + 2, dtype=np.int64)
    stack_hi = np.empty(2 * n + 2, dtype=np.int64)
    start = 0
    for e in range(n):
        if e != n - 1:
            gap = math.hypot(x[e + 1] - x[e], y[e + 1] - y[e])
            if not gap > break_gap_m + break_gap_frac * min(r[e], r[e + 1]):
                continue
        c0, c1 = start, e
        start = e + 1
        if c1 - c0 + 1 < min_points:
            continue
        first = npieces
        npieces = _split(x, y, ux, uy, kvar, lim, floor2, c, c0, c1, min_points, plo, phi, npieces,
                         stack_lo, stack_hi)
        npieces = _merge(x, y, ux, uy, kvar, floor2, c, plo, phi, first, npieces)
    return plo, phi, npieces


@inlined
def _split(x: FloatArray, y: FloatArray, ux: FloatArray, uy: FloatArray, kvar: FloatArray,
           lim: FloatArray, floor2: float, c: FloatArray, c0: int, c1: int, min_points: int,
           plo: IntArray, phi: IntArray, npieces: int, stack_lo: IntArray, stack_hi: IntArray) -> int:
    """``ScanPoints._split`` of the cluster ``c0..c1``: its pieces that fit a line
    appended to ``plo, phi`` after the first ``npieces``; returns how many there are
    then."""
    stack_lo[0], stack_hi[0] = c0, c1
    top = 1
    while top:
        top -= 1
        i0, i1 = stack_lo[top], stack_hi[top]
        if i1 - i0 + 1 < min_points:
            continue
        if _fits(x, y, ux, uy, kvar, floor2, c, i0, i1):
            plo[npieces], phi[npieces] = i0, i1
            npieces += 1
            continue
        x0, y0 = x[i0], y[i0]
        ex, ey = x[i1] - x0, y[i1] - y0
        k, best = 0, -1.0
        for i in range(i0, i1 + 1):
            cross = abs((x[i] - x0) * ey - (y[i] - y0) * ex) / lim[i]
            if cross > best:
                k, best = i - i0, cross
        if 0 < k < i1 - i0:
            stack_lo[top], stack_hi[top] = i0 + k, i1
            stack_lo[top + 1], stack_hi[top + 1] = i0, i0 + k
            top += 2
    return npieces


@inlined
def _merge(x: FloatArray, y: FloatArray, ux: FloatArray, uy: FloatArray, kvar: FloatArray,
           floor2: float, c: FloatArray, plo: IntArray, phi: IntArray, first: int,
           npieces: int) -> int:
    """``ScanPoints._merge`` of one cluster's pieces ``first..npieces - 1`` (sorted
    first: insertion sort, a handful), in place; returns the pieces then held."""
    for a in range(first + 1, npieces):
        lo_a, hi_a = plo[a], phi[a]
        b = a - 1
        while b >= first and (plo[b] > lo_a or (plo[b] == lo_a and phi[b] > hi_a)):
            plo[b + 1], phi[b + 1] = plo[b], phi[b]
            b -= 1
        plo[b + 1], phi[b + 1] = lo_a, hi_a
    if npieces - first < 2:
        return npieces
    w = first
    for a in range(first + 1, npieces):
        q0, q1 = plo[w], phi[w]
        p0, p1 = plo[a], phi[a]
        if p0 <= q1 + 1 and _fits(x, y, ux, uy, kvar, floor2, c, q0, p1):
            phi[w] = p1
        else:
            w += 1
            plo[w], phi[w] = p0, p1
    return w + 1


@inlined
def _trimmed(x: FloatArray, y: FloatArray, ux: FloatArray, uy: FloatArray, var: FloatArray,
             c: FloatArray, lo: int, hi: int, min_points: int) -> tuple[int, int]:
    """``ScanPoints._trimmed``: the piece ``lo..hi`` without its end returns off its
    line (at most ``_MAX_END_DROP`` a side)."""
    if hi - lo + 1 >= min_points + 2:
        lo, hi = lo + 1, hi - 1
    for _ in range(2 * _MAX_END_DROP):
        if hi - lo + 1 <= min_points:
            break
        ca, sa, rr = _line(c, lo, hi)
        if _end_is_off(x, y, ux, uy, var, lo, ca, sa, rr):
            lo += 1
        elif _end_is_off(x, y, ux, uy, var, hi, ca, sa, rr):
            hi -= 1
        else:
            break
    return lo, hi


@inlined
def _fitted(x: FloatArray, y: FloatArray, r: FloatArray, c: FloatArray, lo: int, hi: int,
            q: FloatArray) -> tuple[bool, tuple[float, ...]]:
    """``ScanPoints._fitted``: whether the line of returns ``lo..hi`` is at least
    ``min_length_m`` long, and its ``_COLUMNS`` values."""
    min_length_m, end_sigma_m, end_sigma_frac = q[9], q[10], q[11]
    nf = float(hi - lo + 1)
    s = c[hi + 1] - c[lo]
    mx, my = s[0] / nf, s[1] / nf
    sxx = s[2] - nf * mx * mx
    syy = s[3] - nf * my * my
    sxy = s[4] - nf * mx * my
    alpha = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)
    rr = mx * math.cos(alpha) + my * math.sin(alpha)
    if rr < 0.0:
        rr = -rr
        alpha += math.pi
    if alpha > math.pi:
        alpha -= 2.0 * math.pi
    ca, sa = math.cos(alpha), math.sin(alpha)
    sig2 = (ca * ca * s[6] + 2.0 * ca * sa * s[7] + sa * sa * s[8] + _MIN_COS ** 2 * s[5]) / nf
    half = 0.5 * (sxx + syy)
    root = math.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
    spread = max(half + root, 1e-12)
    t_c = -mx * sa + my * ca
    var_a = sig2 / spread
    caa, car, crr = var_a, t_c * var_a, sig2 / nf + t_c * t_c * var_a
    off1 = x[lo] * ca + y[lo] * sa - rr
    x1, y1 = x[lo] - off1 * ca, y[lo] - off1 * sa
    off2 = x[hi] * ca + y[hi] * sa - rr
    x2, y2 = x[hi] - off2 * ca, y[hi] - off2 * sa
    for xe, ye, ie in ((x1, y1, lo), (x2, y2, hi)):
        sig_e = max(end_sigma_m, end_sigma_frac * r[ie])
        t_e = -xe * sa + ye * ca - t_c
        ja = sig_e * t_e / spread
        jr = sig_e / nf + t_c * ja
        caa += ja * ja
        car += ja * jr
        crr += jr * jr
    return (not math.hypot(x2 - x1, y2 - y1) < min_length_m,
            (alpha, rr, caa, car, crr, x1, y1, x2, y2, nf))


class LineKernel:
    """:func:`manetd.loc.lines.extract_lines` with ``laser`` and ``cfg``, compiled;
    a drop-in for :class:`manetd.loc.ekf.LineEkf`'s ``extractor``. The beam
    directions of the last angle array are kept (:class:`~manetd.loc.lines.ScanBeams`)."""

    def __init__(self, laser: LaserModel, cfg: LineExtraction) -> None:
        self.laser = laser
        self.cfg = cfg
        self.beams = ScanBeams()
        self.settings = np.array((
            laser.min_range_m, laser.max_range_m, laser.sigma_range_m, laser.sigma_range_frac,
            cfg.break_gap_m, cfg.break_gap_frac, cfg.split_dist_m, cfg.split_sigmas,
            cfg.min_points, cfg.min_length_m, cfg.end_sigma_m, cfg.end_sigma_frac))
        """The kernel's ``q``: the laser model and extraction settings as one array
        (a compiled function's call costs about a microsecond an argument)."""

    def __call__(self, ranges_m: object, angles_rad: object) -> LineSet:
        r_all = self.beams.ranges(ranges_m, angles_rad)
        out, n_valid = _kernel(r_all, self.beams.ux, self.beams.uy, self.settings)
        n_invalid = int(r_all.shape[0] - n_valid)
        k = out.shape[0]
        if k == 0:
            return empty_lines(n_valid, n_invalid)
        return LineSet(out[:, 0], out[:, 1], out[:, _COV_COLUMNS].reshape(k, 2, 2),
                       out[:, 5:9], out[:, 9].astype(np.int64), n_valid, n_invalid)


def line_extractor(laser: LaserModel, cfg: LineExtraction) -> LineKernel | None:
    """A :class:`LineKernel` when numba compiles it, else None (the EKF's numpy
    extraction: the kernel as plain Python would be slower than numpy)."""
    return LineKernel(laser, cfg) if is_compiled(_kernel) else None
