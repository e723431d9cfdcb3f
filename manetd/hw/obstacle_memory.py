"""What recent laser scans saw, kept for the sector the sensor cannot see (SI units: m, rad, s).

The URG-04LX sees 240 degrees; a wall in the 120 degree sector behind the robot is
invisible to it. Pressed against such a wall, the avoidance only sees the wall where
the blind sector's edges cut it: the closest visible return sits at an edge, so its
direction turns with the robot's heading, and the avoidance pushes the robot a
different way on every tick (heading flips of 20 degrees and more per 0.1 s, the
body a few centimetres from the wall).

:class:`ObstacleMemory` keeps, per robot, world-frame points of its recent scans and
gives them back as extra *pseudo-beams* that continue the scan round the blind
sector (``bin_rad`` apart, beam order unbroken), so that
:func:`~manetd.hw.obstacles.scans_to_obstacles` fits the remembered wall and the seen
one into the same segments. The rules, per call:

1. Every remembered point is put in the sensor frame of the robot's current pose.
   Points whose bearing lies inside the current scan's field of view are dropped: the
   current scan sees there (what it sees replaces them; an obstacle gone from there is
   gone). A remembered point therefore never stands in for, nor hides, a current
   return: pseudo-beams fill the blind sector only.
2. Points seen more than ``max_age_s`` ago, or before the robot travelled
   ``max_travel_m`` (path length of the poses it was given: the drift of odometry
   grows with it), or beyond the obstacle reach, are dropped.
3. Of the points left, the closest in each pseudo-beam is kept (the others are
   behind it): at most one per pseudo-beam, and the pseudo-beam's range is its
   distance from the sensor.
4. Every ``stride``-th valid return of the current scan (within the reach) whose
   beam lies within ``edge_rad`` of an edge of the field of view is remembered, in
   the world frame of the pose the scan is mapped with: a point can only enter the
   blind sector across an edge, and before the next scan it moves less than that
   (a Khepera III turns 0.7 rad at most in a 0.1 s scan period).

So a robot remembers at most ``blind_beams`` + (the edge beams / ``stride``) points
(``blind_beams`` = the blind sector / ``bin_rad``: 120 for the URG's 240 degrees at
1 degree; 114 edge beams at the defaults). A point enters the blind sector only
through the robot's own motion: a robot standing still keeps nothing there, and an
object that walks behind it on its own is not remembered where it went (its old
points stay in view and are dropped).

World frame means the frame of the poses given (odometry or the EKF): a point is
carried forward by the pose, exact when the pose is, and the travel bound limits what
odometry's drift can do to it. One :class:`ObstacleMemory` serves several robots in
one vector pass (the simulator's robots); the daemon uses one robot (index 0).
Nothing here reads a clock: ``now_s`` is passed in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray, Obstacle, Pose
from manetd.hw.obstacles import URG_MIN_RANGE_M, scans_to_obstacles

IntArray = npt.NDArray[np.intp]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class MemoryParams:
    """How long and how densely the blind sector is remembered.

    Attributes
    ----------
    max_age_s:
        A point seen longer ago than this (s) is forgotten.
    max_travel_m:
        A point is forgotten once the robot travelled this far (m, path length) since
        it was seen.
    bin_rad:
        Angular width (rad) of one pseudo-beam of the blind sector.
    stride:
        Every ``stride``-th beam of a scan is remembered (beams).
    edge_rad:
        Only beams this close (rad) to an edge of the field of view are remembered.
    """

    max_age_s: float = field(default=120.0, metadata={"gt": 0.0, "doc": "s"})
    max_travel_m: float = field(default=1.0, metadata={"gt": 0.0, "doc": "m"})
    bin_rad: float = field(default=math.radians(1.0), metadata={"gt": 0.0, "doc": "rad"})
    stride: int = field(default=3, metadata={"ge": 1, "doc": "beams"})
    edge_rad: float = field(default=math.radians(60.0), metadata={"gt": 0.0, "doc": "rad"})

    def __post_init__(self) -> None:
        for name in ("max_age_s", "max_travel_m", "bin_rad", "edge_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"MemoryParams.{name} must be a finite number > 0, got {value!r}")
        if self.bin_rad > math.pi:
            raise ValueError(f"MemoryParams.bin_rad must be <= pi rad, got {self.bin_rad!r}")
        if isinstance(self.stride, bool) or not isinstance(self.stride, int) or self.stride < 1:
            raise ValueError(f"MemoryParams.stride must be an integer >= 1, got {self.stride!r}")


class _Sector:
    """The blind sector of one beam layout: the pseudo-beams that continue the scan
    from its last beam round to its first."""

    def __init__(self, angles_rad: FloatArray, bin_rad: float, stride: int, edge_rad: float) -> None:
        a = np.asarray(angles_rad, dtype=np.float64).ravel()
        if a.size == 0 or not np.isfinite(a).all():
            raise ValueError("obstacle memory: the beam angles must be finite and not empty")
        self.given = angles_rad
        """The array this layout was made from (the same array next time: no comparison)."""
        self.angles = a
        self.n_beams = a.size
        first, last = float(a[0]), float(a[-1])
        self.sign = 1.0 if last >= first else -1.0
        self.last = last
        self.width = max(0.0, _TWO_PI - abs(last - first))  # rad
        self.n_bins = math.ceil(self.width / bin_rad - 1e-9) if self.width > 0.0 else 0
        self.bin = self.width / self.n_bins if self.n_bins else 0.0
        blind = last + self.sign * (np.arange(self.n_bins) + 0.5) * self.bin
        self.all_angles = np.concatenate((a, blind))
        """The scan's beam angles followed by the pseudo-beams (rad, sensor frame)."""
        every = np.arange(0, a.size, stride)
        near = np.minimum(np.abs(a[every] - first), np.abs(a[every] - last)) <= edge_rad
        self.kept = every[near] if self.n_bins else every[:0]
        """The beams whose returns are remembered."""
        self.kept_angles = a[self.kept]

    def same(self, angles_rad: FloatArray) -> bool:
        if angles_rad is self.given:
            return True
        a = np.asarray(angles_rad)
        return a.size == self.n_beams and bool(np.array_equal(a.ravel(), self.angles))


class ObstacleMemory:
    """Recent returns of ``n_robots`` robots' scans, world frame, for their blind sectors.

    Parameters
    ----------
    n_robots:
        Robots this memory serves; calls name them by index ``0 .. n_robots - 1``.
    reach_m:
        Returns at this distance (m) from the sensor or farther are neither remembered
        nor given back (the obstacle range: what the avoidance is fed).
    params:
        :class:`MemoryParams`.
    mount:
        Sensor pose in the robot frame (m, rad); ``None`` = robot origin, forward.
    min_range_m:
        Shorter returns are not valid (m).
    """

    def __init__(self, n_robots: int, reach_m: float, params: MemoryParams | None = None,
                 mount: Pose | None = None, min_range_m: float = URG_MIN_RANGE_M) -> None:
        if n_robots < 0:
            raise ValueError(f"obstacle memory: n_robots must be >= 0, got {n_robots!r}")
        if not (math.isfinite(reach_m) and reach_m > 0.0):
            raise ValueError(f"obstacle memory: reach_m must be a finite number > 0 m, got {reach_m!r}")
        self.params = params if params is not None else MemoryParams()
        self.reach_m = reach_m
        self.mount = mount if mount is not None else Pose(0.0, 0.0, 0.0)
        self.min_range_m = min_range_m
        self.n_robots = n_robots
        self._sector: _Sector | None = None
        # per robot: path length (m) of the poses given, last position, whether seen
        self._odometer = np.zeros(n_robots)
        self._last_xy = np.zeros((n_robots, 2))
        self._has_pose = np.zeros(n_robots, dtype=bool)
        # the points (flat over all robots): owner, world x, y (m), time seen (s),
        # owner's odometer when seen (m)
        self._owner: IntArray = np.zeros(0, dtype=np.intp)
        self._pts = np.zeros((0, 4))  # columns x, y, t_seen, odometer

    def __len__(self) -> int:
        """Points remembered, all robots."""
        return int(self._owner.size)

    def count(self, robot: int) -> int:
        """Points remembered for ``robot``."""
        return int(np.count_nonzero(self._owner == robot))

    def forget(self, robot: int) -> None:
        """Drop everything remembered for ``robot`` and its travelled path (its daemon
        restarted: nothing of the old one survives)."""
        keep = self._owner != robot
        self._owner, self._pts = self._owner[keep], self._pts[keep]
        self._has_pose[robot] = False

    def _checked(self, robots: Sequence[int] | IntArray, ranges_m: FloatArray, angles_rad: FloatArray,
                 poses: Sequence[Pose]) -> tuple[FloatArray, _Sector, IntArray, FloatArray]:
        """The arguments of :meth:`fill` checked (``ValueError`` naming what is wrong):
        the ranges (S, n), the beam layout (a new one starts the memory again), the
        robot indices (S,) and the poses as rows ``x, y, theta`` (S, 3)."""
        rr = np.asarray(ranges_m, dtype=np.float64)
        if rr.ndim != 2:
            raise ValueError(f"obstacle memory: ranges_m must be (scans, beams), got shape {rr.shape}")
        sec = self._sector
        if sec is None or not sec.same(angles_rad):
            pr = self.params
            sec = self._sector = _Sector(angles_rad, pr.bin_rad, pr.stride, pr.edge_rad)
            self._owner, self._pts = self._owner[:0], self._pts[:0]  # another layout: start again
        ns = rr.shape[0]
        if rr.shape[1] != sec.n_beams:
            raise ValueError(f"obstacle memory: ranges_m has {rr.shape[1]} beams but angles_rad "
                             f"{sec.n_beams}")
        rob = np.asarray(robots, dtype=np.intp).ravel()
        if rob.size != ns or len(poses) != ns:
            raise ValueError(f"obstacle memory: {ns} scans, {rob.size} robots and {len(poses)} poses")
        if ns == 0:
            return rr, sec, rob, np.zeros((0, 3))
        ids = rob.tolist()  # a few robots: Python's min and max beat numpy's reductions
        if min(ids) < 0 or max(ids) >= self.n_robots:
            raise ValueError(f"obstacle memory: robot index outside 0..{self.n_robots - 1}")
        pz = np.array([(p.x_m, p.y_m, p.theta_rad) for p in poses], dtype=np.float64)
        # a finite sum means finite poses (an infinite one may be an overflow: look
        # closer); Python's sum of a few floats beats numpy's reductions
        if not math.isfinite(sum(pz.ravel().tolist())) and not np.isfinite(pz).all():
            raise ValueError("obstacle memory: a pose is not finite")
        return rr, sec, rob, pz

    def fill(self, robots: Sequence[int] | IntArray, ranges_m: FloatArray, angles_rad: FloatArray,
             poses: Sequence[Pose], now_s: float) -> tuple[FloatArray, FloatArray]:
        """The scans with their blind sectors filled from memory, and the memory updated.

        ``ranges_m`` (S, n): scan ``s`` of robot ``robots[s]`` (distinct indices), mapped
        with ``poses[s]`` (world frame) at time ``now_s`` (s); ``angles_rad`` (n,): the
        beam angles (rad, sensor frame, in scan order). Returns ``(ranges, angles)``:
        (S, n + b) ranges whose first n columns are ``ranges_m`` unchanged and whose b
        pseudo-beams hold the closest remembered point in each (``nan`` where none),
        and their (n + b,) angles, continuing the scan's order round the blind sector.

        The rules' steps: the robots' travel (:meth:`_travel`), the remembered points
        put in the pseudo-beams (:meth:`_recall`, rules 1-3), the scans' returns near
        the edges of the view remembered (:meth:`_edge_points`, rule 4).
        """
        rr, sec, rob, pz = self._checked(robots, ranges_m, angles_rad, poses)
        ns, nb = rr.shape[0], sec.n_bins
        if ns == 0:
            return np.zeros((0, sec.n_beams + nb)), sec.all_angles
        self._travel(rob, pz)
        m = self.mount
        sx, sy, sth = pz[:, 0], pz[:, 1], pz[:, 2]  # sensor pose, world frame
        if m.x_m != 0.0 or m.y_m != 0.0:
            c, s = np.cos(sth), np.sin(sth)
            sx = sx + c * m.x_m - s * m.y_m
            sy = sy + s * m.x_m + c * m.y_m
        if m.theta_rad != 0.0:
            sth = sth + m.theta_rad
        out = np.full((ns, sec.n_beams + nb), np.nan)
        out[:, :sec.n_beams] = rr
        keep_owner, keep_pts = self._recall(rob, sec, sx, sy, sth, now_s, out)
        new = self._edge_points(rr, sec, sx, sy, sth, rob, now_s)
        if new is not None:
            keep_owner = np.concatenate((keep_owner, new[0]))
            keep_pts = np.concatenate((keep_pts, new[1]))
        self._owner, self._pts = keep_owner, keep_pts
        return out, sec.all_angles

    def _travel(self, rob: IntArray, pz: FloatArray) -> None:
        """Add to robots ``rob``'s odometers the path to their poses ``pz`` (rows ``x, y,
        theta``) from the last ones given (a robot's first pose starts it, m)."""
        last = self._last_xy[rob]
        moved = np.hypot(pz[:, 0] - last[:, 0], pz[:, 1] - last[:, 1])
        self._odometer[rob] += moved * self._has_pose[rob]
        self._last_xy[rob] = pz[:, :2]
        self._has_pose[rob] = True

    def _recall(self, rob: IntArray, sec: _Sector, sx: FloatArray, sy: FloatArray, sth: FloatArray,
                now_s: float, out: FloatArray) -> tuple[IntArray, FloatArray]:
        """Put the closest remembered point of each pseudo-beam into ``out``'s blind
        sector (rules 1-3) for the scans of robots ``rob`` with sensor poses ``sx, sy``
        (m), ``sth`` (rad). Returns the memory that is kept: the points of the robots
        that did not scan, then those put into ``out``."""
        nb = sec.n_bins
        row_of = np.full(self.n_robots, -1, dtype=np.intp)
        row_of[rob] = np.arange(rob.size)
        owner, pts = self._owner, self._pts
        row = row_of[owner]
        mine = row >= 0
        n_mine = int(np.count_nonzero(mine))
        if n_mine == mine.size:  # every robot with points scanned (the simulator's usual tick)
            keep_owner, keep_pts = owner[:0], pts[:0]
            r, p = row, pts
        else:
            others = ~mine
            keep_owner, keep_pts = owner[others], pts[others]
            r, p = row[mine], pts[mine]
        if not (nb and n_mine):
            return keep_owner, keep_pts
        dx = p[:, 0] - sx[r]
        dy = p[:, 1] - sy[r]
        dist = np.hypot(dx, dy)
        rel = np.mod(sec.sign * (np.arctan2(dy, dx) - sth[r] - sec.last), _TWO_PI)
        pr = self.params
        ok = (rel > 0.0) & (rel < sec.width) & (dist < self.reach_m) & (dist >= self.min_range_m)
        ok &= now_s - p[:, 2] <= pr.max_age_s
        ok &= self._odometer[rob[r]] - p[:, 3] <= pr.max_travel_m
        if not np.count_nonzero(ok):
            return keep_owner, keep_pts
        r, p, dist = r[ok], p[ok], dist[ok]
        b = np.minimum((rel[ok] / sec.bin).astype(np.intp), nb - 1)
        key = r * nb + b
        # by pseudo-beam, closest first (dist / reach < 1: one float sort, no lexsort)
        order = (key + dist * (1.0 / self.reach_m)).argsort()
        k = key[order]
        first = np.ones(k.size, dtype=bool)
        first[1:] = k[1:] != k[:-1]
        sel = order[first]
        out[r[sel], sec.n_beams + b[sel]] = dist[sel]
        return np.concatenate((keep_owner, rob[r[sel]])), np.concatenate((keep_pts, p[sel]))

    def _edge_points(self, rr: FloatArray, sec: _Sector, sx: FloatArray, sy: FloatArray,
                     sth: FloatArray, rob: IntArray, now_s: float) -> tuple[IntArray, FloatArray] | None:
        """The returns of the scans ``rr`` to remember (rule 4: near the edges of the
        view, within the reach) as their owners and rows ``x, y`` (m, world frame),
        ``t_seen`` (s), odometer (m); None when there is none."""
        sub = rr[:, sec.kept]
        valid = (sub >= self.min_range_m) & (sub < self.reach_m)  # nan compares False
        si, bi = valid.nonzero()
        if not si.size:
            return None
        rv = sub[si, bi]
        bearing = sec.kept_angles[bi] + sth[si]
        new = np.empty((si.size, 4))
        new[:, 0] = sx[si] + rv * np.cos(bearing)
        new[:, 1] = sy[si] + rv * np.sin(bearing)
        new[:, 2] = now_s
        new[:, 3] = self._odometer[rob[si]]
        return rob[si], new

    def obstacles(self, robots: Sequence[int] | IntArray, ranges_m: FloatArray, angles_rad: FloatArray,
                  poses: Sequence[Pose], now_s: float, *, max_obstacles: int = 16
                  ) -> list[list[Obstacle]]:
        """:func:`~manetd.hw.obstacles.scans_to_obstacles` of the scans filled by
        :meth:`fill` (within the reach, with the memory's sensor mount): the obstacles
        of each scan, the remembered blind sector included. The daemon (one robot) and
        the simulator (all robots of a tick) both call this."""
        filled, angles = self.fill(robots, ranges_m, angles_rad, poses, now_s)
        if self._sector is not None and self._sector.n_bins:
            filled, angles = self._from_an_opening(filled, angles)  # (turns ``filled`` in place)
        return scans_to_obstacles(filled, angles, poses, self.reach_m, min_range_m=self.min_range_m,
                                  mount=self.mount, max_obstacles=max_obstacles)

    def _from_an_opening(self, filled: FloatArray, angles: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Each filled scan (a full circle) with returns on both sides of its first beam
        turned to start at its first beam without a return, with its own angles
        (S, n + b) (the others as they are): a wall that crosses the scan's first beam
        is then one run, not two (two pieces of one wall meeting at a corner
        that is not there would each get an avoidance task, and the corner's, pulling
        sideways, would switch on and off)."""
        ends = filled[:, [0, -1]]
        joined = ((ends >= self.min_range_m) & (ends < self.reach_m)).all(axis=1)
        if not np.count_nonzero(joined):
            return filled, angles  # no scan has returns on both sides of its first beam
        no_return = ~((filled >= self.min_range_m) & (filled < self.reach_m))
        start = no_return.argmax(axis=1)  # 0 when every beam has a return
        start[~joined] = 0  # a scan is turned only when it needs it, whatever the others
        if not np.count_nonzero(start):
            return filled, angles
        n = filled.shape[1]
        turned = np.empty((filled.shape[0], n))
        turned[:] = angles
        for j, k in enumerate(start.tolist()):  # a few rows: slices beat a fancy index
            if k:
                row = filled[j].copy()
                filled[j, :n - k] = row[k:]
                filled[j, n - k:] = row[:k]
                turned[j, :n - k] = angles[k:]
                turned[j, n - k:] = angles[:k]
        return filled, turned
