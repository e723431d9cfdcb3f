"""Differential-drive (unicycle) kinematics of a simulated Khepera III (SI units).

The simulator receives wheel speeds (rad/s) exactly as a real robot's motor driver
would, and integrates them here. :func:`integrate_wheels` is exact for constant wheel
speeds over the step (motion along an arc); the twist of the wheel speeds is the
controller's own forward kinematics (:func:`manetd.control.unicycle.wheels_to_unicycle`).
"""

from __future__ import annotations

import math

from manetd.control.unicycle import wheels_to_unicycle
from manetd.geometry import Pose, wrap_angle
from manetd.sim.jit import compiled


@compiled
def arc_step(theta_rad: float, v_mps: float, w_radps: float, dt_s: float) -> tuple[float, float, float]:
    """``(dx_m, dy_m, dtheta_rad)`` of a body at heading ``theta_rad`` moving with constant
    forward speed ``v_mps`` (m/s) and yaw rate ``w_radps`` (rad/s) for ``dt_s`` (s): an
    arc, or a straight line when w ~ 0. Compiled, so that the physics step's loop
    kernel (:mod:`manetd.sim.motion_kernel`) calls the same arithmetic natively."""
    dth = w_radps * dt_s
    if abs(dth) < 1e-9:
        dx = v_mps * dt_s * math.cos(theta_rad + 0.5 * dth)
        dy = v_mps * dt_s * math.sin(theta_rad + 0.5 * dth)
    else:
        rad = v_mps / w_radps
        dx = rad * (math.sin(theta_rad + dth) - math.sin(theta_rad))
        dy = -rad * (math.cos(theta_rad + dth) - math.cos(theta_rad))
    return dx, dy, dth


def integrate_twist(pose: Pose, v_mps: float, w_radps: float, dt_s: float) -> Pose:
    """Pose after moving with constant forward speed ``v_mps`` (m/s) and yaw rate
    ``w_radps`` (rad/s) for ``dt_s`` (s) (:func:`arc_step`)."""
    dx, dy, dth = arc_step(pose.theta_rad, v_mps, w_radps, dt_s)
    return Pose(pose.x_m + dx, pose.y_m + dy, wrap_angle(pose.theta_rad + dth))


def integrate_wheels(pose: Pose, left_radps: float, right_radps: float,
                     wheel_radius_m: float, axle_m: float, dt_s: float) -> Pose:
    """Pose after ``dt_s`` (s) with constant wheel speeds (rad/s)."""
    v, w = wheels_to_unicycle(left_radps, right_radps, wheel_radius_m, axle_m)
    return integrate_twist(pose, v, w, dt_s)
