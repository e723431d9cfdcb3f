"""The simulator's compiled obstacle stage gives the daemon's obstacles and memory, bit
for bit: along robots' walks through walls (memory carried, robots that skip a scan, a
restarted daemon) and on random scans (dropouts, many runs, the cap, beam layouts,
sensor mounts); the kernels' plain Python form is the same algorithm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.geometry import FloatArray, Pose, raycast
from manetd.hw.obstacle_memory import MemoryParams, ObstacleMemory
from manetd.hw.obstacles import _by_scan_then
from manetd.sim import endpoint_fit_kernel, memory_kernel, obstacle_kernel
from manetd.sim import obstacles as sim_obstacles
from manetd.sim.jit import is_compiled, plain
from manetd.sim.laser import urg_angles_rad
from manetd.sim.obstacles import CompiledObstacleMemory, sim_obstacle_memory

ANGLES = urg_angles_rad()
REACH_M = 1.5
# a corridor 1.2 m wide with a turn, a pillar and a doorway: walls on every side
WALLS = np.array([[-2.0, -0.6, 3.0, -0.6], [-2.0, 0.6, 2.0, 0.6], [3.0, -0.6, 3.0, 4.0],
                  [2.0, 0.6, 2.0, 4.0], [0.8, -0.1, 1.0, 0.1], [-2.0, -0.6, -2.0, 0.6],
                  [2.0, 2.0, 2.4, 2.0], [2.6, 2.0, 3.0, 2.0]])


def walk(k: int, j: int) -> Pose:
    """Robot ``j``'s pose at step ``k``: along the corridor and up the turn, turning
    round now and then (the blind sector sweeps the walls)."""
    s = 0.03 * k + 0.4 * j
    x, y = (s - 1.5, 0.1 * math.sin(s + j)) if s < 4.0 else (2.5, s - 4.0)
    return Pose(x, y, math.remainder(0.35 * k + 1.3 * j + 2.0 * math.sin(0.05 * k), 2.0 * math.pi))


def scans(poses: list[Pose], rng: np.random.Generator) -> FloatArray:
    """What the laser sees at ``poses``, with noise and dropouts (nan)."""
    out = np.stack([raycast(p.x_m, p.y_m, ANGLES + p.theta_rad, WALLS, 5.6) for p in poses])
    out += rng.normal(0.0, 0.005, out.shape)
    out[rng.random(out.shape) < 0.02] = np.nan
    return out


def same_memory(a: ObstacleMemory, b: ObstacleMemory) -> bool:
    return (np.array_equal(a._owner, b._owner) and np.array_equal(a._pts, b._pts)
            and np.array_equal(a._odometer, b._odometer) and np.array_equal(a._has_pose, b._has_pose))


@pytest.fixture
def compiled_only() -> None:
    if not is_compiled(memory_kernel.fill_memory):
        pytest.fail("numba (the sim extra) is not installed: the simulator's obstacle stage runs as numpy")


@pytest.mark.usefixtures("compiled_only")
def test_robots_walking_through_walls_get_the_daemons_obstacles() -> None:
    rng = np.random.default_rng(3)
    ref = ObstacleMemory(3, REACH_M)
    fast = sim_obstacle_memory(3, REACH_M)
    assert isinstance(fast, CompiledObstacleMemory)
    remembered = 0
    for k in range(400):
        due = [j for j in range(3) if not (j == 1 and k % 7 == 3)]  # robot 1 skips a scan now and then
        if k == 250:
            ref.forget(2)
            fast.forget(2)
        poses = [walk(k, j) for j in due]
        ranges = scans(poses, rng)
        want = ref.obstacles(due, ranges, ANGLES, poses, 0.1 * k)
        got = fast.obstacles(due, ranges, ANGLES, poses, 0.1 * k)
        assert got == want, k
        assert same_memory(fast, ref), k
        remembered = max(remembered, len(ref))
    assert remembered > 100  # the memory was in use, not empty all along


ranges_st = st.lists(st.one_of(st.floats(0.0, 2.0), st.just(math.nan), st.just(math.inf)),
                     min_size=40, max_size=40)


def layouts() -> st.SearchStrategy[FloatArray]:
    """Beam layouts: the URG's 240 degrees cut to 40 beams, the same decreasing, and a
    full circle (no blind sector)."""
    return st.sampled_from([np.linspace(-2.0944, 2.0944, 40), np.linspace(2.0944, -2.0944, 40),
                            np.linspace(-math.pi, math.pi, 40, endpoint=False)])


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.lists(ranges_st, min_size=1, max_size=3), min_size=1, max_size=6), layouts(),
       st.integers(0, 20), st.sampled_from([None, Pose(0.05, -0.02, 0.1)]),
       st.floats(0.2, 1.0))
def test_random_scans_give_the_daemons_obstacles(seq: list[list[list[float]]], angles: FloatArray,
                                                 max_obstacles: int, mount: Pose | None,
                                                 travel_m: float) -> None:
    """Dense random returns: many runs (fitted all at once, capped, the rest fitted
    after), dropouts, a mount off the robot's origin, memory forgotten by travel."""
    if not is_compiled(memory_kernel.fill_memory):
        pytest.fail("numba (the sim extra) is not installed")
    params = MemoryParams(max_travel_m=travel_m, bin_rad=0.2)
    ref = ObstacleMemory(3, 1.8, params, mount)
    fast = CompiledObstacleMemory(3, 1.8, params, mount)
    for k, rows in enumerate(seq):
        robots = list(range(len(rows)))
        poses = [Pose(0.1 * k + 0.3 * j, -0.05 * k, 0.7 * k - j) for j in robots]
        ranges = np.array(rows)
        want = ref.obstacles(robots, ranges, angles, poses, 0.1 * k, max_obstacles=max_obstacles)
        got = fast.obstacles(robots, ranges, angles, poses, 0.1 * k, max_obstacles=max_obstacles)
        assert got == want
        assert same_memory(fast, ref)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.integers(0, 4), st.sampled_from([0.0, 0.5, 1.0, 1.25]) | st.floats(0.0, 3.0)),
                max_size=70), st.booleans())
def test_the_kernels_sort_is_the_daemons_stable_order(items: list[tuple[int, float]], one: bool) -> None:
    """Items by scan, then value, ties in their order (many ties: a corner's two
    segments are as far from the robot)."""
    scan = np.array([0 if one else s for s, _ in items], dtype=np.intp)
    value = np.array([v for _, v in items], dtype=np.float64)
    want = _by_scan_then(scan, value, one)
    assert np.array_equal(obstacle_kernel._stable_order(scan, value, one), want)
    assert np.array_equal(plain(obstacle_kernel._stable_order)(scan, value, one), want)


def test_the_plain_kernels_are_the_same_algorithm(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without compilation (``NUMBA_DISABLE_JIT``, debugging) the kernels give the same
    obstacles to rounding (Python's ``math.hypot`` rounds differently from the C
    library's in the last bit)."""
    for module in (memory_kernel, obstacle_kernel, endpoint_fit_kernel, sim_obstacles):
        for name, fn in list(vars(module).items()):  # every compiled function, imported ones too
            if callable(fn) and plain(fn) is not fn:
                monkeypatch.setattr(module, name, plain(fn))
    rng = np.random.default_rng(5)
    ref = ObstacleMemory(2, REACH_M)
    slow = CompiledObstacleMemory(2, REACH_M)
    n_obstacles = 0
    for k in range(0, 300, 15):
        poses = [walk(k, 0), walk(k, 1)]
        ranges = scans(poses, rng)
        want = ref.obstacles([0, 1], ranges, ANGLES, poses, 0.1 * k)
        got = slow.obstacles([0, 1], ranges, ANGLES, poses, 0.1 * k)
        assert [len(o) for o in got] == [len(o) for o in want]
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(np.array(g).reshape(-1, 4), np.array(w).reshape(-1, 4), atol=1e-12)
            n_obstacles += len(w)
    assert n_obstacles > 100


def test_bad_calls_are_refused_as_by_the_daemons_memory() -> None:
    mem = CompiledObstacleMemory(1, REACH_M)
    r = np.full((1, ANGLES.size), 1.0)
    with pytest.raises(ValueError, match="robot index"):
        mem.obstacles([1], r, ANGLES, [Pose(0.0, 0.0, 0.0)], 0.0)
    with pytest.raises(ValueError, match="not finite"):
        mem.obstacles([0], r, ANGLES, [Pose(math.nan, 0.0, 0.0)], 0.0)
    with pytest.raises(ValueError, match="beams"):
        mem.obstacles([0], r[:, :10], ANGLES, [Pose(0.0, 0.0, 0.0)], 0.0)
    assert mem.obstacles([], np.zeros((0, ANGLES.size)), ANGLES, [], 0.0) == []
