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

The namespace testbed uses :func:`pair_delivery` to turn the matrix into the
per-ordered-pair delivery ratios its link emulator applies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray, segments_crossed_many
from manetd.mission.messages import NodeId


def _pair_distances(xy: FloatArray) -> FloatArray:
    d = np.hypot(xy[:, 0:1] - xy[None, :, 0], xy[:, 1:2] - xy[None, :, 1])
    return np.asarray(d, dtype=np.float64)


@dataclass(frozen=True)
class DiskRadio:
    """Disk model: ``q = 1 - loss_probability`` within ``r_max_m`` (m), 0 beyond."""

    r_max_m: float
    loss_probability: float = 0.0
    mac_retries: int = 3
    min_quality: float = 0.05

    def quality(self, xy: FloatArray) -> FloatArray:
        """Delivery ratio matrix (N, N) of one broadcast frame."""
        d = _pair_distances(xy)
        q = np.where(d <= self.r_max_m, 1.0 - self.loss_probability, 0.0)
        np.fill_diagonal(q, 0.0)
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
        n = xy.shape[0]
        d = _pair_distances(xy)
        with np.errstate(divide="ignore"):
            m = 10.0 * self.path_loss_exponent * np.log10(self.r_max_m / d)
        if self.walls.shape[0] and n > 1:
            iu, ju = np.triu_indices(n, 1)
            k = segments_crossed_many(xy[iu], xy[ju], self.walls).astype(np.float64)
            att = np.zeros((n, n))
            att[iu, ju] = k * self.wall_loss_db
            att[ju, iu] = att[iu, ju]
            m = m - att
        return np.asarray(m, dtype=np.float64)

    def quality(self, xy: FloatArray) -> FloatArray:
        """Delivery ratio matrix (N, N) of one broadcast frame."""
        m = self.margin_db(xy)
        edge = math.log(1.0 / self.min_quality - 1.0)
        with np.errstate(over="ignore", invalid="ignore"):
            q = 1.0 / (1.0 + np.exp(edge - m / self.fade_db))
        np.fill_diagonal(q, 0.0)
        return np.asarray(q, dtype=np.float64)


RadioModel = DiskRadio | LogDistanceRadio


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
