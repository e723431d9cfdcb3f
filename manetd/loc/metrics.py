"""Estimate against truth: position and heading error figures of a run (m, rad),
for simulator reports and tests."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from manetd.geometry import FloatArray, Pose, wrap_angle
from manetd.loc.smallmat import inverse_sym3


@dataclass(frozen=True)
class PoseErrorSummary:
    """``samples``; position RMSE, maximum and final error (m); heading RMSE and
    maximum (rad); ``nees_within`` share of samples whose NEES (3 dof) lies below
    ``nees_bound`` (nan when no covariance was given) and ``mean_nees``."""

    samples: int
    position_rmse_m: float
    position_max_m: float
    position_final_m: float
    heading_rmse_rad: float
    heading_max_rad: float
    mean_nees: float
    nees_within: float
    nees_bound: float


@dataclass
class PoseErrorStats:
    """Collects the error of an estimate against the true pose, one sample at a
    time; ``nees_bound`` is the chi-square (3 dof) bound, default 95 %: 7.815."""

    nees_bound: float = 7.815
    _pos: list[float] = field(default_factory=list)
    _head: list[float] = field(default_factory=list)
    _nees: list[float] = field(default_factory=list)

    def add(self, truth: Pose, estimate: Pose, covariance: FloatArray | None = None) -> float:
        """Record one sample; returns the position error (m). With ``covariance``
        (3x3) the normalised estimation error squared is recorded too."""
        ex, ey = estimate.x_m - truth.x_m, estimate.y_m - truth.y_m
        eth = wrap_angle(estimate.theta_rad - truth.theta_rad)
        pos = math.hypot(ex, ey)
        self._pos.append(pos)
        self._head.append(eth)
        if covariance is not None:
            i00, i01, i02, i11, i12, i22 = inverse_sym3(np.asarray(covariance).tolist())
            self._nees.append(ex * (i00 * ex + 2.0 * (i01 * ey + i02 * eth))
                              + ey * (i11 * ey + 2.0 * i12 * eth) + i22 * eth * eth)
        return pos

    @property
    def position_errors_m(self) -> FloatArray:
        """Position error (m) of every sample, in order (error against time)."""
        return np.asarray(self._pos, dtype=np.float64)

    def summary(self) -> PoseErrorSummary:
        """Figures over all samples (nan without samples)."""
        n = len(self._pos)
        if n == 0:
            nan = math.nan
            return PoseErrorSummary(0, nan, nan, nan, nan, nan, nan, nan, self.nees_bound)
        p = np.asarray(self._pos)
        h = np.asarray(self._head)
        ne = np.asarray(self._nees)
        return PoseErrorSummary(
            samples=n, position_rmse_m=float(np.sqrt(np.mean(p * p))),
            position_max_m=float(p.max()), position_final_m=float(p[-1]),
            heading_rmse_rad=float(np.sqrt(np.mean(h * h))),
            heading_max_rad=float(np.abs(h).max()),
            mean_nees=float(ne.mean()) if ne.size else math.nan,
            nees_within=float(np.mean(ne <= self.nees_bound)) if ne.size else math.nan,
            nees_bound=self.nees_bound)
