"""NSB tasks: task functions sigma(p), their Jacobians J and task errors e (SI units).

A robot's controlled point p = (px, py) (m) moves with velocity v (m/s). A task i
has a task function sigma_i(p), desired value sigma_d, desired rate sigma_d_dot
and gain Lambda_i (1/s). What the priority stack (:mod:`manetd.control.nsb`)
needs from it is

- J_i: the m x 2 Jacobian d sigma_i / d p (rows), and
- e_i = sigma_d_dot + Lambda_i (sigma_d - sigma_i): the m task errors
  (units of sigma per second),

so that v_i = J_i^+ e_i drives sigma_i towards sigma_d. Every function here is
pure and uses plain floats (no numpy): they run on every control tick.

A degenerate geometry (robot exactly on the centre of a distance task, two
coincident points of an equal-distance or line task, robot on an obstacle)
gives a zero Jacobian row: the task then asks for nothing and its null space
is the whole plane. Gains are expected > 0 (1/s). A non-finite input (NaN or
infinite position, gain, distance) raises :class:`TaskError` naming the task;
nothing non-finite ever reaches the priority stack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from manetd.geometry import Obstacle

__all__ = [
    "Task",
    "TaskError",
    "avoidance_task",
    "distance_task",
    "equal_distance_task",
    "goal_task",
    "line_task",
]

_isfinite = math.isfinite
_hypot = math.hypot
_IDENTITY = ((1.0, 0.0), (0.0, 1.0))


class TaskError(ValueError):
    """A task was built from malformed or non-finite values; ``str()`` names the
    task and what was wrong."""


@dataclass(frozen=True, slots=True, init=False)
class Task:
    """One NSB task.

    Attributes
    ----------
    J:
        m x 2 Jacobian rows ``((dsigma_1/dx, dsigma_1/dy), ...)`` (units of sigma per m).
    e:
        m task errors ``e = sigma_d_dot + Lambda (sigma_d - sigma)`` (units of sigma per s).
    name:
        Label for logs and reports.

    Raises :class:`TaskError` when ``J`` and ``e`` disagree in length, a row is not
    2 long, or a value is not a finite number.
    """

    J: tuple[tuple[float, float], ...]
    e: tuple[float, ...]
    name: str = ""

    def __init__(self, J: tuple[tuple[float, float], ...], e: tuple[float, ...], name: str = "") -> None:
        # Hot path (several tasks per control tick): the slot descriptors store the
        # fields directly, which the frozen dataclass's generated __init__ does
        # through a slower object.__setattr__ per field.
        _set_jac(self, J)
        _set_e(self, e)
        _set_name(self, name)
        if len(J) != len(e):
            raise TaskError(f"task {name!r}: {len(J)} Jacobian rows but {len(e)} errors")
        try:
            for (jx, jy), ei in zip(J, e):  # noqa: B905 (lengths checked above)
                if not (_isfinite(jx) and _isfinite(jy) and _isfinite(ei)):
                    raise TaskError(f"task {name!r}: a row is not finite: J={J!r} e={e!r}")
        except (TypeError, ValueError) as exc:
            if isinstance(exc, TaskError):
                raise
            raise TaskError(f"task {name!r}: J must be rows of 2 numbers and e numbers: "
                            f"J={J!r} e={e!r}") from exc

    @property
    def rows(self) -> int:
        """Number m of task rows (dimension of sigma)."""
        return len(self.J)


_set_jac = Task.__dict__["J"].__set__
_set_e = Task.__dict__["e"].__set__
_set_name = Task.__dict__["name"].__set__
_new_task = object.__new__


def _task_unchecked(J: tuple[tuple[float, float], ...], e: tuple[float, ...], name: str) -> Task:
    """A :class:`Task` without the checks, for this package's own hot paths that
    build J and e from values already known to be finite and well shaped."""
    t: Task = _new_task(Task)
    _set_jac(t, J)
    _set_e(t, e)
    _set_name(t, name)
    return t


def distance_task(
    px: float, py: float, cx: float, cy: float, d_des_m: float, gain_per_s: float,
    d_des_dot_mps: float = 0.0, name: str = "distance",
) -> Task:
    """Keep distance ``d_des_m`` (m) from the point ``(cx, cy)`` (m).

    sigma = |p - c| (m), J = r_hat^T with r_hat = (p - c) / |p - c|,
    e = d_des_dot + Lambda (d_des - sigma) (m/s). With p == c the row is (0, 0).
    """
    rx = px - cx
    ry = py - cy
    d = _hypot(rx, ry)
    e = d_des_dot_mps + gain_per_s * (d_des_m - d)
    if d > 0.0 and d - d == 0.0 and e - e == 0.0:  # finite: |r / d| <= 1
        return _task_unchecked(((rx / d, ry / d),), (e,), name)
    return Task(((0.0, 0.0) if d == 0.0 else (rx / d, ry / d),), (e,), name)  # raises if not finite


def equal_distance_task(
    px: float, py: float, x1: float, y1: float, x2: float, y2: float, gain_per_s: float,
    name: str = "equal_distance", share: float = 0.5,
) -> Task:
    """Stay as far from point 1 as from point 2 (on their perpendicular bisector), or,
    with ``share`` s (0..1), on the line perpendicular to p1-p2 through
    ``p1 + s (p2 - p1)``: a share of the way from point 1 to point 2.

    sigma = |p - p1|^2 - |p - p2|^2 (m^2), sigma_d = (2 s - 1) |p2 - p1|^2 (0 at s = 1/2),
    J = 2 [(x2 - x1)  (y2 - y1)] (m), e = Lambda (sigma_d - sigma) (m^2/s).
    """
    ax, ay = px - x1, py - y1
    bx, by = px - x2, py - y2
    sigma = (ax * ax + ay * ay) - (bx * bx + by * by)
    jx = 2.0 * (x2 - x1)
    jy = 2.0 * (y2 - y1)
    want = 0.0 if share == 0.5 else (2.0 * share - 1.0) * 0.25 * (jx * jx + jy * jy)
    e = gain_per_s * (want - sigma)
    if jx - jx == 0.0 and jy - jy == 0.0 and e - e == 0.0:  # all finite
        return _task_unchecked(((jx, jy),), (e,), name)
    return Task(((jx, jy),), (e,), name)  # raises TaskError


def goal_task(px: float, py: float, gx: float, gy: float, gain_per_s: float, name: str = "goal") -> Task:
    """Move to the goal point ``(gx, gy)`` (m).

    sigma = p (m), J = I (2 rows), e = Lambda (g - p) (m/s).
    """
    ex = gain_per_s * (gx - px)
    ey = gain_per_s * (gy - py)
    if ex - ex == 0.0 and ey - ey == 0.0:  # finite
        return _task_unchecked(_IDENTITY, (ex, ey), name)
    return Task(_IDENTITY, (ex, ey), name)  # raises TaskError


def line_task(
    px: float, py: float, x1: float, y1: float, x2: float, y2: float, gain_per_s: float,
    name: str = "line",
) -> Task:
    """Stay on the (infinite) line through p1 and p2.

    sigma = n . (p - p1) (m), the signed distance from the line with unit normal
    n = (-(y2 - y1), x2 - x1) / |p2 - p1|; sigma_d = 0; J = n^T; e = -Lambda sigma (m/s).
    With p1 == p2 the row is (0, 0) and e = 0.
    Used after an equal-distance task on the same two points, it keeps an on-path
    robot on the segment between them: together they converge to the midpoint.
    """
    dx, dy = x2 - x1, y2 - y1
    ll = _hypot(dx, dy)
    if ll == 0.0:
        return Task(((0.0, 0.0),), (0.0,), name)
    nx, ny = -dy / ll, dx / ll
    e = -gain_per_s * (nx * (px - x1) + ny * (py - y1))
    if ll - ll == 0.0 and e - e == 0.0:  # finite: |n| = 1
        return _task_unchecked(((nx, ny),), (e,), name)
    return Task(((nx, ny),), (e,), name)  # raises TaskError


def avoidance_task(
    px: float, py: float, obstacle: Obstacle, d_safe_m: float, gain_per_s: float, name: str = "avoid",
) -> Task:
    """Keep at least ``d_safe_m`` (m) from a point or segment obstacle.

    sigma = |p - q| (m) with q the closest point of the obstacle to p, sigma_d = d_safe,
    J = r_hat^T with r_hat = (p - q) / |p - q| (from obstacle to robot),
    e = Lambda (d_safe - sigma) (m/s). With p == q the row is (0, 0).
    """
    qx, qy = obstacle.closest_point(px, py)
    rx = px - qx
    ry = py - qy
    d = _hypot(rx, ry)
    e = gain_per_s * (d_safe_m - d)
    if d > 0.0 and d - d == 0.0 and e - e == 0.0:  # finite: |r / d| <= 1
        return _task_unchecked(((rx / d, ry / d),), (e,), name)
    return Task(((0.0, 0.0) if d == 0.0 else (rx / d, ry / d),), (e,), name)  # raises if not finite
