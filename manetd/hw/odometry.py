"""Differential-drive odometry from wheel encoder counts (sans-IO; m, rad).

:class:`EncoderOdometry` takes successive absolute encoder readings (counts, as the
Khepera III ``R`` command returns them), takes the difference modulo the counter
width (so a wrap of the 32-bit counter is a small step, not a jump of 2**32) and
composes the circular arc the two wheel travels describe
(:func:`manetd.loc.odometry.delta_from_wheels`: exact for constant wheel speeds,
however long the step).

The Khepera III counts on the robot whatever its host does, so a daemon that
restarts takes up the odometry where the last one left it: :meth:`EncoderOdometry.resume`
sets the pose and the counts it belongs to, and the next reading integrates the
travel made in between (:mod:`manetd.hw.posestate` keeps both across a restart).
"""

from __future__ import annotations

from manetd.geometry import Pose
from manetd.loc.odometry import compose, delta_from_wheels


def counter_delta(new: int, old: int, bits: int = 32) -> int:
    """Signed difference ``new - old`` of two readings of a ``bits``-wide counter."""
    span = 1 << bits
    half = span >> 1
    return ((new - old + half) % span) - half


class EncoderOdometry:
    """Pose (world frame) from encoder counts.

    Parameters
    ----------
    m_per_count:
        Wheel travel per encoder count (m).
    axle_m:
        Distance between the wheels' contact points (m).
    counter_bits:
        Width of the encoder counters (bits).
    pose:
        Starting pose.
    """

    __slots__ = ("_last", "axle_m", "counter_bits", "distance_m", "m_per_count", "pose", "travel_m")

    def __init__(self, m_per_count: float, axle_m: float, counter_bits: int = 32,
                 pose: Pose | None = None) -> None:
        if m_per_count <= 0.0 or axle_m <= 0.0:
            raise ValueError("m_per_count and axle_m must be > 0")
        self.m_per_count = m_per_count
        self.axle_m = axle_m
        self.counter_bits = counter_bits
        self.pose = pose or Pose(0.0, 0.0, 0.0)
        self.distance_m = 0.0
        self.travel_m = (0.0, 0.0)
        """Signed travel (m) of the left and right wheel integrated so far (what the
        EKF predicts from, :class:`manetd.loc.wheelekf.WheelEkf`)."""
        self._last: tuple[int, int] | None = None

    @property
    def counts(self) -> tuple[int, int] | None:
        """The (left, right) reading :attr:`pose` belongs to (None before the first)."""
        return self._last

    def reset(self, pose: Pose | None = None) -> None:
        """Forget the last reading (the next one only sets the reference)."""
        self._last = None
        if pose is not None:
            self.pose = pose

    def resume(self, pose: Pose, counts: tuple[int, int]) -> None:
        """Take up from ``pose`` at the reading ``counts`` (left, right): the next
        :meth:`update` integrates the travel from ``counts`` to its reading."""
        self.pose = pose
        self._last = (int(counts[0]), int(counts[1]))

    def update(self, left_counts: int, right_counts: int) -> Pose:
        """Integrate the wheel travel since the previous reading; returns the pose."""
        if self._last is None:
            self._last = (left_counts, right_counts)
            return self.pose
        dl = counter_delta(left_counts, self._last[0], self.counter_bits) * self.m_per_count
        dr = counter_delta(right_counts, self._last[1], self.counter_bits) * self.m_per_count
        self._last = (left_counts, right_counts)
        self.pose = compose(self.pose, delta_from_wheels(dl, dr, self.axle_m))
        self.distance_m += abs(0.5 * (dl + dr))
        self.travel_m = (self.travel_m[0] + dl, self.travel_m[1] + dr)
        return self.pose
