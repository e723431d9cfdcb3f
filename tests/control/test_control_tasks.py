"""Task functions: sigma, Jacobians (finite differences), errors, convergence, degenerate cases."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from manetd.control import (
    Task,
    TaskError,
    avoidance_task,
    distance_task,
    equal_distance_task,
    goal_task,
    line_task,
    nsb,
    task_velocity,
)
from manetd.geometry import Obstacle

coord = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)
H = 1e-6  # m, finite-difference step

SigmaFn = Callable[[float, float], float]
TaskFn = Callable[[float, float], Task]


def sigma_from_task(make: TaskFn, sigma_d: float) -> SigmaFn:
    """The task's own sigma, read back from its error e = Lambda (sigma_d - sigma)
    (tasks are built with Lambda = 1 and sigma_d_dot = 0)."""
    return lambda x, y: sigma_d - make(x, y).e[0]


def assert_jacobian_matches(
    make: TaskFn, sigma: SigmaFn, px: float, py: float, curvature_per_m: float = 0.0
) -> None:
    """Central differences of sigma == J; the difference's own error is rounding plus,
    where the curvature of sigma jumps (distance to a segment at an endpoint's edge),
    about H times the curvature (1/m)."""
    (jx, jy), = make(px, py).J
    fx = (sigma(px + H, py) - sigma(px - H, py)) / (2 * H)
    fy = (sigma(px, py + H) - sigma(px, py - H)) / (2 * H)
    tol = 1e-6 * max(1.0, math.hypot(jx, jy)) + 2.0 * H * curvature_per_m
    assert jx == pytest.approx(fx, abs=tol)
    assert jy == pytest.approx(fy, abs=tol)


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, st.floats(0.0, 3.0))
def test_distance_task(px: float, py: float, cx: float, cy: float, d_des: float) -> None:
    assume(math.hypot(px - cx, py - cy) > 1e-2)

    def make(x: float, y: float) -> Task:
        return distance_task(x, y, cx, cy, d_des, 1.0)

    sigma = sigma_from_task(make, d_des)
    assert sigma(px, py) == pytest.approx(math.hypot(px - cx, py - cy), abs=1e-12)
    assert_jacobian_matches(make, sigma, px, py)


def test_distance_task_desired_rate_and_gain() -> None:
    t = distance_task(3.0, 4.0, 0.0, 0.0, 2.0, 0.5, d_des_dot_mps=0.1, name="d")
    assert t.J == ((0.6, 0.8),)
    assert t.e == (pytest.approx(0.1 + 0.5 * (2.0 - 5.0)),)
    assert t.name == "d"


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, coord, coord)
def test_equal_distance_task(px: float, py: float, x1: float, y1: float, x2: float, y2: float) -> None:
    def make(x: float, y: float) -> Task:
        return equal_distance_task(x, y, x1, y1, x2, y2, 1.0)

    sigma = sigma_from_task(make, 0.0)
    expected = (px - x1) ** 2 + (py - y1) ** 2 - (px - x2) ** 2 - (py - y2) ** 2
    assert sigma(px, py) == pytest.approx(expected, abs=1e-9)
    (jx, jy), = make(px, py).J
    assert (jx, jy) == (2 * (x2 - x1), 2 * (y2 - y1))
    assert_jacobian_matches(make, sigma, px, py)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.05, 0.95), st.floats(0.0, 1.0), coord, coord, coord, coord)
def test_equal_distance_task_with_a_share(share: float, along: float, x1: float, y1: float,
                                          x2: float, y2: float) -> None:
    # the error is zero on the line perpendicular to p1-p2 at the share, and has the
    # sign that moves a point of the segment towards it
    assume(math.hypot(x2 - x1, y2 - y1) > 1e-2)
    on = (x1 + share * (x2 - x1), y1 + share * (y2 - y1))
    t = equal_distance_task(on[0], on[1], x1, y1, x2, y2, 1.0, share=share)
    scale = (x2 - x1) ** 2 + (y2 - y1) ** 2
    assert abs(t.e[0]) <= 1e-9 * max(1.0, scale)
    p = (x1 + along * (x2 - x1), y1 + along * (y2 - y1))
    t = equal_distance_task(p[0], p[1], x1, y1, x2, y2, 1.0, share=share)
    (jx, jy), = t.J
    step = t.e[0] / (jx * jx + jy * jy)  # J^+ e along J: the share of p1-p2 it moves
    assert step * 2.0 == pytest.approx(share - along, abs=1e-6)


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, coord, coord)
def test_line_task(px: float, py: float, x1: float, y1: float, x2: float, y2: float) -> None:
    assume(math.hypot(x2 - x1, y2 - y1) > 1e-3)

    def make(x: float, y: float) -> Task:
        return line_task(x, y, x1, y1, x2, y2, 1.0)

    sigma = sigma_from_task(make, 0.0)
    # |sigma| is the distance from the infinite line
    cross = (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1)
    assert abs(sigma(px, py)) == pytest.approx(abs(cross) / math.hypot(x2 - x1, y2 - y1), abs=1e-9)
    assert_jacobian_matches(make, sigma, px, py)


@settings(max_examples=300, deadline=None)
@given(coord, coord, coord, coord, coord, coord, st.floats(0.0, 1.0))
def test_avoidance_task(
    px: float, py: float, x1: float, y1: float, x2: float, y2: float, d_safe: float
) -> None:
    obstacle = Obstacle(x1, y1, x2, y2)
    qx, qy = obstacle.closest_point(px, py)
    d = math.hypot(px - qx, py - qy)
    assume(d > 1e-2)

    def make(x: float, y: float) -> Task:
        return avoidance_task(x, y, obstacle, d_safe, 1.0)

    sigma = sigma_from_task(make, d_safe)
    # brute-force distance to the segment
    ts = (i / 2000 for i in range(2001))
    dist = min(math.hypot(px - (x1 + t * (x2 - x1)), py - (y1 + t * (y2 - y1))) for t in ts)
    assert sigma(px, py) <= dist + 1e-12
    assert sigma(px, py) == pytest.approx(dist, abs=5e-3 * max(1.0, math.hypot(x2 - x1, y2 - y1)))
    assert_jacobian_matches(make, sigma, px, py, curvature_per_m=1.0 / d)


def test_avoidance_task_point_obstacle_points_away() -> None:
    t = avoidance_task(1.0, 1.0, Obstacle.point(1.0, 0.0), 0.5, 2.0)
    assert t.J == ((0.0, 1.0),)
    assert t.e == (pytest.approx(2.0 * (0.5 - 1.0)),)


def test_goal_task() -> None:
    t = goal_task(1.0, 2.0, 4.0, -2.0, 0.5)
    assert t.J == ((1.0, 0.0), (0.0, 1.0))
    assert t.e == (1.5, -2.0)
    assert task_velocity(t) == (1.5, -2.0)


@pytest.mark.parametrize(
    "task",
    [
        distance_task(1.0, 2.0, 1.0, 2.0, 0.5, 1.0),
        equal_distance_task(0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0),
        line_task(0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0),
        avoidance_task(0.5, 0.0, Obstacle(0.0, 0.0, 1.0, 0.0), 0.2, 1.0),
    ],
    ids=["distance-at-centre", "equal-distance-same-points", "line-same-points", "on-obstacle"],
)
def test_degenerate_geometry_gives_a_zero_row(task: Task) -> None:
    assert task.J == ((0.0, 0.0),)
    assert task_velocity(task) == (0.0, 0.0)
    # ... and leaves the whole plane to the tasks below it
    goal = goal_task(0.0, 0.0, 1.0, 2.0, 1.0)
    assert nsb([task, goal]) == nsb([goal])


def integrate(make: TaskFn, x: float, y: float, t_end_s: float, dt_s: float = 0.01) -> tuple[float, float]:
    """Euler-integrate p_dot = J^+ e of one task."""
    for _ in range(round(t_end_s / dt_s)):
        vx, vy = nsb([make(x, y)])
        x += vx * dt_s
        y += vy * dt_s
    return x, y


@pytest.mark.parametrize(
    ("make", "sigma", "sigma_d"),
    [
        (lambda x, y: distance_task(x, y, 1.0, 1.0, 0.4, 2.0), lambda x, y: math.hypot(x - 1, y - 1), 0.4),
        (
            lambda x, y: equal_distance_task(x, y, 0.0, 0.0, 1.0, 2.0, 2.0),
            lambda x, y: x * x + y * y - (x - 1) ** 2 - (y - 2) ** 2,
            0.0,
        ),
        (
            lambda x, y: line_task(x, y, 0.0, 0.0, 1.0, 2.0, 2.0),
            lambda x, y: (2 * x - y) / math.sqrt(5),
            0.0,
        ),
        (
            lambda x, y: avoidance_task(x, y, Obstacle(0.0, -1.0, 0.0, 1.0), 0.3, 2.0),
            lambda x, y: abs(x),
            0.3,
        ),
    ],
    ids=["distance", "equal-distance", "line", "avoidance"],
)
def test_each_task_alone_converges_at_its_gain(make: TaskFn, sigma: SigmaFn, sigma_d: float) -> None:
    """With Lambda = 2 /s, sigma - sigma_d decays like exp(-2 t); each Euler step of
    0.01 s multiplies it by exactly (1 - 0.02) (sigma is linear along the step)."""
    x0, y0 = 2.0, -0.7
    err0 = sigma(x0, y0) - sigma_d
    x, y = integrate(make, x0, y0, 2.0)
    err = sigma(x, y) - sigma_d
    assert err == pytest.approx(err0 * 0.98**200, rel=1e-6)
    assert abs(0.98**200 / math.exp(-4.0) - 1.0) < 0.05


def test_goal_task_reaches_goal() -> None:
    x, y = integrate(lambda x, y: goal_task(x, y, 1.0, -1.0, 3.0), 0.0, 0.0, 4.0)
    assert math.hypot(x - 1.0, y + 1.0) < 1e-5


NAN = float("nan")
INF = float("inf")


@pytest.mark.parametrize(
    "make",
    [
        lambda: distance_task(NAN, 0.0, 0.0, 0.0, 1.0, 1.0),
        lambda: distance_task(INF, 0.0, 0.0, 0.0, 1.0, 1.0),
        lambda: distance_task(1.0, 0.0, 0.0, 0.0, NAN, 1.0),
        lambda: distance_task(0.0, 0.0, 0.0, 0.0, 1.0, 1.0, d_des_dot_mps=INF),
        lambda: equal_distance_task(0.0, 0.0, 0.0, 0.0, INF, 0.0, 1.0),
        lambda: equal_distance_task(NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0),
        lambda: goal_task(0.0, 0.0, NAN, 0.0, 1.0),
        lambda: goal_task(0.0, 0.0, 1e308, 0.0, 10.0),  # overflows to inf
        lambda: line_task(NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0),
        lambda: line_task(0.0, 0.0, 0.0, 0.0, INF, 0.0, 1.0),
        lambda: avoidance_task(NAN, 0.0, Obstacle.point(0.0, 0.0), 0.1, 1.0),
        lambda: avoidance_task(0.0, 0.0, Obstacle.point(0.0, 0.0), NAN, 1.0),
    ],
)
def test_non_finite_input_raises_task_error_naming_the_task(make: Callable[[], Task]) -> None:
    with pytest.raises(TaskError, match=r"task '\w+': .*not finite"):
        make()
