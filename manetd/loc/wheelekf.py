"""The one way every driver feeds the line-feature EKF: wheel travel and scans (sans-IO).

A differential-drive robot measures how far each wheel turned (the Khepera III's
encoder counts times the metres per count; the simulator's noisy wheel readings), so
the filter predicts from the two wheel travels (:meth:`LineEkf.predict`, the noise
model's per-wheel ``wheel_frac`` term on the robot's own axle) and not from pose
differences computed from them. :class:`WheelEkf` takes the cumulative travel of
both wheels (m) as the odometry reports it, predicts the increment since the last
reading, and corrects with each new scan. The daemon
(``manetd.daemon.wiring.EkfLocalizer``) and the simulator
(:class:`manetd.sim.localization.NodeLocalizer`) both drive it.
"""

from __future__ import annotations

from collections.abc import Callable

from manetd.geometry import FloatArray, Pose
from manetd.loc.ekf import LineEkf, UpdateReport
from manetd.loc.lines import LineSet
from manetd.loc.matching import Matcher
from manetd.loc.params import LocParams
from manetd.worldmap import WorldMap


class WheelEkf:
    """:class:`LineEkf` on ``world_map`` from ``initial``, fed by wheel travel on an
    axle of ``axle_m`` (m) and laser scans (``extractor``, ``matcher``: as
    :class:`LineEkf`'s)."""

    def __init__(self, world_map: WorldMap, initial: Pose, params: LocParams, axle_m: float,
                 extractor: Callable[[object, object], LineSet] | None = None,
                 matcher: Matcher | None = None) -> None:
        self.ekf = LineEkf(world_map, initial, params, extractor=extractor, matcher=matcher)
        self.axle_m = axle_m
        self._travel: tuple[float, float] | None = None
        self.updates = 0
        """Scans the filter took."""
        self.refused = 0
        """Scans the filter refused (the estimate then rests on odometry)."""

    @property
    def pose(self) -> Pose:
        return self.ekf.pose

    def resume(self, belief: Pose, travel_m: tuple[float, float] | None) -> None:
        """Start again from ``belief``, the estimate when the wheels had travelled
        ``travel_m`` (m; None: from the next reading on). The covariance restarts
        from the params' initial one."""
        self.ekf.reset(belief)
        self._travel = travel_m

    def travel(self, travel_m: tuple[float, float]) -> None:
        """The wheels' cumulative travel (m, left and right): predict the increment
        since the last reading (the first reading only sets the reference)."""
        last, self._travel = self._travel, travel_m
        if last is not None:
            self.wheels(travel_m[0] - last[0], travel_m[1] - last[1])

    def wheels(self, d_left_m: float, d_right_m: float) -> None:
        """Predict one increment of wheel travel (m, signed)."""
        self.ekf.predict(d_left_m, d_right_m, self.axle_m)

    def scan(self, ranges_m: FloatArray, angles_rad: FloatArray) -> UpdateReport | None:
        """Correct with one scan; None (counted in :attr:`refused`) if the filter
        refused it."""
        try:
            rep = self.ekf.update(ranges_m, angles_rad)
        except ValueError:
            self.refused += 1
            return None
        self.updates += 1
        return rep
