"""The NSB priority stack: closed forms vs the numpy oracle, priorities, singular stacks."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manetd.control import RCOND, Task, TaskError, nsb, nsb_reference, task_velocity

# ---------------------------------------------------------------- random stacks

NEAR_ANGLES_RAD = (0.0, 1e-12, 1e-9, 1e-7, 3e-7, 1e-5, 1e-3, 0.1)


def _no_tiny(x: float) -> float:
    """Rows far below any physical scale (1e-300) only test float overflow: drop them."""
    return 0.0 if abs(x) < 1e-6 else x


def random_row(rng: random.Random, base_rad: float) -> tuple[float, float]:
    """A Jacobian row: zero, random, or nearly colinear with direction ``base_rad``;
    norms from tiny (1e-9) to large (1e3)."""
    kind = rng.choices((0, 1, 2, 3), weights=(0.1, 0.35, 0.35, 0.2))[0]
    if kind == 0:
        return 0.0, 0.0
    scale = 10.0 ** rng.uniform(-9.0, 3.0)
    if kind == 1:
        a = rng.uniform(-math.pi, math.pi)
    elif kind == 2:  # near the base direction (or its opposite)
        a = base_rad + rng.choice(NEAR_ANGLES_RAD) * rng.choice((-1.0, 1.0)) + rng.choice((0.0, math.pi))
    else:  # same scale band, near-colinear: the hard case for rank decisions
        scale = 10.0 ** rng.uniform(-1.0, 1.0)
        a = base_rad + rng.choice(NEAR_ANGLES_RAD[:5])
    return scale * math.cos(a), scale * math.sin(a)


def random_stack(rng: random.Random, max_rows: int = 2) -> list[Task]:
    """1..5 tasks of 1..max_rows rows around one base direction (seeded, stdlib
    ``random``: scalar draws are ~10x cheaper than numpy's)."""
    base = rng.uniform(-math.pi, math.pi)
    tasks = []
    for i in range(rng.randint(1, 5)):
        m = rng.randint(1, max_rows)
        rows = tuple(random_row(rng, base) for _ in range(m))
        size = 10.0 ** rng.uniform(-3.0, 3.0)
        e = tuple(rng.gauss(0.0, 1.0) * size for _ in range(m))
        tasks.append(Task(rows, e, f"t{i}"))
    return tasks


def pinv_norm_times_e(task: Task) -> float:
    """|J^+|_2 |e|: how much rounding of e can move J^+ e (the oracle's own error scale)."""
    J = np.array(task.J)
    s = np.linalg.svd(J, compute_uv=False)
    kept = s[s > RCOND * s[0]] if s[0] > 0 else s[:0]
    return math.hypot(*task.e) / float(kept[-1]) if kept.size else 0.0


def oracle_scale(tasks: list[Task]) -> float:
    """Scale of the oracle's rounding error: sum of |J_i^+|_2 |e_i| (>= sum of |v_i|,
    equal for 1-row tasks)."""
    return sum(pinv_norm_times_e(t) for t in tasks)


def contributions(tasks: list[Task]) -> list[float]:
    """|v_i| = |J_i^+ e_i| of each task alone (numpy)."""
    return [float(np.linalg.norm(np.linalg.pinv(np.array(t.J), rcond=RCOND) @ np.array(t.e))) for t in tasks]


# ---------------------------------------------------------------- oracle


def test_closed_form_equals_reference_on_10k_stacks() -> None:
    """1- and 2-row tasks (as the Brain builds them), singular and near-singular:
    agreement within 1e-9 relative to the scale of the tasks' velocities."""
    rng = random.Random(20240611)
    worst = 0.0
    for _ in range(10_000):
        tasks = random_stack(rng)
        v = np.array(nsb(tasks))
        ref = nsb_reference(tasks)
        scale = oracle_scale(tasks)
        err = float(np.linalg.norm(v - ref))
        assert err <= 1e-9 * scale, (tasks, v, ref)
        if scale > 0:
            worst = max(worst, err / scale)
    assert worst < 1e-9


def test_closed_form_equals_reference_with_long_tasks() -> None:
    """Tasks of up to 4 rows (least squares): relative to |J^+| |e|, the sensitivity of
    the least-squares solution to rounding (numpy's SVD is the less exact of the two)."""
    rng = random.Random(7)
    for _ in range(1_000):
        tasks = random_stack(rng, max_rows=4)
        v = np.array(nsb(tasks))
        ref = nsb_reference(tasks)
        scale = oracle_scale(tasks)
        assert float(np.linalg.norm(v - ref)) <= 1e-9 * scale, (tasks, v, ref)


def exact_least_squares(task: Task) -> tuple[float, float]:
    """J^+ e of a full-rank task in exact rational arithmetic."""
    from fractions import Fraction

    J = [(Fraction(a), Fraction(b)) for a, b in task.J]
    e = [Fraction(x) for x in task.e]
    a = sum((x * x for x, _ in J), Fraction(0))
    b = sum((x * y for x, y in J), Fraction(0))
    c = sum((y * y for _, y in J), Fraction(0))
    tx = sum((x * f for (x, _), f in zip(J, e, strict=True)), Fraction(0))
    ty = sum((y * f for (_, y), f in zip(J, e, strict=True)), Fraction(0))
    d = a * c - b * b
    return float((c * tx - b * ty) / d), float((a * ty - b * tx) / d)


@settings(max_examples=300, deadline=None)
@given(
    rows=st.lists(
        st.tuples(st.floats(-10, 10).map(_no_tiny), st.floats(-10, 10).map(_no_tiny)), min_size=2, max_size=5
    ),
    es=st.lists(st.floats(-100, 100), min_size=5, max_size=5),
)
def test_task_velocity_is_exact_least_squares(rows: list[tuple[float, float]], es: list[float]) -> None:
    J = np.array(rows)
    s = np.linalg.svd(J, compute_uv=False)
    if s[0] == 0 or s[1] <= 1e-3 * s[0]:
        return  # well-conditioned full-rank tasks only: exact answer is well defined
    task = Task(tuple(rows), tuple(es[: len(rows)]))
    ex, ey = exact_least_squares(task)
    vx, vy = task_velocity(task)
    assert math.hypot(vx - ex, vy - ey) <= 1e-12 * pinv_norm_times_e(task) + 1e-300


# ---------------------------------------------------------------- priorities


def check_priorities(tasks: list[Task]) -> None:
    """J_1k v_total == J_1k v_(1..k) for every k, within what rounding and the cutoff
    allow: rounding, plus for each stack J_1m (m >= k) that the cutoff truncated,
    its dropped singular value s_2 times the velocity of the task projected through it."""
    speeds = contributions(tasks)
    total_speed = sum(speeds)
    stacks = []  # per m: (J_1m, s_1, dropped s_2 or None once the stack is full)
    for m in range(1, len(tasks)):
        rows = [r for t in tasks[:m] for r in t.J]
        stack = np.array(rows)
        s = np.linalg.svd(stack, compute_uv=False)
        full = s.shape[0] == 2 and s[1] > RCOND * s[0]
        # s_2 from s_1 s_2 = sqrt(det(J^T J)) (Cauchy-Binet): the SVD's own s_2 has
        # only absolute accuracy eps * s_1
        s1s2 = math.hypot(*(a[0] * b[1] - a[1] * b[0] for i, a in enumerate(rows) for b in rows[i + 1:]))
        dropped = None if full else (s1s2 / float(s[0]) if s[0] > 0 else 0.0)
        stacks.append((stack, float(s[0]), dropped))
    v_total = np.array(nsb(tasks))
    for k in range(1, len(tasks)):
        stack, smax_k, _ = stacks[k - 1]
        bound = 1e-9 * max(smax_k, 1e-300) * total_speed
        for m in range(k, len(tasks)):
            dropped = stacks[m - 1][2]
            if dropped is None:
                break
            bound += 2.0 * dropped * speeds[m]
        v_k = np.array(nsb(tasks[:k]))
        leak = float(np.linalg.norm(stack @ (v_total - v_k)))
        assert leak <= bound, (k, tasks, leak, bound)


def test_lower_tasks_never_change_higher_tasks_seeded() -> None:
    rng = random.Random(99)
    for _ in range(1_000):
        check_priorities(random_stack(rng))


finite = st.floats(-50.0, 50.0, allow_nan=False).map(_no_tiny)
row_st = st.one_of(
    st.tuples(finite, finite),
    st.just((0.0, 0.0)),
    st.builds(
        lambda a, b, k: (a * 10.0**k, b * 10.0**k),
        st.floats(-1.0, 1.0).map(_no_tiny), st.floats(-1.0, 1.0).map(_no_tiny), st.integers(-12, -9),
    ),
)


@st.composite
def stacks(draw: st.DrawFn) -> list[Task]:
    """1..5 tasks mixing 1-row and 2-row tasks; some rows exact or near multiples
    of an earlier row (colinear), some zero or tiny."""
    n = draw(st.integers(1, 5))
    seen: list[tuple[float, float]] = []
    tasks = []
    for i in range(n):
        m = draw(st.integers(1, 2))
        rows = []
        for _ in range(m):
            if seen and draw(st.booleans()):
                bx, by = draw(st.sampled_from(seen))
                k = draw(st.floats(-3.0, 3.0).map(_no_tiny))
                tilt = draw(st.sampled_from([0.0, 1e-12, 1e-8, 1e-7, 1e-4]))
                # a multiple of an earlier row, tilted a little; with k = 0 the tilt
                # alone would be a row 1e-7 times an already tiny one: no task's
                row = (k * bx - tilt * by, k * by + tilt * bx) if k != 0.0 else (0.0, 0.0)
            else:
                row = draw(row_st)
            rows.append(row)
            seen.append(row)
        e = tuple(draw(finite) for _ in range(m))
        tasks.append(Task(tuple(rows), e, f"t{i}"))
    return tasks


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stacks())
def test_lower_tasks_never_change_higher_tasks(tasks: list[Task]) -> None:
    check_priorities(tasks)


@settings(max_examples=500, deadline=None)
@given(stacks())
def test_hypothesis_stacks_match_reference(tasks: list[Task]) -> None:
    v = np.array(nsb(tasks))
    scale = oracle_scale(tasks)
    assert float(np.linalg.norm(v - nsb_reference(tasks))) <= 1e-9 * scale


# ---------------------------------------------------------------- singular stacks


def test_first_task_alone_is_its_pseudo_inverse() -> None:
    t = Task(((3.0, 4.0),), (10.0,))
    assert nsb([t]) == pytest.approx((1.2, 1.6), abs=1e-15)


def test_full_stack_leaves_nothing_for_later_tasks() -> None:
    top = [Task(((1.0, 2.0),), (1.0,)), Task(((-1.0, 0.5),), (2.0,))]
    v = nsb(top)
    # orthogonal rows: both 1-row tasks are met exactly
    assert 1.0 * v[0] + 2.0 * v[1] == pytest.approx(1.0)
    assert -1.0 * v[0] + 0.5 * v[1] == pytest.approx(2.0)
    more = [*top, Task(((1.0, 0.0), (0.0, 1.0)), (5.0, -7.0)), Task(((0.3, 0.1),), (9.0,))]
    assert nsb(more) == v


def test_colinear_rows_share_one_direction() -> None:
    """A lower task whose row is colinear with the top one gets nothing along it;
    the top task is met; a goal task below still moves the robot along the free
    direction."""
    top = Task(((1.0, 1.0),), (2.0,))
    same = Task(((-2.0, -2.0),), (5.0,))
    assert nsb([top, same]) == pytest.approx(nsb([top]), abs=1e-15)
    goal = Task(((1.0, 0.0), (0.0, 1.0)), (3.0, -1.0))
    vx, vy = nsb([top, same, goal])
    assert vx + vy == pytest.approx(2.0)  # top task exactly met
    # free direction (1, -1)/sqrt2: the goal's component along it
    assert (vx - vy) / math.sqrt(2) == pytest.approx((3.0 + 1.0) / math.sqrt(2))


def test_near_colinear_rows_below_cutoff_count_as_one_direction() -> None:
    a = 1e-8  # rad, well below RCOND
    top = Task(((1.0, 0.0),), (1.0,))
    tilted = Task(((math.cos(a), math.sin(a)),), (-1.0,))
    v = nsb([top, tilted])
    # no amplification by 1/sin(a): the tilted task is (almost) entirely projected away
    assert abs(v[0] - 1.0) < 1e-12 and abs(v[1]) < 1e-6
    np.testing.assert_allclose(v, nsb_reference([top, tilted]), atol=1e-12)


def test_near_colinear_rows_above_cutoff_are_solved() -> None:
    a = 1e-4  # rad, well above RCOND
    tasks = [Task(((1.0, 0.0),), (1.0,)), Task(((math.cos(a), math.sin(a)),), (2.0,))]
    vx, vy = nsb(tasks)
    # v = v_1 + N_1 v_2, N_1 = diag(0, 1), v_2 = 2 (cos a, sin a): the part of v_2 the
    # top task leaves free is kept, not amplified
    assert vx == pytest.approx(1.0, abs=1e-15)
    assert vy == pytest.approx(2.0 * math.sin(a), rel=1e-12)
    np.testing.assert_allclose((vx, vy), nsb_reference(tasks), rtol=1e-9)


def test_zero_row_tasks_change_nothing() -> None:
    zero = Task(((0.0, 0.0),), (3.0,))
    zero2 = Task(((0.0, 0.0), (0.0, 0.0)), (3.0, 1.0))
    t = Task(((0.0, 2.0),), (1.0,))
    goal = Task(((1.0, 0.0), (0.0, 1.0)), (1.0, 1.0))
    assert nsb([zero, zero2, t, goal]) == nsb([t, goal])
    assert nsb([zero]) == (0.0, 0.0)
    assert nsb([]) == (0.0, 0.0)


def test_rank_one_two_row_task_uses_truncated_pseudo_inverse() -> None:
    t = Task(((1.0, 2.0), (2.0, 4.0)), (1.0, 3.0))
    expected = np.linalg.pinv(np.array(t.J)) @ np.array(t.e)
    np.testing.assert_allclose(task_velocity(t), expected, rtol=1e-12)


def test_full_stack_stays_full_when_a_large_row_follows() -> None:
    """Two small rows fill R^2; a much larger third row would, with a relative cutoff
    alone, hide the second direction again ("re-open" the stack) and a fourth task
    would then disturb the second. The stack stays full instead."""
    t1 = Task(((1e-4, 0.0),), (1e-4,))
    t2 = Task(((0.0, 1e-4),), (-1e-4,))
    t3 = Task(((1e3, 0.0),), (5.0,))
    t4 = Task(((0.0, 1.0),), (7.0,))
    tasks = [t1, t2, t3, t4]
    assert nsb(tasks) == nsb([t1, t2]) == pytest.approx((1.0, -1.0))
    np.testing.assert_allclose(nsb_reference(tasks), (1.0, -1.0), rtol=1e-12)
    # the textbook recursion with pinv's relative cutoff alone would move task 2:
    stack = np.array([r for t in tasks[:3] for r in t.J])
    n_textbook = np.eye(2) - np.linalg.pinv(stack, rcond=RCOND) @ stack
    assert np.linalg.norm(n_textbook @ np.array([0.0, 7.0])) > 1.0


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("J", "e", "what"),
    [
        (((1.0, 2.0),), (1.0, 2.0), "rows"),
        (((1.0, float("nan")),), (1.0,), "finite"),
        (((1.0, 2.0),), (float("inf"),), "finite"),
        (((1.0, 2.0, 3.0),), (1.0,), "rows of 2"),
        (((1.0,),), (1.0,), "rows of 2"),
        (((1.0, "x"),), (1.0,), "rows of 2"),
    ],
)
def test_malformed_task_is_rejected(J: object, e: object, what: str) -> None:
    with pytest.raises(TaskError, match=what) as info:
        Task(J, e, "bad")  # type: ignore[arg-type]
    assert "'bad'" in str(info.value)
