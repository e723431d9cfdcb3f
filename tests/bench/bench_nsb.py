"""``make bench`` rows for the NSB control core: closed forms vs the numpy reference.

Median time of one :func:`manetd.control.nsb` call against
:func:`manetd.control.nsb_reference` (``numpy.linalg.pinv``) on the same stacks,
measured in the same run; the target is a ratio, not an absolute time.
"""

from __future__ import annotations

from functools import partial

from tables import Table, median_time_s

from manetd.control import (
    AvoidanceParams,
    DriveGeometry,
    Task,
    distance_task,
    equal_distance_task,
    goal_task,
    nsb,
    nsb_reference,
    nsb_with_avoidance,
    point_velocity_to_wheels,
    saturate,
)
from manetd.geometry import Obstacle

PX, PY = 0.42, -0.17  # m, robot position
TARGET_RATIO = 20.0  # closed form at least this many times faster than pinv


def _stacks() -> dict[str, list[Task]]:
    three = [
        equal_distance_task(PX, PY, 0.0, 0.0, 1.2, 0.4, 1.0),
        goal_task(PX, PY, 1.0, 1.0, 1.0),
        distance_task(PX, PY, 0.8, -0.5, 0.5, 1.0),
    ]
    two_by_two = [
        goal_task(PX, PY, 1.0, 1.0, 1.0),
        goal_task(PX, PY, -1.0, 0.5, 1.0),
    ]
    one_row_pair = [
        distance_task(PX, PY, 0.8, -0.5, 0.5, 1.0),
        equal_distance_task(PX, PY, 0.0, 0.0, 1.2, 0.4, 1.0),
    ]
    return {
        "3-task stack (equal distance + goal + distance)": three,
        "2x2 stack (goal + goal)": two_by_two,
        "two 1-row tasks (distance + equal distance)": one_row_pair,
    }


def run() -> list[Table]:
    table = Table("control: NSB closed form vs numpy.linalg.pinv reference (median per call)")
    for label, tasks in _stacks().items():
        t_fast = median_time_s(partial(nsb, tasks), repeat=5000, warmup=500)
        t_ref = median_time_s(partial(nsb_reference, tasks), repeat=500, warmup=50)
        ratio = t_ref / t_fast
        table.add(f"{label}: nsb()", t_fast * 1e6, "us")
        table.add(f"{label}: nsb_reference()", t_ref * 1e6, "us")
        table.add(f"{label}: speed-up", ratio, "x", f">= {TARGET_RATIO:g}x", ratio >= TARGET_RATIO)

    geom = DriveGeometry()
    params = AvoidanceParams(threshold_m=0.3, d_safe_m=0.15, gain_per_s=2.0)
    obstacles = [Obstacle(0.6, -1.0, 0.6, 1.0), Obstacle.point(0.3, 0.0), Obstacle(2.0, 2.0, 3.0, 2.0)]

    def control_part_of_tick() -> tuple[float, float]:
        tasks = [
            equal_distance_task(PX, PY, 0.0, 0.0, 1.2, 0.4, 1.0),
            goal_task(PX, PY, 1.0, 1.0, 1.0),
            distance_task(PX, PY, 0.8, -0.5, 0.5, 1.0),
        ]
        vx, vy = nsb_with_avoidance(PX, PY, tasks, obstacles, params)
        vx, vy = saturate(vx, vy, 0.2)
        return point_velocity_to_wheels(vx, vy, 0.3, geom)

    assert control_part_of_tick() != (0.0, 0.0)
    t_tick = median_time_s(control_part_of_tick, repeat=5000, warmup=500)
    tick = Table("control: share of one control tick (3 tasks built, 3 obstacles, 2 active, wheels)")
    tick.add("tasks + nsb_with_avoidance + saturate + wheels", t_tick * 1e6, "us", "<= 50 us (whole tick)",
             t_tick <= 50e-6)
    return [table, tick]
