"""Localization on a known map: odometry noise model, laser line extraction and a
line-feature EKF (SI units: m, rad).

Public API: :class:`LineEkf` (``predict``, ``predict_delta``, ``update``, ``pose``,
``covariance``, ``health``), :class:`~manetd.loc.wheelekf.WheelEkf` (the filter as
the daemon and the simulator feed it: wheel travel and scans), :class:`LocParams`, :class:`UpdateReport`,
:class:`LocHealth`, :class:`LocInputError`, :func:`extract_lines`,
:func:`sample_noisy_delta` / :func:`sample_noisy_wheels` (odometry as the filter
models it, for simulators) and :class:`PoseErrorStats` (estimate against truth).
"""

from manetd.loc.ekf import LineEkf, UpdateReport
from manetd.loc.errors import LocInputError
from manetd.loc.health import LocHealth
from manetd.loc.lines import LineSet, extract_lines
from manetd.loc.metrics import PoseErrorStats, PoseErrorSummary
from manetd.loc.odometry import (
    OdometryDelta,
    compose,
    delta_from_wheels,
    sample_noisy_delta,
    sample_noisy_wheels,
)
from manetd.loc.params import LocParams

__all__ = [
    "LineEkf",
    "LineSet",
    "LocHealth",
    "LocInputError",
    "LocParams",
    "OdometryDelta",
    "PoseErrorStats",
    "PoseErrorSummary",
    "UpdateReport",
    "compose",
    "delta_from_wheels",
    "extract_lines",
    "sample_noisy_delta",
    "sample_noisy_wheels",
]
