"""Configuration of the line-feature EKF (SI units: m, rad), loadable with
:func:`manetd.yamlconf.build`::

    from manetd.yamlconf import build
    params = build(LocParams, {"odometry": {"sigma_dist_1m_m": 0.02}}, "robot.yaml", "loc")

Every field has a default, so ``LocParams()`` is the documented model:

- odometry: independent increments, so the variance of the travelled distance
  grows linearly with distance (``sigma_dist_1m_m`` = 0.02 m after 1 m: 2 % of
  distance over a metre), heading variance grows linearly with distance
  (``sigma_heading_1m_rad`` = 1 deg after 1 m) and with the angle turned
  (``sigma_heading_1rad_rad``). That part does not depend on the odometry rate.
  Optionally (``wheel_frac``, default 0) each wheel's travel per reading also gets
  an error proportional to it, like the simulator's ``wheel_noise``.
- at rest (``still``): a scan is fused only while the covariance is above a floor,
  as repeated views of the same walls do not carry independent errors.
- laser: range noise standard deviation ``max(sigma_range_m, sigma_range_frac *
  range)`` (URG-04LX: 10 mm up to 1 m, 1 % beyond); returns below
  ``min_range_m`` (the URG's error codes, < 20 mm), above ``max_range_m`` or
  not finite are skipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from manetd.yamlconf import ConfigError


@dataclass(frozen=True)
class OdometryNoise:
    """Odometry noise model: standard deviations accumulated over 1 m of travel or
    1 rad of turning; variances add along the path (random walk)."""

    sigma_dist_1m_m: float = field(default=0.02, metadata={"gt": 0.0, "unit": "m",
                                   "doc": "distance error std after 1 m travelled"})
    sigma_heading_1m_rad: float = field(default=math.radians(1.0), metadata={
        "ge": 0.0, "unit": "rad", "doc": "heading error std after 1 m travelled"})
    sigma_heading_1rad_rad: float = field(default=0.02, metadata={
        "ge": 0.0, "unit": "rad", "doc": "heading error std after turning 1 rad"})
    sigma_lateral_1m_m: float = field(default=0.002, metadata={
        "ge": 0.0, "unit": "m", "doc": "sideways slip std after 1 m travelled"})
    wheel_frac: float = field(default=0.0, metadata={
        "ge": 0.0, "le": 1.0, "doc": "std of each wheel's travel per odometry reading as a "
                                     "fraction of it (manetd.sim's wheel_noise when "
                                     "odometry is read every tick); depends on the rate"})
    axle_m: float = field(default=0.0885, metadata={
        "gt": 0.0, "unit": "m", "doc": "axle length for wheel_frac when odometry comes as "
                                      "a displacement (predict_delta)"})


@dataclass(frozen=True)
class LaserModel:
    """Range noise, valid span and mounting pose of the laser in the robot frame."""

    sigma_range_m: float = field(default=0.01, metadata={"gt": 0.0, "unit": "m"})
    sigma_range_frac: float = field(default=0.01, metadata={"ge": 0.0,
                                    "doc": "range noise std as a fraction of the range"})
    min_range_m: float = field(default=0.02, metadata={"ge": 0.0, "unit": "m",
                               "doc": "shorter returns are error codes"})
    max_range_m: float = field(default=5.6, metadata={"gt": 0.0, "unit": "m"})
    mount_x_m: float = field(default=0.0, metadata={"unit": "m"})
    mount_y_m: float = field(default=0.0, metadata={"unit": "m"})
    mount_theta_rad: float = field(default=0.0, metadata={"unit": "rad"})


@dataclass(frozen=True)
class LineExtraction:
    """Split-and-merge thresholds."""

    break_gap_m: float = field(default=0.12, metadata={"gt": 0.0, "unit": "m",
                               "doc": "a gap between neighbouring points above this "
                                      "(plus break_gap_frac * range) starts a new cluster"})
    break_gap_frac: float = field(default=0.05, metadata={"ge": 0.0})
    split_dist_m: float = field(default=0.04, metadata={"gt": 0.0, "unit": "m",
                                "doc": "a point farther from its piece's line than this "
                                       "and split_sigmas range sigmas splits the piece"})
    split_sigmas: float = field(default=4.0, metadata={"ge": 0.0})
    min_points: int = field(default=8, metadata={"ge": 3})
    min_length_m: float = field(default=0.25, metadata={"gt": 0.0, "unit": "m"})
    end_sigma_m: float = field(default=0.01, metadata={
        "ge": 0.0, "unit": "m", "doc": "std of the sideways error of a segment's end "
                                      "point: a corner point of the next wall or a mixed "
                                      "pixel that passed the end test"})
    end_sigma_frac: float = field(default=0.01, metadata={
        "ge": 0.0, "doc": "the same as a fraction of the end point's range (the larger "
                          "of the two counts)"})


@dataclass(frozen=True)
class Matching:
    """Data association of extracted lines with map walls."""

    gate_chi2: float = field(default=9.21, metadata={"gt": 0.0,
                             "doc": "Mahalanobis gate, chi-square with 2 dof (9.21 = 99 %)"})
    overlap_margin_m: float = field(default=0.3, metadata={"ge": 0.0, "unit": "m",
                                    "doc": "an observed segment may overhang its wall by this"})
    map_sigma_r_m: float = field(default=0.01, metadata={"ge": 0.0, "unit": "m",
                                 "doc": "map wall position error std"})
    map_sigma_alpha_rad: float = field(default=math.radians(0.3), metadata={
        "ge": 0.0, "unit": "rad", "doc": "map wall direction error std"})


@dataclass(frozen=True)
class HealthLimits:
    """When the estimate is reported unhealthy (see :mod:`manetd.loc.health`)."""

    window_scans: int = field(default=10, metadata={"ge": 1,
                              "doc": "scans over which the figures are taken"})
    max_scans_unmatched: int = field(default=10, metadata={"ge": 1,
                                     "doc": "consecutive scans without a match: odometry only"})
    confirm_scans: int = field(default=3, metadata={"ge": 1,
                               "doc": "scans in a row a window rule must hold"})
    max_mean_nis: float = field(default=6.0, metadata={"gt": 0.0,
                                "doc": "mean normalised innovation (2 dof, expected 2)"})
    max_unmatched_frac: float = field(default=0.5, metadata={"gt": 0.0, "le": 1.0,
                                      "doc": "share of the long lines' length that fits "
                                             "no wall"})
    long_line_m: float = field(default=0.6, metadata={"gt": 0.0, "unit": "m",
                               "doc": "lines at least this long count in max_unmatched_frac"})
    max_weak_unmatched_frac: float = field(default=0.7, metadata={
        "gt": 0.0, "le": 1.0, "doc": "share of the lines across the weakest matched "
                                     "direction that fit no wall"})
    min_weak_sigma_m: float = field(default=0.02, metadata={
        "gt": 0.0, "unit": "m", "doc": "the share counts once the window's lines would "
                                      "fix the weakest direction this well"})
    weak_max_sigma_alpha_rad: float = field(default=math.radians(2.0), metadata={
        "gt": 0.0, "unit": "rad", "doc": "only lines whose direction is known this well "
                                        "count in max_weak_unmatched_frac"})
    max_position_sigma_m: float = field(default=0.3, metadata={"gt": 0.0, "unit": "m"})
    max_heading_sigma_rad: float = field(default=math.radians(10.0), metadata={
        "gt": 0.0, "unit": "rad"})


@dataclass(frozen=True)
class StillUpdate:
    """When a scan taken at rest is fused (see :meth:`manetd.loc.ekf.LineEkf.update`).

    A robot whose estimate lies less than ``min_travel_m`` and ``min_turn_rad`` from
    where the last scan was fused (net: jitter on the spot counts as rest) sees the
    same points of the same walls again: the scan's error is mostly the previous
    one's (line fits biased by a corner point, the map's own error), not independent
    of it. Fusing every such scan as new information shrinks the covariance without bound while the robot
    stands (a few mm of error then reads as tens of sigmas). At rest a scan is
    therefore fused only while the position standard deviation exceeds
    ``sigma_xy_m`` or the heading's exceeds ``sigma_theta_rad`` (an uncertain robot
    still converges standing); it is matched all the same, for the health figures.
    """

    min_travel_m: float = field(default=0.01, metadata={"ge": 0.0, "unit": "m"})
    min_turn_rad: float = field(default=0.01, metadata={"ge": 0.0, "unit": "rad"})
    sigma_xy_m: float = field(default=0.005, metadata={"ge": 0.0, "unit": "m"})
    sigma_theta_rad: float = field(default=math.radians(0.1), metadata={"ge": 0.0,
                                                                        "unit": "rad"})


@dataclass(frozen=True)
class LocParams:
    """Everything the line-feature EKF needs besides the map and the initial pose."""

    odometry: OdometryNoise = field(default_factory=OdometryNoise)
    laser: LaserModel = field(default_factory=LaserModel)
    lines: LineExtraction = field(default_factory=LineExtraction)
    matching: Matching = field(default_factory=Matching)
    health: HealthLimits = field(default_factory=HealthLimits)
    still: StillUpdate = field(default_factory=StillUpdate)
    initial_sigma_xy_m: float = field(default=0.05, metadata={"gt": 0.0, "unit": "m"})
    initial_sigma_theta_rad: float = field(default=math.radians(3.0), metadata={
        "gt": 0.0, "unit": "rad"})

    def validate(self) -> None:
        """Cross-field checks (called by :func:`manetd.yamlconf.build`)."""
        if self.laser.max_range_m <= self.laser.min_range_m:
            raise ConfigError("", "laser.max_range_m", "must exceed laser.min_range_m",
                              "set max_range_m to the laser's range (URG-04LX: 5.6)")
