"""Null-Space-based Behavioural (NSB) priority stack in the plane (SI units).

For tasks 1..n (highest priority first) with Jacobians J_i and errors e_i
(:class:`manetd.control.tasks.Task`) the commanded point velocity (m/s) is

    v = v_1 + N_1 v_2 + N_12 v_3 + ...,   v_i = J_i^+ e_i,
    N_1k = I - J_1k^+ J_1k,

with J_1k the rows of tasks 1..k stacked. A lower task thus never changes what
the higher tasks see: J_1k N_1k = 0 (when the cutoff below drops a tiny singular
value s_2 of J_1k, up to s_2 times the lower task's velocity).

:func:`nsb` is the hot-path form, in plain Python floats and closed forms:

- a 1-row task: J^+ e = J^T e / |J|^2;
- a 2-row task: J^-1 e by Cramer's rule when well conditioned, else the rank-1
  truncated pseudo-inverse n (n . J^T e) / s_1^2 with n the top right singular
  vector (top eigenvector of J^T J, in closed form) and s_1 its singular value;
- an m-row task (m > 2) of full rank: the least-squares solution by Givens
  QR in closed form, which never forms (J^T J)^-1;
- the null projector is tracked as I, I - n n^T (n unit) or 0; once the
  stack fills R^2 later tasks get nothing.

Rank is decided exactly as ``numpy.linalg.pinv(J, rcond=RCOND)`` does: a
singular value counts when it is larger than ``RCOND`` times the largest one.
For a stack J (M x 2) with Gram matrix G = J^T J, s_1^2 is the top eigenvalue
of G and s_1 s_2 = sqrt(det G), where det G = sum over row pairs of
(r_i x r_j)^2 (Cauchy-Binet) is accumulated without cancellation (and by
``math.hypot``, without underflow), so the decision holds on near-singular
stacks too. :func:`nsb_reference` computes the same thing with
``numpy.linalg.pinv`` and the same ``rcond``: it is the test oracle and the
benchmark reference. Tests: closed forms == reference within 1e-9 relative to
sum |J_i^+| |e_i| on 10^4 random stacks (zero, tiny, colinear and
near-colinear rows); m-row tasks == exact rational least squares.

One rule goes beyond the textbook formula: once the stack fills R^2 it stays
full (N = 0 for every later task). In exact arithmetic this is automatic
(null(J_1k) only shrinks as rows are added), but with a relative cutoff a later,
much larger row can push the stack's second singular value below the cutoff and
"re-open" a null direction, through which the later tasks would then disturb
the higher ones. Both :func:`nsb` and :func:`nsb_reference` apply the rule.

Domain: Jacobian entries are zero or of magnitude >= ~1e-150 (physical
Jacobians are unit vectors and point differences in m); smaller ones underflow
in the squares and count as zero.

``RCOND = 1e-6``: two unit rows less than ~2e-6 rad apart count as one
direction. Above it the closed forms and the SVD agree to ~1e-10 relative
(error ~ machine epsilon x condition number <= 1e6); below it the
near-singular direction is dropped instead of amplified by up to 1e6.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from manetd.control.tasks import Task

__all__ = [
    "RCOND",
    "nsb",
    "nsb_reference",
    "task_velocity",
]

RCOND = 1e-6
"""Relative singular-value cutoff (dimensionless), as ``rcond`` of ``numpy.linalg.pinv``."""

_hypot = math.hypot
_sqrt = math.sqrt


def _top_direction(ga: float, gb: float, gc: float, hd: float, h: float) -> tuple[float, float]:
    """Unit top eigenvector of the Gram matrix [[ga, gb], [gb, gc]] with
    ``hd = (ga - gc) / 2`` and ``h = hypot(hd, gb)`` (computed by the caller).
    Chooses the cancellation-free of the two eigenvector forms."""
    if hd >= 0.0:
        x, y = hd + h, gb
    else:
        x, y = gb, h - hd
    n = _hypot(x, y)
    if n == 0.0:  # isotropic Gram matrix: any direction; unreachable for rank 1
        return 1.0, 0.0
    return x / n, y / n


def _gram2(a11: float, a12: float, a21: float, a22: float
           ) -> tuple[float, float, float, float, float, float, float]:
    """Of the 2x2 Jacobian ``[[a11, a12], [a21, a22]]``: its determinant, its Gram
    matrix ``(ga, gb, gc)``, ``hd``, ``h`` (as :func:`_top_direction` takes them) and top
    eigenvalue ``lmax``."""
    ga = a11 * a11 + a21 * a21
    gb = a11 * a12 + a21 * a22
    gc = a12 * a12 + a22 * a22
    hd = 0.5 * (ga - gc)
    h = _hypot(hd, gb)
    return a11 * a22 - a12 * a21, ga, gb, gc, hd, h, 0.5 * (ga + gc) + h


def _grow(rows: list[tuple[float, float]], J: tuple[tuple[float, float], ...], s12: float, ga: float,
          gb: float, gc: float) -> tuple[float, float, float, float, float, float, float]:
    """Add the rows ``J`` to the stack's ``rows``: the new ``s12 = s_1 s_2``, Gram matrix
    ``(ga, gb, gc)``, ``hd``, ``h`` (as :func:`_top_direction` takes them) and top
    eigenvalue ``lmax``."""
    for row in J:
        jx, jy = row
        for qx, qy in rows:
            s12 = _hypot(s12, qx * jy - qy * jx)
        rows.append(row)
        ga += jx * jx
        gb += jx * jy
        gc += jy * jy
    hd = 0.5 * (ga - gc)
    h = _hypot(hd, gb)
    return s12, ga, gb, gc, hd, h, 0.5 * (ga + gc) + h


def task_velocity(task: Task, rcond: float = RCOND) -> tuple[float, float]:
    """v_i = J_i^+ e_i (m/s) of one task alone, closed form (see module doc)."""
    J = task.J
    e = task.e
    m = len(J)
    if m == 1:
        jx, jy = J[0]
        nn = jx * jx + jy * jy
        if nn == 0.0:
            return 0.0, 0.0
        k = e[0] / nn
        return k * jx, k * jy
    if m == 2:
        (a11, a12), (a21, a22) = J
        e1, e2 = e
        det, ga, gb, gc, hd, h, lmax = _gram2(a11, a12, a21, a22)
        if abs(det) > rcond * lmax:
            return (a22 * e1 - a12 * e2) / det, (a11 * e2 - a21 * e1) / det
        if lmax == 0.0:
            return 0.0, 0.0
        tx = a11 * e1 + a21 * e2
        ty = a12 * e1 + a22 * e2
        nx, ny = _top_direction(ga, gb, gc, hd, h)
        k = (nx * tx + ny * ty) / lmax
        return k * nx, k * ny
    if m == 0:
        return 0.0, 0.0
    return _task_velocity_general(J, e, rcond)


def _task_velocity_general(
    J: tuple[tuple[float, float], ...], e: tuple[float, ...], rcond: float
) -> tuple[float, float]:
    """J^+ e for m > 2 rows: least squares by Givens QR (R = [[r11, r12], [0, r22]],
    q = first two entries of Q^T e), rank by |det R| = s_1 s_2 (see module doc)."""
    r11 = r12 = r22 = 0.0
    q1 = q2 = 0.0
    ga = gb = gc = 0.0
    tx = ty = 0.0
    for (x, y), f in zip(J, e, strict=True):
        ga += x * x
        gb += x * y
        gc += y * y
        tx += x * f
        ty += y * f
        rho = _hypot(r11, x)
        if rho > 0.0:
            c = r11 / rho
            s = x / rho
            r11 = rho
            r12, y = c * r12 + s * y, c * y - s * r12
            q1, f = c * q1 + s * f, c * f - s * q1
        rho = _hypot(r22, y)
        if rho > 0.0:
            c = r22 / rho
            s = y / rho
            r22 = rho
            q2 = c * q2 + s * f
    hd = 0.5 * (ga - gc)
    h = _hypot(hd, gb)
    lmax = 0.5 * (ga + gc) + h
    if lmax == 0.0:
        return 0.0, 0.0
    if abs(r11 * r22) > rcond * lmax:
        x2 = q2 / r22
        return (q1 - r12 * x2) / r11, x2
    nx, ny = _top_direction(ga, gb, gc, hd, h)
    k = (nx * tx + ny * ty) / lmax
    return k * nx, k * ny


def nsb(tasks: Sequence[Task], rcond: float = RCOND) -> tuple[float, float]:
    """Point velocity (m/s) ``v = v_1 + N_1 v_2 + N_12 v_3 + ...`` of a priority stack.

    Parameters
    ----------
    tasks:
        Tasks, highest priority first; any number, any mix of 1-row and 2-row
        (or longer) tasks; zero rows, colinear rows and stacks that already
        fill R^2 are all handled (tasks below a full stack get nothing).
    rcond:
        Relative singular-value cutoff, as in ``numpy.linalg.pinv``.
    """
    n_tasks = len(tasks)
    i = 0
    # Phase 0: N = I until the first task with a non-zero row.
    while i < n_tasks:
        task = tasks[i]
        i += 1
        J = task.J
        m = len(J)
        if m == 1:
            jx, jy = J[0]
            nn = jx * jx + jy * jy
            if nn == 0.0:
                continue  # a zero row: no velocity, no change to the stack
            k = task.e[0] / nn
            vx = k * jx
            vy = k * jy
            if i == n_tasks:
                return vx, vy
            nrm = _sqrt(nn)
            nx = jx / nrm
            ny = jy / nrm
            rows = [J[0]]
            ga = jx * jx
            gb = jx * jy
            gc = jy * jy
            s12 = 0.0
            break
        if m == 2:
            (a11, a12), (a21, a22) = J
            e1, e2 = task.e
            det, ga, gb, gc, hd, h, lmax = _gram2(a11, a12, a21, a22)
            if abs(det) > rcond * lmax:
                # a full-rank first task fills R^2: later tasks get nothing
                return (a22 * e1 - a12 * e2) / det, (a11 * e2 - a21 * e1) / det
            if lmax == 0.0:
                continue
            nx, ny = _top_direction(ga, gb, gc, hd, h)
            k = (nx * (a11 * e1 + a21 * e2) + ny * (a12 * e1 + a22 * e2)) / lmax
            vx = k * nx
            vy = k * ny
            if i == n_tasks:
                return vx, vy
            rows = [J[0], J[1]]
            s12 = abs(det)
            break
        if m == 0:
            continue
        vx, vy = _task_velocity_general(J, task.e, rcond)
        if i == n_tasks:
            return vx, vy
        rows = []
        s12, ga, gb, gc, hd, h, lmax = _grow(rows, J, 0.0, 0.0, 0.0, 0.0)
        if lmax == 0.0:
            continue
        if s12 > rcond * lmax:
            return vx, vy
        nx, ny = _top_direction(ga, gb, gc, hd, h)
        break
    else:
        return 0.0, 0.0  # no task, or only zero rows
    # Phase 1: the stack spans one direction n, N = I - n n^T. ``rows``, the Gram
    # matrix (ga, gb, gc) and s12 = s_1 s_2 describe the stack so far.
    while i < n_tasks:
        task = tasks[i]
        i += 1
        J = task.J
        if len(J) == 1:
            jx, jy = J[0]
            nn = jx * jx + jy * jy
            if nn == 0.0:
                continue
            k = task.e[0] / nn
            ux = k * jx
            uy = k * jy
        else:
            ux, uy = task_velocity(task, rcond)
        k = nx * ux + ny * uy
        vx += ux - k * nx
        vy += uy - k * ny
        if i == n_tasks:
            break
        s12, ga, gb, gc, hd, h, lmax = _grow(rows, J, s12, ga, gb, gc)
        if s12 > rcond * lmax:
            break  # the stack fills R^2: N = 0
        # unit top eigenvector of the Gram matrix, the cancellation-free form
        if hd >= 0.0:
            x = hd + h
            y = gb
        else:
            x = gb
            y = h - hd
        n = _hypot(x, y)
        if n == 0.0:
            break  # isotropic Gram matrix (s_1 == s_2): the stack fills R^2
        nx = x / n
        ny = y / n
    return vx, vy


def nsb_reference(tasks: Sequence[Task], rcond: float = RCOND) -> npt.NDArray[np.float64]:
    """The same velocity (m/s, shape (2,)) as :func:`nsb`, computed the textbook way
    with ``numpy.linalg.pinv(., rcond)``: the test oracle and benchmark reference."""
    v = np.zeros(2)
    eye = np.eye(2)
    N = eye.copy()
    stack = np.zeros((0, 2))
    for task in tasks:
        J = np.array(task.J, dtype=np.float64).reshape(-1, 2)
        e = np.array(task.e, dtype=np.float64)
        v = v + N @ (np.linalg.pinv(J, rcond=rcond) @ e)
        stack = np.vstack([stack, J])
        P = np.linalg.pinv(stack, rcond=rcond) @ stack  # projector on the row space
        if np.trace(P) > 1.5:  # trace = rank (pinv's own rank rule): the stack fills R^2
            break  # N = 0 from here on
        N = eye - P
    return v
