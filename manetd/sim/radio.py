"""Radio models: per-pair packet delivery ratio from the nodes' positions.

A model maps positions (N, 2) in m to a symmetric matrix ``q`` (N, N): the
probability that one broadcast frame sent by i reaches j (diagonal 0). A pair with
``q < min_quality`` has no link at all (out of range): unicast to it is not even
tried. Unicast frames are retried by the MAC (:attr:`RadioModel.mac_retries`), so
their delivery ratio is ``1 - (1 - q) ** (1 + retries)`` (:func:`unicast_delivery`).

- :class:`DiskRadio`: a disk of ``r_max_m`` in free space; walls do not matter;
  optional uniform frame loss inside the disk.
- :class:`LogDistanceRadio`: log-distance path loss with a loss per wall crossed.
  The link margin (dB) is ``10 n log10(r_max / d) - wall_loss_db * walls``, and
  the delivery ratio is ``1 / (1 + exp(-(margin / fade_db - ln(1/min_quality - 1))))``:
  ``min_quality`` at zero margin, so ``r_max_m`` is the free-space distance at
  which the link is lost, as for the disk. Losing line of sight around a corner
  fades the link as the paper observed.
- :class:`ShadowingRadio`: the same path loss and walls, plus log-normal shadowing
  correlated in space (Gudmundson) and per-frame Nakagami-m fading: the delivery
  ratio falls from 1 to 0 over a band of distances (the transitional region), and
  which band depends on where the two ends stand.

The namespace testbed uses :func:`pair_delivery` to turn the matrix into the
per-ordered-pair delivery ratios its link emulator applies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.mission.messages import NodeId
from manetd.sim.radio_kernel import disk_quality, pair_margins

IntArray = npt.NDArray[np.intp]


def path_margin_db(xy: FloatArray, r_max_m: float, path_loss_exponent: float,
                   walls: FloatArray, wall_loss_db: float) -> FloatArray:
    """Mean link margin (dB) of every pair (N, N) over the edge of reception:
    ``10 n log10(r_max / d) - wall_loss_db * walls crossed``; +inf on the diagonal
    (one loop kernel, :func:`manetd.sim.radio_kernel.pair_margins`)."""
    n = xy.shape[0]
    out = np.empty((n, n))
    pair_margins(np.ascontiguousarray(xy, dtype=np.float64), r_max_m, path_loss_exponent,
                 np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4), wall_loss_db, out)
    return out


@dataclass(frozen=True)
class DiskRadio:
    """Disk model: ``q = 1 - loss_probability`` within ``r_max_m`` (m), 0 beyond."""

    r_max_m: float
    loss_probability: float = 0.0
    mac_retries: int = 3
    min_quality: float = 0.05

    def quality(self, xy: FloatArray) -> FloatArray:
        """Delivery ratio matrix (N, N) of one broadcast frame (one loop kernel,
        :func:`manetd.sim.radio_kernel.disk_quality`)."""
        n = xy.shape[0]
        q = np.empty((n, n))
        disk_quality(np.ascontiguousarray(xy, dtype=np.float64), self.r_max_m, 1.0 - self.loss_probability, q)
        return q


@dataclass(frozen=True)
class LogDistanceRadio:
    """Log-distance path loss with per-wall attenuation.

    ``r_max_m``: free-space range (m), where the margin is 0 dB and the delivery
    ratio ``min_quality``; ``path_loss_exponent`` n (2 free space, 2-4 indoors);
    ``wall_loss_db``: attenuation per wall crossed (dB); ``fade_db``: width of the
    margin->delivery logistic (dB).
    """

    r_max_m: float
    walls: FloatArray
    path_loss_exponent: float = 3.0
    wall_loss_db: float = 6.0
    fade_db: float = 0.3
    mac_retries: int = 3
    min_quality: float = 0.05

    def margin_db(self, xy: FloatArray) -> FloatArray:
        """Link margin (dB) of every pair (N, N); +inf on the diagonal."""
        return path_margin_db(xy, self.r_max_m, self.path_loss_exponent, self.walls,
                              self.wall_loss_db)

    def quality(self, xy: FloatArray) -> FloatArray:
        """Delivery ratio matrix (N, N) of one broadcast frame."""
        m = self.margin_db(xy)
        edge = math.log(1.0 / self.min_quality - 1.0)
        with np.errstate(over="ignore", invalid="ignore"):
            q = 1.0 / (1.0 + np.exp(edge - m / self.fade_db))
        np.fill_diagonal(q, 0.0)
        return np.asarray(q, dtype=np.float64)


FADING_GRID_DB = np.linspace(-80.0, 80.0, 16001)
"""Margins (dB) at which :func:`nakagami_delivery_table` is tabulated (0.01 dB steps);
beyond them the delivery ratio is taken as 0 (below) or 1 (above)."""


def nakagami_delivery_table(fading_m: float,
                            margins_db: FloatArray = FADING_GRID_DB) -> FloatArray:
    """Probability that one frame is received under Nakagami-m fading, at each mean
    margin (dB) in ``margins_db``.

    The frame's received power is Gamma distributed (shape ``m``, mean the mean
    power); it is received when the power exceeds the receiver's threshold, i.e.
    with probability ``Q(m, m 10^(-M/10))`` for a mean margin ``M`` (dB), ``Q`` the
    regularised upper incomplete gamma function. ``m = 1`` is Rayleigh fading; a
    Rician channel of factor ``K`` is close to ``m = (K + 1)^2 / (2K + 1)``; large
    ``m`` approaches no fading. The gamma CDF is integrated numerically in
    ``u = ln x`` (integrand ``exp(m u - e^u)``, normalised by its own integral), so
    any real ``m >= 0.5`` works without special functions.
    """
    m = fading_m
    u = np.linspace(-50.0 / m, math.log(m + 10.0 * math.sqrt(m) + 50.0), 40001)
    f = np.exp(m * u - np.exp(u))
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(u))])
    cdf /= cdf[-1]
    ln_x = math.log(m) - np.asarray(margins_db) * (math.log(10.0) / 10.0)
    return np.asarray(1.0 - np.interp(ln_x, u, cdf), dtype=np.float64)


SHADOW_TERMS = 32
"""Sinusoids per pair in :class:`ShadowingRadio`'s shadowing field: enough for a
Gaussian marginal and the exponential correlation within a few percent."""


class ShadowingRadio:
    """Log-distance path loss, walls, spatially correlated log-normal shadowing and
    per-frame Nakagami-m fading: every link has a transitional region.

    Per pair, the mean margin over the receiver's threshold (dB) is

        M = 10 n log10(r_max / d) - wall_loss_db * walls + M_edge + X

    (:func:`path_margin_db` for the first two terms, as :class:`LogDistanceRadio`).
    ``X`` is the pair's shadowing (dB), zero-mean Gaussian of std ``sigma_db``,
    correlated in space after Gudmundson (1991): ``rho(dx) = exp(-dx / d_corr_m)``
    for an end moved by ``dx``. It is a function of where the two ends stand, not
    of the way there: a robot that comes back to a spot finds the value it left
    there, as a real robot finds the same walls and furniture (an AR(1) step per
    move would re-draw it as a robot dithers in place). Per unordered pair (i < j)
    the field is a sum of ``SHADOW_TERMS`` sinusoids of both ends' positions
    (Rice's sum-of-sinusoids method),
    ``X = sigma sqrt(2 / K) sum_k cos(a_k . p_i + b_k . p_j + phi_k)``, with
    ``phi_k`` uniform and the wave vectors ``a_k``, ``b_k`` drawn independently from
    the 2-D spectrum of ``exp(-r / d_corr)``
    (radial CDF ``1 - 1 / sqrt(1 + (k d_corr)^2)``, direction uniform): ends moved
    by ``d_i`` and ``d_j`` then correlate as ``exp(-(|d_i| + |d_j|) / d_corr)``, so a
    robot that moves 0.1 m sees nearly the same value (0.99 for d_corr 10 m) and one
    that moves many d_corr a new one; nodes that do not move keep theirs exactly.

    Each frame then fades on its own (Nakagami-m, :func:`nakagami_delivery_table`):
    the broadcast delivery ratio ``q`` of the pair is the probability that one
    frame's power clears the threshold at mean margin ``M``; the per-frame draws
    against ``q`` happen where frames are sent (routing, traffic), as for the other
    models. ``M_edge`` makes ``r_max_m`` mean what it means for the other models: a
    free-space link without shadowing delivers ``min_quality`` of its frames at
    ``r_max_m``; :meth:`distance_for_delivery` gives the distance of any other
    ratio (50 % at ``r_max_m / 1.47`` for n 3 and m 1.5).

    Defaults and where they come from: ``path_loss_exponent`` 3 (ns-3's
    LogDistancePropagationLossModel; the ns-2 manual's shadowing model lists 1.6-1.8
    for in-building line of sight, 4-6 obstructed); ``sigma_db`` 3 and
    ``d_corr_m`` 10 (3GPP TR 38.901 indoor office, line of sight: shadow fading std
    3 dB, decorrelation distance 10 m; without line of sight 8.03 dB and 6 m; the
    ns-2 manual gives 7 dB for an office with hard partitions, 9.6 dB soft);
    ``fading_m`` 1.5 (ns-3's NakagamiPropagationLossModel, m0 = 1.5 below 80 m;
    38.901's indoor line-of-sight Rician K of 7 dB is m ~ 3.3); ``wall_loss_db`` 6
    (a few dB per drywall, 10 dB or more for concrete).

    :meth:`quality` advances the shadowing to the positions it is given (call it
    once per tick with the true positions); randomness comes from ``rng``, so a run
    is deterministic for a seed. Cost per call: O(N^2) numpy operations.
    """

    def __init__(self, r_max_m: float, walls: FloatArray, rng: np.random.Generator,
                 path_loss_exponent: float = 3.0, wall_loss_db: float = 6.0,
                 sigma_db: float = 3.0, d_corr_m: float = 10.0, fading_m: float = 1.5,
                 mac_retries: int = 3, min_quality: float = 0.05) -> None:
        self.r_max_m = r_max_m
        self.walls = walls
        self.path_loss_exponent = path_loss_exponent
        self.wall_loss_db = wall_loss_db
        self.sigma_db = sigma_db
        self.d_corr_m = d_corr_m
        self.fading_m = fading_m
        self.mac_retries = mac_retries
        self.min_quality = min_quality
        self._rng = rng
        self._table = nakagami_delivery_table(fading_m)
        self.edge_db = float(np.interp(min_quality, self._table, FADING_GRID_DB))
        """Mean margin (dB) over the threshold at which a frame is received with
        probability ``min_quality``: the margin of a free-space link at ``r_max_m``."""
        self.shadow_db: FloatArray = np.zeros((0, 0))
        """Current shadowing (dB) of every pair (N, N), symmetric; zero diagonal."""
        self._xy: FloatArray = np.zeros((0, 2))
        self._pairs: tuple[IntArray, IntArray] = (np.zeros(0, np.intp), np.zeros(0, np.intp))
        # per pair (upper triangle, row by row) and term: wave vectors (rad/m) of the
        # first and second end, and the phase (rad)
        self._wave: FloatArray = np.zeros((4, 0, SHADOW_TERMS))
        self._phase: FloatArray = np.zeros((0, SHADOW_TERMS))

    def delivery(self, margin_db: float | FloatArray) -> FloatArray:
        """Broadcast delivery ratio at mean margin(s) over the threshold (dB)."""
        return np.asarray(np.interp(margin_db, FADING_GRID_DB, self._table), dtype=np.float64)

    def distance_for_delivery(self, q: float) -> float:
        """Distance (m) at which a free-space link without shadowing delivers a
        fraction ``q`` (0..1, exclusive) of its frames."""
        margin = float(np.interp(q, self._table, FADING_GRID_DB))
        return float(self.r_max_m * 10.0 ** (-(margin - self.edge_db)
                                             / (10.0 * self.path_loss_exponent)))

    def _advance(self, xy: FloatArray) -> None:
        """Evaluate the shadowing field of every pair at positions ``xy`` (m)."""
        n = xy.shape[0]
        if self.shadow_db.shape != (n, n):  # first call (or a new roster): fresh fields
            self._pairs = np.triu_indices(n, 1)
            p = self._pairs[0].size
            rng = self._rng
            u = rng.random((2, p, SHADOW_TERMS))
            k = np.sqrt((1.0 - u) ** -2 - 1.0) / self.d_corr_m  # radial wavenumber (rad/m)
            ang = rng.uniform(0.0, 2.0 * math.pi, (2, p, SHADOW_TERMS))
            self._wave = np.stack([k[0] * np.cos(ang[0]), k[0] * np.sin(ang[0]),
                                   k[1] * np.cos(ang[1]), k[1] * np.sin(ang[1])])
            self._phase = rng.uniform(0.0, 2.0 * math.pi, (p, SHADOW_TERMS))
        elif np.array_equal(xy, self._xy):
            return
        self._xy = xy.copy()
        iu, ju = self._pairs
        ax, ay, bx, by = self._wave
        ph = (ax * xy[iu, 0:1] + ay * xy[iu, 1:2] + bx * xy[ju, 0:1] + by * xy[ju, 1:2]
              + self._phase)
        pair_db = (self.sigma_db * math.sqrt(2.0 / SHADOW_TERMS)) * np.cos(ph).sum(axis=1)
        s = np.zeros((n, n))
        s[self._pairs] = pair_db
        self.shadow_db = s + s.T

    def quality(self, xy: FloatArray) -> FloatArray:
        """Delivery ratio matrix (N, N) of one broadcast frame at positions ``xy``
        (m); advances the shadowing to them."""
        self._advance(xy)
        mean = path_margin_db(xy, self.r_max_m, self.path_loss_exponent, self.walls,
                              self.wall_loss_db)
        q = self.delivery(mean + self.edge_db + self.shadow_db)
        np.fill_diagonal(q, 0.0)
        return q


RadioModel = DiskRadio | LogDistanceRadio | ShadowingRadio


def links(q: FloatArray, min_quality: float) -> npt.NDArray[np.bool_]:
    """Boolean matrix of pairs in radio range (``q >= min_quality``)."""
    return np.asarray(q >= min_quality, dtype=bool)


def unicast_delivery(q: float | FloatArray, mac_retries: int) -> float | FloatArray:
    """Delivery ratio of a unicast frame over a link of broadcast ratio ``q`` with
    ``mac_retries`` retransmissions."""
    return 1.0 - (1.0 - q) ** (1 + mac_retries)


def pair_delivery(ids: Sequence[NodeId], q: FloatArray,
                  min_quality: float) -> dict[tuple[NodeId, NodeId], float]:
    """Per ordered pair ``(a, b)`` the delivery ratio of a frame a -> b, for pairs in
    range; pairs out of range are absent (no link)."""
    out: dict[tuple[NodeId, NodeId], float] = {}
    ii, jj = np.nonzero(q >= min_quality)
    for i, j in zip(ii.tolist(), jj.tolist(), strict=True):
        out[(ids[i], ids[j])] = float(q[i, j])
    return out
