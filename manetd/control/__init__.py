"""NSB control core: tasks and Jacobians (:mod:`.tasks`), the priority stack
(:mod:`.nsb`), obstacle avoidance on it (:mod:`.avoidance`), point velocity ->
unicycle -> wheel speeds (:mod:`.unicycle`) and the guard every driver puts between
the Brain and the wheels (:mod:`.guard`).

Pure functions on plain floats (SI units); no I/O, no clock.
"""

from manetd.control.avoidance import (
    AvoidanceParams,
    AvoidanceResult,
    nsb_with_avoidance,
    nsb_with_avoidance_detail,
)
from manetd.control.nsb import RCOND, nsb, nsb_reference, task_velocity
from manetd.control.tasks import (
    Task,
    TaskError,
    avoidance_task,
    distance_task,
    equal_distance_task,
    goal_task,
    line_task,
)
from manetd.control.unicycle import (
    DriveGeometry,
    point_to_unicycle,
    point_velocity_to_wheels,
    saturate,
    unicycle_to_wheels,
    wheels_to_unicycle,
)

__all__ = [
    "RCOND",
    "AvoidanceParams",
    "AvoidanceResult",
    "DriveGeometry",
    "Task",
    "TaskError",
    "avoidance_task",
    "distance_task",
    "equal_distance_task",
    "goal_task",
    "line_task",
    "nsb",
    "nsb_reference",
    "nsb_with_avoidance",
    "nsb_with_avoidance_detail",
    "point_to_unicycle",
    "point_velocity_to_wheels",
    "saturate",
    "task_velocity",
    "unicycle_to_wheels",
    "wheels_to_unicycle",
]
