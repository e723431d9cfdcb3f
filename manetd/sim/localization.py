"""Localization of the simulated robots: a line-feature EKF beside pure dead reckoning.

Used when a scenario sets ``odometry.pose_source: ekf``. Every mobile node that
senses (support robots and agent) gets a :class:`NodeLocalizer`:

- each tick the true wheel speeds (rad/s) are read with the robot's systematic
  error (:class:`manetd.sim.odometry.WheelCalibration`, drawn once per robot when
  ``sigma_scale`` or ``sigma_wheel_mismatch`` is set; the EKF is not told it) and
  random noise by :func:`manetd.sim.odometry.read_wheels` (``wheel_noise`` times
  their value, and ``sigma_dist_1m_m`` of distance after 1 m), and the same noisy,
  biased reading feeds both the EKF's prediction (wheel travels ``w r dt`` in m,
  :class:`manetd.loc.wheelekf.WheelEkf`, as the daemon feeds it) and a
  dead-reckoning estimate integrated by the world's kinematics;
- every laser scan corrects the EKF (:meth:`~manetd.loc.ekf.LineEkf.update`);
- the Brain gets the EKF pose (:attr:`NodeLocalizer.pose`);
- :class:`~manetd.loc.metrics.PoseErrorStats` of the EKF and of dead reckoning
  against the true pose are taken every tick, and a track (time, true, estimated
  and dead-reckoning positions in m, EKF position error in m) every trace period
  for the report's plot.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from manetd.geometry import FloatArray, Pose
from manetd.loc.metrics import PoseErrorStats
from manetd.loc.params import LocParams
from manetd.loc.wheelekf import WheelEkf
from manetd.sim.lines_kernel import line_extractor
from manetd.sim.matching_kernel import line_matcher
from manetd.sim.odometry import Odometry, WheelCalibration
from manetd.worldmap import WorldMap

TRACK_COLUMNS = ("t_s", "true_x_m", "true_y_m", "ekf_x_m", "ekf_y_m", "dr_x_m", "dr_y_m",
                 "ekf_error_m", "dr_error_m")
"""Columns of :meth:`NodeLocalizer.track` (s, then m)."""


class NodeLocalizer:
    """EKF and dead-reckoning pose estimates of one simulated node (m, rad).

    Parameters
    ----------
    world_map:
        The map the EKF matches its lines against (the simulator's own map).
    start:
        The true start pose, which both estimates start from.
    params:
        The EKF's configuration (the scenario's ``localization:`` section).
    wheel_radius_m, axle_m:
        Drive geometry (m).
    wheel_noise, sigma_dist_1m_m:
        Odometry noise (:func:`manetd.sim.odometry.read_wheels`): each wheel speed
        reading's std as a fraction of it; distance error std (m) after 1 m.
    rng:
        Random source of the wheel noise and of the calibration.
    sigma_scale, sigma_wheel_mismatch:
        Standard deviations (fractions) of the robot's systematic odometry error,
        drawn once here (:meth:`manetd.sim.odometry.WheelCalibration.draw`, kept as
        :attr:`calibration`); 0: none.
    """

    def __init__(self, world_map: WorldMap, start: Pose, params: LocParams,
                 wheel_radius_m: float, axle_m: float, wheel_noise: float,
                 rng: np.random.Generator, sigma_dist_1m_m: float = 0.0,
                 sigma_scale: float = 0.0, sigma_wheel_mismatch: float = 0.0) -> None:
        self.filter = WheelEkf(world_map, start, params, axle_m,
                               line_extractor(params.laser, params.lines), line_matcher())
        """The filter, fed as the daemon feeds it (:mod:`manetd.loc.wheelekf`), its
        line extraction and matching compiled when numba is there
        (:mod:`manetd.sim.lines_kernel`, :mod:`manetd.sim.matching_kernel`)."""
        self.ekf = self.filter.ekf
        self.odometer = Odometry(start, wheel_radius_m, axle_m, wheel_noise, rng, sigma_dist_1m_m,
                                 sigma_scale, sigma_wheel_mismatch)
        """The robot's wheel odometry; its pose is dead reckoning alone."""
        self.travelled_m = 0.0
        """Distance (m) the robot truly travelled: the length of its true path
        between samples (:meth:`sample`)."""
        self._last_truth = start
        self.ekf_stats = PoseErrorStats()
        self.dr_stats = PoseErrorStats()
        self.scans = 0
        """Scans given to the EKF."""
        self.matched_scans = 0
        """Scans of which at least one line matched a wall."""
        self.unhealthy_samples = 0
        """Samples at which the EKF reported itself unhealthy."""
        self._track: list[tuple[float, ...]] = []
        self._pose = start

    @property
    def pose(self) -> Pose:
        """The EKF's pose estimate (what the Brain gets)."""
        return self._pose

    @property
    def dead_reckoning(self) -> Pose:
        """The pose from odometry alone (m, rad)."""
        return self.odometer.pose

    @property
    def calibration(self) -> WheelCalibration:
        """This robot's systematic odometry error (the EKF does not know it)."""
        return self.odometer.calibration

    def odometry(self, left_radps: float, right_radps: float, dt_s: float) -> None:
        """One tick of true wheel speeds (rad/s) over ``dt_s`` (s): read with noise,
        predict the EKF and integrate dead reckoning with the same reading."""
        odo = self.odometer
        left_radps, right_radps = odo.read(left_radps, right_radps, dt_s)
        r = odo.wheel_radius_m
        self.filter.wheels(left_radps * r * dt_s, right_radps * r * dt_s)
        odo.integrate(left_radps, right_radps, dt_s)
        self._pose = self.ekf.pose

    def scan(self, ranges_m: FloatArray, angles_rad: FloatArray) -> None:
        """Correct the EKF with one scan (``inf``: no return)."""
        rep = self.filter.scan(ranges_m, angles_rad)
        self.scans += 1
        if rep is not None and rep.matched:
            self.matched_scans += 1
        self._pose = self.ekf.pose

    def sample(self, t_s: float, truth: Pose, keep_track: bool) -> None:
        """Record the error of both estimates against ``truth``; with ``keep_track``
        also a row of :meth:`track`."""
        e = self.ekf_stats.add(truth, self._pose, self.ekf.covariance)
        d = self.dr_stats.add(truth, self.dead_reckoning)
        last = self._last_truth
        self.travelled_m += math.hypot(truth.x_m - last.x_m, truth.y_m - last.y_m)
        self._last_truth = truth
        if not self.ekf.health().healthy:
            self.unhealthy_samples += 1
        if keep_track:
            dr = self.dead_reckoning
            self._track.append((t_s, truth.x_m, truth.y_m, self._pose.x_m, self._pose.y_m,
                                dr.x_m, dr.y_m, e, d))

    def track(self) -> FloatArray:
        """(n, 9) array, columns :data:`TRACK_COLUMNS`."""
        if not self._track:
            return np.zeros((0, len(TRACK_COLUMNS)))
        return np.asarray(self._track, dtype=np.float64)

    def figures(self) -> dict[str, Any]:
        """Per-node figures for ``metrics.json`` (m, rad; ``*_deg`` in degrees)."""
        s = self.ekf_stats.summary()
        d = self.dr_stats.summary()
        n = s.samples
        return {
            "position_rmse_m": s.position_rmse_m,
            "position_max_m": s.position_max_m,
            "position_final_m": s.position_final_m,
            "heading_rmse_rad": s.heading_rmse_rad,
            "heading_rmse_deg": math.degrees(s.heading_rmse_rad),
            "heading_max_rad": s.heading_max_rad,
            "nees_within_95": s.nees_within,
            "dead_reckoning_final_m": d.position_final_m,
            "dead_reckoning_rmse_m": d.position_rmse_m,
            "dead_reckoning_max_m": d.position_max_m,
            "dead_reckoning_heading_rmse_rad": d.heading_rmse_rad,
            "travelled_m": self.travelled_m,
            "odometry_scale_error": self.calibration.scale_error,
            "odometry_heading_drift_rad_per_m": self.calibration.heading_drift_rad_per_m(
                self.odometer.axle_m),
            "scans": self.scans,
            "matched_scan_fraction": self.matched_scans / self.scans if self.scans else math.nan,
            "unhealthy_fraction": self.unhealthy_samples / n if n else math.nan,
            "samples": n,
        }
