"""The world's physics step as one loop kernel (compiled by :mod:`manetd.sim.jit`).

:func:`move_bodies` is :meth:`manetd.sim.world.World.step` after its first test: every
mobile body with a wheel command moves along its arc (:func:`manetd.sim.kinematics.integrate_wheels`:
the same compiled :func:`~manetd.sim.kinematics.arc_step`, so the same poses to the bit),
and one that would then overlap a wall or another body stays where it was, turning
only. Done as a few
dozen numpy calls and a Python loop per body, this was about 40 us a tick for the
corridor's five robots; as one loop, a few.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled
from manetd.sim.kinematics import arc_step
from manetd.sim.laser_kernel import IntArray, segment_distance

BoolArray = npt.NDArray[np.bool_]

_TWO_PI = 2.0 * math.pi


@compiled
def wrap_angle(a: float) -> float:
    """:func:`manetd.geometry.wrap_angle`: ``a`` (rad) into (-pi, pi]. IEEE remainder
    by 2 pi (exact, so any correct algorithm gives the same bits: this is CPython's
    ``math.remainder``, which numba lacks)."""
    if not math.isfinite(a):
        return math.nan
    absx = abs(a)
    m = absx % _TWO_PI  # fmod: both operands >= 0
    c = _TWO_PI - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # halfway between two multiples: the even one
        r = m - 2.0 * ((0.5 * (absx - m)) % _TWO_PI)
    w = math.copysign(1.0, a) * r
    return math.pi if w == -math.pi else w


@compiled
def move_bodies(state: FloatArray, wheels: FloatArray, moved: IntArray, gaps: FloatArray,
                walls: FloatArray, radius_m: float, wheel_radius_m: float, axle_m: float,
                reach_m: float, dt_s: float, touching: BoolArray) -> int:
    """Move the bodies ``moved`` (their wheel speeds ``wheels``, rad/s) for ``dt_s`` (s)
    in ``state`` (rows ``x, y, theta``; m, rad), in place. ``gaps`` (m) are the bodies'
    clearances before the step: only one closer than ``reach_m`` (m) to something is
    tested for contact at its new pose, against the walls and the other bodies' new
    poses; a body in contact keeps its position and takes its new heading. ``touching``
    (in contact) is updated; returns the new contacts (bodies that were free)."""
    n = state.shape[0]
    new = state.copy()
    for k in range(moved.size):
        i = moved[k]
        left, right = wheels[i, 0], wheels[i, 1]
        # wheels_to_unicycle, then integrate_twist
        v = 0.5 * wheel_radius_m * (right + left)
        w = wheel_radius_m * (right - left) / axle_m
        th = state[i, 2]
        dx, dy, dth = arc_step(th, v, w, dt_s)
        new[i, 0] = state[i, 0] + dx
        new[i, 1] = state[i, 1] + dy
        new[i, 2] = wrap_angle(th + dth)
    stuck = np.zeros(n, dtype=np.bool_)
    for k in range(moved.size):
        i = moved[k]
        if not gaps[i] < reach_m:
            continue
        px, py = new[i, 0], new[i, 1]
        best = math.inf  # as manetd.sim.gap_kernel.body_gaps at the new poses
        for j in range(walls.shape[0]):
            d = segment_distance(px, py, walls[j, 0], walls[j, 1], walls[j, 2] - walls[j, 0],
                                 walls[j, 3] - walls[j, 1]) - radius_m
            best = min(best, d)
        for m in range(n):
            if m != i:
                d = math.hypot(new[m, 0] - px, new[m, 1] - py) - 2.0 * radius_m
                best = min(best, d)
        stuck[i] = best < 0.0
    contacts = 0
    for k in range(moved.size):
        i = moved[k]
        if stuck[i]:
            if not touching[i]:
                contacts += 1
            touching[i] = True
            state[i, 2] = new[i, 2]  # turning on the spot is always free for a round body
        else:
            touching[i] = False
            state[i, 0], state[i, 1], state[i, 2] = new[i, 0], new[i, 1], new[i, 2]
    return contacts
