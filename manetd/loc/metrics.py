"""Estimate against truth: position and heading error figures of a run (m, rad),
for simulator reports and tests."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from manetd.geometry import FloatArray, Pose, wrap_angle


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
        e = np.array([estimate.x_m - truth.x_m, estimate.y_m - truth.y_m,
                      wrap_angle(estimate.theta_rad - truth.theta_rad)])
        pos = math.hypot(float(e[0]), float(e[1]))
        self._pos.append(pos)
        self._head.append(float(e[2]))
        if covariance is not None:
            self._nees.append(float(e @ np.linalg.solve(covariance, e)))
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
