"""The on-path scenario: equal distance from predecessor and successor first, the line
through them second; the robot converges to their midpoint, as a point and as a
Khepera III driven through the unicycle and wheel layers."""

from __future__ import annotations

import math

import pytest

from manetd.control import (
    DriveGeometry,
    equal_distance_task,
    line_task,
    nsb,
    point_velocity_to_wheels,
    saturate,
    wheels_to_unicycle,
)
from manetd.geometry import wrap_angle

P1 = (0.0, 0.0)  # predecessor (towards the base), m
P2 = (2.0, 1.0)  # successor (towards the agent), m
MID = (1.0, 0.5)


def on_path_velocity(x: float, y: float) -> tuple[float, float]:
    tasks = [
        equal_distance_task(x, y, *P1, *P2, 0.5),
        line_task(x, y, *P1, *P2, 1.0),
    ]
    return saturate(*nsb(tasks), 0.2)


@pytest.mark.parametrize("start", [(1.7, -0.8), (-0.5, 1.5), (1.0, 0.5), (3.0, 3.0)])
def test_point_converges_to_the_midpoint(start: tuple[float, float]) -> None:
    x, y = start
    dt = 0.05
    for _ in range(1200):  # 60 s
        vx, vy = on_path_velocity(x, y)
        x += vx * dt
        y += vy * dt
    assert math.hypot(x - MID[0], y - MID[1]) < 1e-3


def test_equal_distance_has_priority_over_the_line() -> None:
    """Along the way the equal-distance error never grows: the line task acts only in
    the equal-distance task's null space (along the bisector), and saturation only
    scales the velocity."""
    x, y = 1.7, -0.8
    dt = 0.05

    def sigma(x: float, y: float) -> float:
        return (x - P1[0]) ** 2 + (y - P1[1]) ** 2 - (x - P2[0]) ** 2 - (y - P2[1]) ** 2

    prev = abs(sigma(x, y))
    for _ in range(400):
        vx, vy = on_path_velocity(x, y)
        x += vx * dt
        y += vy * dt
        now = abs(sigma(x, y))
        assert now <= prev + 1e-12
        prev = now


def test_khepera_drives_its_lookahead_point_to_the_midpoint() -> None:
    """Full chain: NSB -> saturate -> unicycle -> wheels (with wheel saturation) ->
    differential-drive kinematics; the controlled look-ahead point ends at the midpoint."""
    geom = DriveGeometry()
    x, y, theta = 1.8, -0.6, 2.5  # axle centre (m), heading (rad)
    dt = 0.02
    for _ in range(4000):  # 80 s
        bx = x + geom.lookahead_m * math.cos(theta)
        by = y + geom.lookahead_m * math.sin(theta)
        vx, vy = on_path_velocity(bx, by)
        left, right = point_velocity_to_wheels(vx, vy, theta, geom)
        assert max(abs(left), abs(right)) <= geom.wheel_max_radps * (1 + 1e-12)
        v, w = wheels_to_unicycle(left, right, geom.wheel_radius_m, geom.axle_m)
        x += v * math.cos(theta) * dt
        y += v * math.sin(theta) * dt
        theta = wrap_angle(theta + w * dt)
    bx = x + geom.lookahead_m * math.cos(theta)
    by = y + geom.lookahead_m * math.sin(theta)
    assert math.hypot(bx - MID[0], by - MID[1]) < 2e-3
