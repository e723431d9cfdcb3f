"""Point velocity -> unicycle -> differential-drive wheel speeds (SI units).

The NSB stack commands the velocity (vx, vy) (m/s, world frame) of a point at
look-ahead distance b (m) ahead of the wheel axle of a robot with heading
theta (rad). Feedback linearisation:

    v = cos(theta) vx + sin(theta) vy                 (m/s, forward speed)
    w = (-sin(theta) vx + cos(theta) vy) / b          (rad/s, turn rate)

Wheels of radius r (m) on an axle of length L (m) (distance between the wheel
contact points):

    w_R = (2 v + w L) / (2 r),   w_L = (2 v - w L) / (2 r)   (rad/s)

Saturation scales BOTH wheels by
s = max(1, max(|w_R|, |w_L|) / w_max), which keeps the curvature w / v;
clipping each wheel alone would bend the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = [
    "DriveGeometry",
    "point_to_unicycle",
    "point_velocity_to_wheels",
    "saturate",
    "unicycle_to_wheels",
    "wheels_to_unicycle",
]

_hypot = math.hypot
_cos = math.cos
_sin = math.sin
_isfinite = math.isfinite


def saturate(vx: float, vy: float, v_max_mps: float = 0.2) -> tuple[float, float]:
    """Scale the velocity (m/s) to ``|v| <= v_max_mps`` (m/s) keeping its direction.

    Raises ``ValueError`` for a non-finite velocity or a limit that is not > 0.
    """
    if not (_isfinite(vx) and _isfinite(vy)):
        raise ValueError(f"saturate: velocity is not finite: ({vx!r}, {vy!r}) m/s")
    if not v_max_mps > 0.0:
        raise ValueError(f"saturate: v_max_mps must be > 0 m/s, got {v_max_mps!r}")
    n = _hypot(vx, vy)
    if n <= v_max_mps:
        return vx, vy
    k = v_max_mps / n
    return vx * k, vy * k


def point_to_unicycle(vx: float, vy: float, theta_rad: float, lookahead_m: float) -> tuple[float, float]:
    """Unicycle command ``(v m/s, w rad/s)`` that moves the look-ahead point at
    ``lookahead_m`` (m, > 0) ahead of the axle with world velocity ``(vx, vy)`` (m/s),
    for heading ``theta_rad`` (rad)."""
    if not lookahead_m > 0.0:
        raise ValueError(f"point_to_unicycle: lookahead_m must be > 0 m, got {lookahead_m!r}")
    c = _cos(theta_rad)
    s = _sin(theta_rad)
    return c * vx + s * vy, (c * vy - s * vx) / lookahead_m


def unicycle_to_wheels(
    v_mps: float, w_radps: float, wheel_radius_m: float, axle_m: float, wheel_max_radps: float,
) -> tuple[float, float]:
    """Wheel speeds ``(left, right)`` (rad/s) for forward speed ``v_mps`` (m/s) and turn
    rate ``w_radps`` (rad/s, counter-clockwise positive), scaled down together so
    that neither exceeds ``wheel_max_radps`` (rad/s); the curvature w/v is kept."""
    if not (wheel_radius_m > 0.0 and wheel_max_radps > 0.0):
        raise ValueError(
            f"unicycle_to_wheels: wheel_radius_m ({wheel_radius_m!r} m) and wheel_max_radps "
            f"({wheel_max_radps!r} rad/s) must be > 0"
        )
    two_r = 2.0 * wheel_radius_m
    wl = w_radps * axle_m
    right = (2.0 * v_mps + wl) / two_r
    left = (2.0 * v_mps - wl) / two_r
    big = max(abs(right), abs(left))
    if not _isfinite(big):
        raise ValueError(f"unicycle_to_wheels: command is not finite: v={v_mps!r} m/s, w={w_radps!r} rad/s")
    if big > wheel_max_radps:
        s = wheel_max_radps / big
        return left * s, right * s
    return left, right


def wheels_to_unicycle(
    left_radps: float, right_radps: float, wheel_radius_m: float, axle_m: float
) -> tuple[float, float]:
    """Forward kinematics: ``(v m/s, w rad/s)`` of wheel speeds ``(left, right)`` (rad/s)."""
    if not axle_m > 0.0:
        raise ValueError(f"wheels_to_unicycle: axle_m must be > 0 m, got {axle_m!r}")
    return (
        0.5 * wheel_radius_m * (right_radps + left_radps),
        wheel_radius_m * (right_radps - left_radps) / axle_m,
    )


@dataclass(frozen=True, slots=True)
class DriveGeometry:
    """Differential-drive geometry of one robot (defaults: Khepera III; calibrate).

    Attributes
    ----------
    wheel_radius_m:
        Wheel radius r (m); 41 mm wheel diameter.
    axle_m:
        Axle length L (m): distance between the wheel contact points.
    lookahead_m:
        Look-ahead distance b (m) of the controlled point ahead of the axle.
    wheel_max_radps:
        Largest wheel speed (rad/s); default 0.3 m/s of rim speed.
    """

    wheel_radius_m: float = field(default=0.0205, metadata={"gt": 0.0, "doc": "m"})
    axle_m: float = field(default=0.0885, metadata={"gt": 0.0, "doc": "m"})
    lookahead_m: float = field(default=0.05, metadata={"gt": 0.0, "doc": "m"})
    wheel_max_radps: float = field(default=0.3 / 0.0205, metadata={"gt": 0.0, "doc": "rad/s"})

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "axle_m", "lookahead_m", "wheel_max_radps"):
            value = getattr(self, name)
            if not (_isfinite(value) and value > 0.0):
                raise ValueError(f"DriveGeometry.{name} must be a finite number > 0, got {value!r}")


def point_velocity_to_wheels(
    vx: float, vy: float, theta_rad: float, geom: DriveGeometry
) -> tuple[float, float]:
    """Wheel speeds ``(left, right)`` (rad/s) for point velocity ``(vx, vy)`` (m/s) at
    heading ``theta_rad`` (rad): :func:`point_to_unicycle` then :func:`unicycle_to_wheels`."""
    c = _cos(theta_rad)
    s = _sin(theta_rad)
    v = c * vx + s * vy
    w = (c * vy - s * vx) / geom.lookahead_m
    return unicycle_to_wheels(v, w, geom.wheel_radius_m, geom.axle_m, geom.wheel_max_radps)
