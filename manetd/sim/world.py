"""The simulated world: walls from a map, round robot bodies, true poses and physics.

:class:`World` holds every node's true pose (m, rad) and wheel speeds (rad/s), moves
the mobile ones by unicycle kinematics (:mod:`manetd.sim.kinematics`), stops a body
that would run into a wall or another body (and counts the contact), and casts the
laser from any node (:meth:`World.scan`). It knows nothing about radios, routing or
the Brain, so the simulator and the namespace testbed both drive it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from manetd.control.unicycle import DriveGeometry
from manetd.geometry import FloatArray, Pose
from manetd.mission.messages import NodeId
from manetd.sim.gap_kernel import body_gaps
from manetd.sim.laser import LaserModel
from manetd.sim.motion_kernel import move_bodies


@dataclass(frozen=True)
class BodyGeometry:
    """A round robot body of ``diameter_m`` (m; Khepera III: 0.12 m) and its drive
    (wheel radius, axle, look-ahead (m), wheel limit (rad/s))."""

    diameter_m: float = field(default=0.12, metadata={"gt": 0.0, "le": 2.0, "unit": "m"})
    drive: DriveGeometry = field(default_factory=DriveGeometry)

    @property
    def radius_m(self) -> float:
        return 0.5 * self.diameter_m


class World:
    """True state of every node.

    Parameters
    ----------
    walls:
        Wall segments (n, 4), rows ``x1, y1, x2, y2`` (m).
    poses:
        Start pose of every node, in roster order (the order of :attr:`ids`).
    mobile:
        Nodes that move when given wheel speeds; the others (the base, the
        support robots of a baseline scenario) ignore them.
    body:
        Body and drive geometry, the same for every node.
    laser:
        Laser model used by :meth:`scan`.
    """

    def __init__(self, walls: FloatArray, poses: Mapping[NodeId, Pose],
                 mobile: Sequence[NodeId] = (), body: BodyGeometry | None = None,
                 laser: LaserModel | None = None) -> None:
        self.walls = np.ascontiguousarray(np.asarray(walls, dtype=np.float64).reshape(-1, 4))
        self.ids: tuple[NodeId, ...] = tuple(poses)
        self.index: dict[NodeId, int] = {n: i for i, n in enumerate(self.ids)}
        self.body = body if body is not None else BodyGeometry()
        self._wheel_max_radps = self.body.drive.wheel_max_radps
        self.laser = laser if laser is not None else LaserModel()
        self.state = np.array([[p.x_m, p.y_m, p.theta_rad] for p in poses.values()],
                              dtype=np.float64).reshape(-1, 3)
        self.mobile = np.zeros(len(self.ids), dtype=bool)
        for n in mobile:
            self.mobile[self.index[n]] = True
        self.wheels = np.zeros((len(self.ids), 2), dtype=np.float64)
        self.collisions = 0
        """Contacts so far: a body that was free and touched a wall or another body."""
        self._touching = np.zeros(len(self.ids), dtype=bool)
        self._xy_view = self.state[:, :2]
        self._version = 0
        self._all = np.arange(len(self.ids), dtype=np.intp)
        self._gaps_version = -1
        self._gaps: FloatArray = np.zeros(0)
        self.clearances()  # loads the compiled kernels now, not in the first tick
        move_bodies(self.state, self.wheels, self._all[:0], self._gaps, self.walls, self.body.radius_m,
                    1.0, 1.0, 0.0, 0.0, self._touching)

    # --- state -------------------------------------------------------------------
    @property
    def xy(self) -> FloatArray:
        """Positions (N, 2) in m, roster order (a view: copy it to keep it)."""
        return self._xy_view

    def pose(self, node: NodeId) -> Pose:
        x, y, th = self.state[self.index[node]].tolist()
        return Pose(x, y, th)

    def set_pose(self, node: NodeId, pose: Pose) -> None:
        """Place a node (tests, teleports); no collision check."""
        self.state[self.index[node]] = (pose.x_m, pose.y_m, pose.theta_rad)
        self._version += 1

    def set_wheels(self, node: NodeId, left_radps: float, right_radps: float) -> None:
        """Command a node's wheel speeds (rad/s), saturated at the wheel limit the way
        a motor controller does (both scaled, keeping the curvature)."""
        lim = self._wheel_max_radps
        m = max(abs(left_radps), abs(right_radps))
        s = lim / m if m > lim else 1.0
        i = self.index[node]
        w = self.wheels
        w[i, 0] = left_radps * s  # two item writes: a third of one row write from a tuple
        w[i, 1] = right_radps * s

    # --- physics -----------------------------------------------------------------
    def step(self, dt_s: float) -> None:
        """Move every mobile node for ``dt_s`` (s). A body whose new position would
        overlap a wall or another body stays where it was (its wheels slip) and, if
        it was free before, counts one collision (one loop kernel,
        :func:`manetd.sim.motion_kernel.move_bodies`)."""
        b = self.body
        w = self.wheels
        moved = (self.mobile & ((w[:, 0] != 0.0) | (w[:, 1] != 0.0))).nonzero()[0]
        if moved.size == 0:
            return
        d = b.drive
        # no body moves farther than this in one step: two bodies close in at most twice it
        reach = 2.0 * d.wheel_radius_m * d.wheel_max_radps * dt_s + 1e-6
        self.collisions += move_bodies(self.state, w, moved, self.clearances(), self.walls, b.radius_m,
                                       d.wheel_radius_m, d.axle_m, reach, dt_s, self._touching)
        self._version += 1

    def clearances(self) -> FloatArray:
        """Gap (m) from each body's edge to the nearest wall or other body (N,)."""
        if self._gaps_version == self._version:
            return self._gaps
        self._gaps = self._clearances()
        self._gaps_version = self._version
        return self._gaps

    def _clearances(self) -> FloatArray:
        out = np.empty(self.state.shape[0])
        # the kernel reads columns x, y of the (N, 3) state itself: no copies
        body_gaps(self.state, self._all, self.walls, self.state, self.body.radius_m, out)
        return out

    # --- sensors -----------------------------------------------------------------
    def scan(self, node: NodeId) -> FloatArray:
        """One laser scan from ``node``: ranges (m) of the laser's beams in beam order
        (:attr:`LaserModel.angles_rad`, sensor at the body centre looking forward),
        ``np.inf`` where there is no return. Walls and other bodies are seen."""
        return np.asarray(self.scan_many([node])[0])

    def scan_many(self, nodes: Sequence[NodeId], reach_m: float | None = None) -> FloatArray:
        """Scans of several nodes at once (rows in the order of ``nodes``), the same
        as :meth:`scan` of each, cheaper. With ``reach_m`` (m) only the walls and
        bodies within that distance of a sensor are cast against: every return nearer
        than ``reach_m`` is the same, a beam whose return lies farther may read a
        farther one or ``inf`` instead (for a reader that ignores returns past
        ``reach_m``, the scan is the same)."""
        return self.scan_indices([self.index[n] for n in nodes], reach_m)

    def scan_indices(self, nodes: Sequence[int], reach_m: float | None = None) -> FloatArray:
        """:meth:`scan_many` of the nodes with these roster indices."""
        reach = self.laser.max_range_m if reach_m is None else min(reach_m, self.laser.max_range_m)
        idx = np.array(nodes, dtype=np.intp)
        return self.laser.cast_near(self.state[idx], idx, self.walls, self.state[:, :2],
                                    self.body.radius_m, reach)

    def distance(self, a: NodeId, b: NodeId) -> float:
        pa, pb = self.state[self.index[a]], self.state[self.index[b]]
        return math.hypot(float(pa[0] - pb[0]), float(pa[1] - pb[1]))
