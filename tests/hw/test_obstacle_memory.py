"""The blind-sector memory: carried forward under motion, expiry, bounds, and it never
stands in for what the current scan sees."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.geometry import FloatArray, Obstacle, Pose, raycast
from manetd.hw.obstacle_memory import MemoryParams, ObstacleMemory
from manetd.hw.obstacles import scan_to_obstacles
from manetd.sim.laser import urg_angles_rad

ANGLES = urg_angles_rad()  # 682 beams over 240 degrees, as the URG-04LX
REACH_M = 1.5
WALL = np.array([[0.5, -3.0, 0.5, 3.0]])  # x = 0.5 m


def scan(pose: Pose, walls: FloatArray = WALL) -> FloatArray:
    """What the laser at ``pose`` sees of ``walls`` (m), inf past the reach."""
    return raycast(pose.x_m, pose.y_m, ANGLES + pose.theta_rad, walls, REACH_M)


def dist(obs: list[Obstacle], x: float, y: float) -> float:
    """Distance (m) from ``(x, y)`` to the closest obstacle (inf if none)."""
    best = math.inf
    for o in obs:
        cx, cy = o.closest_point(x, y)
        best = min(best, math.hypot(cx - x, cy - y))
    return best


def step(mem: ObstacleMemory, pose: Pose, now_s: float, walls: FloatArray = WALL) -> list[Obstacle]:
    return mem.obstacles([0], scan(pose, walls)[None, :], ANGLES, [pose], now_s)[0]


def turn_away(mem: ObstacleMemory, x_m: float = 0.0, now_s: float = 0.0) -> float:
    """Face the wall at x = 0.5 from ``(x_m, 0)``, then turn in place until it lies
    straight behind (heading pi), one scan every 0.1 s. Returns the time (s)."""
    t = now_s
    for k in range(19):  # 0 .. pi in 10 degree steps
        step(mem, Pose(x_m, 0.0, k * math.pi / 18), t)
        t += 0.1
    return t


def test_a_wall_turned_behind_the_robot_is_still_there() -> None:
    mem = ObstacleMemory(1, REACH_M)
    t = turn_away(mem)
    behind = Pose(0.0, 0.0, math.pi)
    # the laser alone sees the wall only where the blind sector's edges cut it, 1 m off
    alone = scan_to_obstacles(scan(behind), ANGLES, behind, REACH_M)
    assert dist(alone, 0.0, 0.0) == pytest.approx(0.5 / math.cos(math.radians(60.0)), abs=0.01)
    obs = step(mem, behind, t)
    assert dist(obs, 0.0, 0.0) == pytest.approx(0.5, abs=0.01)
    # the wall straight behind is there as one wall: its foot, not only pieces at the edges
    foot = [o for o in obs if math.hypot(*np.subtract(o.closest_point(0.0, 0.0), (0.5, 0.0))) < 0.02]
    assert foot


def test_remembered_points_are_carried_forward_by_the_pose() -> None:
    """Backing away from the wall it cannot see any more, the robot keeps the wall where
    it is in the world: its distance grows with what it travelled."""
    mem = ObstacleMemory(1, REACH_M)
    t = turn_away(mem)
    for k in range(1, 6):  # 5 cm per scan, heading pi: away from the wall, which stays behind
        x = -0.05 * k
        p = Pose(x, 0.02 * k, math.pi)
        obs = step(mem, p, t)
        t += 0.1
        assert dist(obs, p.x_m, p.y_m) == pytest.approx(0.5 - x, abs=0.01)


def test_forgotten_after_max_age() -> None:
    mem = ObstacleMemory(1, REACH_M, MemoryParams(max_age_s=5.0))
    t = turn_away(mem)
    behind = Pose(0.0, 0.0, math.pi)
    assert dist(step(mem, behind, t + 4.0), 0.0, 0.0) == pytest.approx(0.5, abs=0.01)
    # the last points near the wall's foot were seen before t - 0.5 s: only the pieces
    # the blind sector's edges cut are left, 1 m off
    assert dist(step(mem, behind, t + 6.0), 0.0, 0.0) == pytest.approx(1.0, abs=0.01)


def test_forgotten_after_max_travel() -> None:
    mem = ObstacleMemory(1, REACH_M, MemoryParams(max_travel_m=0.4))
    t = turn_away(mem)
    # slide sideways along the wall (it stays in the blind sector), 0.1 m per scan
    for k in range(1, 4):
        assert dist(step(mem, Pose(0.0, 0.1 * k, math.pi), t), 0.0, 0.1 * k) == pytest.approx(0.5, abs=0.01)
        t += 0.1
    for k in range(4, 8):
        obs = step(mem, Pose(0.0, 0.1 * k, math.pi), t)
        t += 0.1
    # the wall's piece seen during the turn (at y = 0) is gone; what the blind sector's
    # edges saw on the way is still carried
    assert dist(obs, 0.5, 0.3) > 0.3
    assert dist(obs, 0.0, 0.7) < 0.75


def test_a_restarted_daemon_remembers_nothing() -> None:
    mem = ObstacleMemory(1, REACH_M)
    t = turn_away(mem)
    mem.forget(0)
    assert mem.count(0) == 0
    assert dist(step(mem, Pose(0.0, 0.0, math.pi), t), 0.0, 0.0) == pytest.approx(1.0, abs=0.01)


def test_a_remembered_point_back_in_view_is_dropped() -> None:
    """The wall is taken away while it is behind; facing its place again, the robot
    sees nothing there and the memory does not bring it back."""
    mem = ObstacleMemory(1, REACH_M)
    t = turn_away(mem)
    none = np.zeros((0, 4))
    for k in range(18, -1, -1):  # turn back to face where the wall was
        obs = step(mem, Pose(0.0, 0.0, k * math.pi / 18), t, none)
        t += 0.1
    assert obs == []
    assert mem.count(0) == 0


def test_the_current_scan_is_passed_on_unchanged() -> None:
    mem = ObstacleMemory(1, REACH_M)
    t = turn_away(mem)
    pose = Pose(0.0, 0.0, math.pi)
    box = np.array([[-0.4, -0.2, -0.4, 0.2]])  # something in front now
    ranges = scan(pose, box)
    filled, angles = mem.fill([0], ranges[None, :], ANGLES, [pose], t)
    n = ANGLES.size
    assert np.array_equal(filled[0, :n], ranges, equal_nan=True)
    assert np.array_equal(angles[:n], ANGLES)
    assert np.isfinite(filled[0, n:]).any()  # and the wall behind fills the blind sector


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi)),
                min_size=1, max_size=12),
       st.floats(0.3, 1.2), st.floats(-math.pi / 4, math.pi / 4))
def test_never_hides_a_current_return(path: list[tuple[float, float, float]], box_x: float,
                                      box_a: float) -> None:
    """Every return of the current scan within the reach is within the fit tolerance of
    an obstacle given to the Brain, whatever the memory holds."""
    mem = ObstacleMemory(1, REACH_M)
    walls = np.array([[0.5, -3.0, 0.5, 3.0], [-3.0, 0.6, 3.0, 0.6],
                      [box_x * math.cos(box_a) - 0.1, box_x * math.sin(box_a),
                       box_x * math.cos(box_a) + 0.1, box_x * math.sin(box_a) - 0.1]])
    t = 0.0
    for x, y, th in path:
        pose = Pose(x, y, th)
        ranges = scan(pose, walls)
        obs = mem.obstacles([0], ranges[None, :], ANGLES, [pose], t, max_obstacles=1000)[0]
        t += 0.1
        ok = np.isfinite(ranges) & (ranges < REACH_M) & (ranges >= 0.02)
        bearing = ANGLES[ok] + th
        for px, py in zip(x + ranges[ok] * np.cos(bearing), y + ranges[ok] * np.sin(bearing), strict=True):
            assert dist(obs, float(px), float(py)) <= 0.05 + 1e-9


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-math.pi, math.pi)),
                min_size=1, max_size=25))
def test_bounded_per_robot(path: list[tuple[float, float, float]]) -> None:
    params = MemoryParams()
    mem = ObstacleMemory(1, REACH_M, params)
    walls = np.array([[0.5, -3.0, 0.5, 3.0], [-3.0, 0.6, 3.0, 0.6], [-0.9, -3.0, -0.9, 3.0]])
    blind_beams = math.ceil((2 * math.pi - (ANGLES[-1] - ANGLES[0])) / params.bin_rad - 1e-9)
    bound = blind_beams + math.ceil(ANGLES.size / params.stride)  # more than the edge beams
    for k, (x, y, th) in enumerate(path):
        step(mem, Pose(x, y, th), 0.1 * k, walls)
        assert mem.count(0) <= bound


def test_robots_in_one_call_are_each_their_own() -> None:
    """The simulator's call for several robots at once gives each what the daemon's
    one-robot call gives it."""
    together = ObstacleMemory(2, REACH_M)
    alone = [ObstacleMemory(1, REACH_M), ObstacleMemory(1, REACH_M)]
    walls = np.array([[0.5, -3.0, 0.5, 3.0], [-3.0, 0.6, 3.0, 0.6]])
    t = 0.0
    for k in range(19):
        poses = [Pose(0.0, 0.0, k * math.pi / 18), Pose(-0.2, 0.1 * k / 18, -k * math.pi / 18)]
        ranges = np.stack([scan(p, walls) for p in poses])
        both = together.obstacles([0, 1], ranges, ANGLES, poses, t)
        each = [m.obstacles([0], ranges[j:j + 1], ANGLES, [poses[j]], t)[0] for j, m in enumerate(alone)]
        assert both == each
        t += 0.1
    assert together.count(0) == alone[0].count(0) > 0


def test_bad_calls_are_refused() -> None:
    mem = ObstacleMemory(1, REACH_M)
    r = scan(Pose(0.0, 0.0, 0.0))[None, :]
    with pytest.raises(ValueError, match="robot index"):
        mem.fill([1], r, ANGLES, [Pose(0.0, 0.0, 0.0)], 0.0)
    with pytest.raises(ValueError, match="not finite"):
        mem.fill([0], r, ANGLES, [Pose(math.nan, 0.0, 0.0)], 0.0)
    with pytest.raises(ValueError, match="beams"):
        mem.fill([0], r[:, :10], ANGLES, [Pose(0.0, 0.0, 0.0)], 0.0)
    with pytest.raises(ValueError, match="max_travel_m"):
        MemoryParams(max_travel_m=0.0)
