"""World physics, kinematics and the simulated URG laser."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manetd.geometry import Pose, raycast, raycast_circles
from manetd.sim import gap_kernel, laser_kernel, motion_kernel
from manetd.sim import world as world_mod
from manetd.sim.jit import plain
from manetd.sim.kinematics import integrate_wheels
from manetd.sim.laser import LaserModel, urg_angles_rad
from manetd.sim.world import World

BOX = np.array([[-5.0, -5.0, 5.0, -5.0], [5.0, -5.0, 5.0, 5.0], [5.0, 5.0, -5.0, 5.0],
                [-5.0, 5.0, -5.0, -5.0]])


def test_urg_has_682_steps_over_240_degrees() -> None:
    a = urg_angles_rad()
    assert a.size == 682
    assert a[0] == pytest.approx((44 - 384) * 2 * math.pi / 1024)
    assert a[-1] == pytest.approx((725 - 384) * 2 * math.pi / 1024)
    assert math.degrees(a[-1] - a[0]) == pytest.approx(681 * 360 / 1024)


@pytest.mark.parametrize("seed", range(40))
def test_laser_matches_the_brute_force_ray_caster(seed: int) -> None:
    rng = np.random.default_rng(seed)
    walls = rng.uniform(-5, 5, (8, 4))
    centres = rng.uniform(-4, 4, (4, 2))
    ox, oy, th = (*rng.uniform(-3, 3, 2), rng.uniform(-4, 4))
    if np.any(np.hypot(centres[:, 0] - ox, centres[:, 1] - oy) < 0.3):
        centres = centres[np.hypot(centres[:, 0] - ox, centres[:, 1] - oy) >= 0.3]
    laser = LaserModel()
    got = laser.cast(ox, oy, th, walls, centres, 0.2)
    ang = laser.angles_rad + th
    ref = np.minimum(raycast(ox, oy, ang, walls, 5.6), raycast_circles(ox, oy, ang, centres, 0.2, 5.6))
    ref[ref < 0.02] = np.inf
    both_inf = np.isinf(got) & np.isinf(ref)
    assert np.all(both_inf | np.isclose(got, ref, rtol=1e-9, atol=1e-9))


@pytest.mark.parametrize("seed", range(6))
def test_many_sensors_many_obstacles_match_the_brute_force_ray_caster(seed: int) -> None:
    """Enough walls and bodies that the vectorised beam-range path runs (not the
    few-obstacles float path), several sensors in one cast."""
    rng = np.random.default_rng(100 + seed)
    walls = rng.uniform(-6, 6, (70, 4))
    centres = rng.uniform(-5, 5, (60, 2))
    sensors = np.column_stack((rng.uniform(-3, 3, (4, 2)), rng.uniform(-4, 4, 4)))
    laser = LaserModel()
    per_sensor = [centres[np.hypot(centres[:, 0] - x, centres[:, 1] - y) >= 0.3]
                  for x, y, _ in sensors]
    got = laser.cast_many(sensors, [walls] * 4, per_sensor, 0.1)
    for k, (ox, oy, th) in enumerate(sensors.tolist()):
        ang = laser.angles_rad + th
        ref = np.minimum(raycast(ox, oy, ang, walls, 5.6),
                         raycast_circles(ox, oy, ang, per_sensor[k], 0.1, 5.6))
        ref[ref < 0.02] = np.inf
        both_inf = np.isinf(got[k]) & np.isinf(ref)
        assert np.all(both_inf | np.isclose(got[k], ref, rtol=1e-9, atol=1e-9))


def test_scan_sees_walls_and_other_bodies_within_range_only() -> None:
    walls = np.array([[3.0, -10.0, 3.0, 10.0]])
    w = World(walls, {"a": Pose(0.0, 0.0, 0.0), "b": Pose(0.0, 2.0, 0.0)})
    r = w.scan("a")
    a = w.laser.angles_rad
    front = np.argmin(np.abs(a))
    assert r[front] == pytest.approx(3.0)
    left = np.argmin(np.abs(a - math.pi / 2))
    assert r[left] == pytest.approx(2.0 - 0.06)
    back = np.argmin(np.abs(a + math.pi / 2))
    assert math.isinf(r[back])  # nothing within 5.6 m to the right


def test_straight_and_turning_wheels() -> None:
    p = integrate_wheels(Pose(0.0, 0.0, 0.0), 10.0, 10.0, 0.02, 0.09, 1.0)
    assert (p.x_m, p.y_m, p.theta_rad) == pytest.approx((0.2, 0.0, 0.0))
    # spin on the spot: w = r (wR - wL) / L
    p = integrate_wheels(Pose(1.0, 1.0, 0.0), -5.0, 5.0, 0.02, 0.1, 1.0)
    assert (p.x_m, p.y_m) == pytest.approx((1.0, 1.0))
    assert p.theta_rad == pytest.approx(2.0)
    # a quarter circle of radius v / w
    v, w = 0.1, 0.5
    r, axle = 0.02, 0.1
    wr, wl = (v + w * axle / 2) / r, (v - w * axle / 2) / r
    p = integrate_wheels(Pose(0.0, 0.0, 0.0), wl, wr, r, axle, math.pi / 2 / w)
    assert (p.x_m, p.y_m) == pytest.approx((v / w, v / w))


def test_a_body_driven_into_a_wall_stops_and_counts_one_collision() -> None:
    w = World(BOX, {"a": Pose(4.5, 0.0, 0.0)}, mobile=["a"])
    w.set_wheels("a", 10.0, 10.0)
    for _ in range(100):
        w.step(0.1)
    assert w.collisions == 1
    assert w.pose("a").x_m <= 5.0 - 0.06 + 1e-9
    assert w.clearances()[0] >= 0.0
    x_stop = w.pose("a").x_m
    w.set_wheels("a", -10.0, -10.0)  # backing off is allowed
    w.step(0.1)
    assert w.pose("a").x_m == pytest.approx(x_stop - 10.0 * w.body.drive.wheel_radius_m * 0.1)
    w.set_wheels("a", 10.0, 10.0)
    for _ in range(40):
        w.step(0.1)
    assert w.collisions == 2


def test_bodies_do_not_pass_through_each_other() -> None:
    w = World(BOX, {"a": Pose(-1.0, 0.0, 0.0), "b": Pose(1.0, 0.0, math.pi)}, mobile=["a", "b"])
    w.set_wheels("a", 10.0, 10.0)
    w.set_wheels("b", 10.0, 10.0)
    for _ in range(60):
        w.step(0.1)
    assert w.distance("a", "b") >= 0.12 - 1e-9
    assert w.collisions == 2


@pytest.mark.parametrize("compiled", [True, False])
def test_free_bodies_move_exactly_as_the_kinematics_say(compiled: bool,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The physics step's loop kernel gives every free body the pose of
    integrate_wheels to the bit (straight runs, arcs, headings wrapped past +-pi),
    compiled and as plain Python; a body in contact only turns."""
    if not compiled:
        monkeypatch.setattr(motion_kernel, "wrap_angle", plain(motion_kernel.wrap_angle))
        monkeypatch.setattr(motion_kernel, "arc_step", plain(motion_kernel.arc_step))
        monkeypatch.setattr(world_mod, "move_bodies", plain(motion_kernel.move_bodies))
    rng = np.random.default_rng(11)
    start = {f"n{k}": Pose(-4.0 + 0.9 * k, 3.0 * math.sin(k), math.pi - 0.05 * k) for k in range(9)}
    start["wall"] = Pose(4.8, 0.0, 0.0)  # driven into the wall
    w = World(BOX, start, mobile=list(start)[1:])  # n0 stays put
    drive = w.body.drive
    for _ in range(40):
        cmd = {n: tuple(rng.uniform(-5.0, 5.0, 2)) if rng.random() < 0.8 else (3.0, 3.0) for n in start}
        cmd["wall"] = (5.0, 5.2)
        before = {n: w.pose(n) for n in start}
        for n, (left, right) in cmd.items():
            w.set_wheels(n, float(left), float(right))
        w.step(0.1)
        for i, n in enumerate(start):
            left, right = w.wheels[i].tolist()
            want = integrate_wheels(before[n], left, right, drive.wheel_radius_m, drive.axle_m, 0.1)
            if n == "n0":
                assert w.pose(n) == before[n]
            elif not w._touching[i]:
                assert w.pose(n) == want
            else:
                assert (w.pose(n).x_m, w.pose(n).y_m, w.pose(n).theta_rad) == (
                    before[n].x_m, before[n].y_m, want.theta_rad)
    assert w.collisions == 1 and w._touching[-1]


def test_static_nodes_ignore_wheel_commands_and_limits_hold() -> None:
    w = World(BOX, {"base": Pose(0.0, 0.0, 0.0), "a": Pose(-3.0, 0.0, 0.0)}, mobile=["a"])
    w.set_wheels("base", 10.0, 10.0)
    w.set_wheels("a", 100.0, 50.0)  # saturated, keeping the curvature
    left, right = w.wheels[1]
    lim = w.body.drive.wheel_max_radps
    assert max(abs(left), abs(right)) == pytest.approx(lim)
    assert left / right == pytest.approx(2.0)
    w.step(0.1)
    assert w.pose("base") == Pose(0.0, 0.0, 0.0)


def test_batched_scans_equal_single_scans() -> None:
    rng = np.random.default_rng(11)
    walls = rng.uniform(-6, 6, (10, 4))
    poses = {f"n{k}": Pose(*rng.uniform(-4, 4, 2), rng.uniform(-3, 3)) for k in range(6)}
    w = World(walls, poses)
    many = w.scan_many(list(poses))
    for k, n in enumerate(poses):
        assert np.array_equal(many[k], w.scan(n))
    assert np.isfinite(many).any()


@pytest.mark.parametrize("seed", range(8))
def test_a_cast_limited_to_a_reach_keeps_every_return_within_it(seed: int) -> None:
    """The simulator casts only as far as the obstacle range when nothing else reads a
    scan: every return nearer than the reach is the full scan's, bit for bit, and a
    beam the full scan sees farther reads no nearer return (a farther one, or none)."""
    rng = np.random.default_rng(200 + seed)
    walls = np.vstack((BOX, rng.uniform(-5, 5, (12, 4))))
    poses = {f"n{k}": Pose(*rng.uniform(-4, 4, 2), rng.uniform(-3, 3)) for k in range(8)}
    w = World(walls, poses)
    full = w.scan_many(list(poses))
    for reach in (0.5, 1.5, 3.0):
        short = w.scan_many(list(poses), reach)
        near = full < reach
        assert near.any()
        assert np.array_equal(short[near], full[near])
        assert np.all(short[~near] >= reach)


@pytest.mark.parametrize("seed", range(6))
def test_beams_not_evenly_spaced_match_the_brute_force_ray_caster(seed: int) -> None:
    """A laser whose beams are not evenly spaced takes the kernel's every-beam path."""
    rng = np.random.default_rng(300 + seed)
    angles = np.sort(rng.uniform(-2.0, 2.0, 200))
    walls = rng.uniform(-5, 5, (8, 4))
    centres = rng.uniform(-4, 4, (5, 2))
    ox, oy, th = (*rng.uniform(-3, 3, 2), rng.uniform(-4, 4))
    centres = centres[np.hypot(centres[:, 0] - ox, centres[:, 1] - oy) >= 0.3]
    laser = LaserModel(angles_rad=angles)
    got = laser.cast(ox, oy, th, walls, centres, 0.2)
    ang = angles + th
    ref = np.minimum(raycast(ox, oy, ang, walls, 5.6), raycast_circles(ox, oy, ang, centres, 0.2, 5.6))
    ref[ref < 0.02] = np.inf
    assert np.isfinite(ref).any()
    assert np.all((np.isinf(got) & np.isinf(ref)) | np.isclose(got, ref, rtol=1e-9, atol=1e-9))


@pytest.mark.parametrize("uniform", [True, False])
def test_compiled_kernels_equal_their_plain_python_code(uniform: bool,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """manetd.sim.jit compiles the kernels when numba is installed; the plain Python code
    (what runs without numba) gives the same ranges and gaps."""
    rng = np.random.default_rng(7)
    angles = urg_angles_rad() if uniform else np.sort(rng.uniform(-2.0, 2.0, 300))
    sensors = np.column_stack((rng.uniform(-4, 4, (6, 2)), rng.uniform(-3, 3, 6)))
    points = np.ascontiguousarray(sensors[:, :2])
    walls = np.vstack((BOX, rng.uniform(-5, 5, (10, 4))))
    centres = np.vstack((points, rng.uniform(-4, 4, (6, 2))))
    own = np.arange(6, dtype=np.intp)
    a0, da = float(angles[0]), float(angles[1] - angles[0])

    def run() -> tuple[np.ndarray, np.ndarray]:
        out = np.full((6, angles.size), np.inf)
        laser_kernel.cast_beams(sensors, own, walls, centres, 0.06, 2.5, np.cos(angles),
                                np.sin(angles), uniform, a0, da, out)
        g = np.empty(6)
        gap_kernel.body_gaps(points, own, walls, centres, 0.06, g)
        return out, g

    ranges, gaps = run()  # compiled (if numba is there) before the helpers are swapped
    for mod in (laser_kernel, gap_kernel):  # the plain functions, calling plain helpers
        for name, fn in list(vars(mod).items()):
            if hasattr(fn, "py_func"):
                monkeypatch.setattr(mod, name, plain(fn))
    plain_ranges, plain_gaps = run()
    assert np.isfinite(ranges).sum() > 100
    both_inf = np.isinf(ranges) & np.isinf(plain_ranges)
    assert np.all(both_inf | np.isclose(ranges, plain_ranges, rtol=1e-12, atol=0.0))
    assert np.allclose(gaps, plain_gaps, rtol=1e-12, atol=0.0)


def test_clearances_match_a_brute_force_distance() -> None:
    rng = np.random.default_rng(5)
    poses = {f"n{k}": Pose(*rng.uniform(-4, 4, 2), 0.0) for k in range(7)}
    w = World(BOX, poses)
    xy = w.xy
    ref = []
    for j in range(7):
        walls = min(_point_segment(xy[j], seg) for seg in BOX) - w.body.radius_m
        others = min(math.hypot(*(xy[j] - xy[m])) for m in range(7) if m != j) - w.body.diameter_m
        ref.append(min(walls, others))
    assert np.allclose(w.clearances(), ref, rtol=0.0, atol=1e-12)


def _point_segment(p: np.ndarray, seg: np.ndarray) -> float:
    a, b = seg[:2], seg[2:]
    t = min(1.0, max(0.0, float(np.dot(p - a, b - a) / np.dot(b - a, b - a))))
    return float(np.hypot(*(p - a - t * (b - a))))


@pytest.mark.parametrize("compiled", [True, False])
def test_range_noise_is_one_draw_per_return_then_the_range_limits(compiled: bool,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """A seed's scans stay the seed's: one normal draw per return, scan after scan in
    beam order, added before the range limits (a return pushed out of range reads inf);
    beams without a return draw nothing. The same as plain Python."""
    import manetd.sim.laser as laser_mod
    if not compiled:
        for name in ("count_returns", "finish_returns"):
            monkeypatch.setattr(laser_mod, name, plain(getattr(laser_kernel, name)))
    model = LaserModel(noise_m=0.05, rng=np.random.default_rng(3))
    sensors = np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 1.0]])
    centres = np.array([[0.3, 0.0], [3.0, 1.0]])
    raw = np.full((2, model.angles_rad.size), np.inf)
    laser_kernel.cast_beams(sensors, np.array([-1, -1], dtype=np.intp), BOX, centres, 0.06, math.inf,
                            model._cos, model._sin, True, model._a0, model._da, raw)
    got = model.cast_near(sensors, np.array([-1, -1], dtype=np.intp), BOX, centres, 0.06)
    hit = np.isfinite(raw)
    want = raw.copy()
    want[hit] += np.random.default_rng(3).normal(0.0, 0.05, int(hit.sum()))
    want[(want < model.min_range_m) | (want > model.max_range_m)] = np.inf
    assert np.array_equal(got, want)
    assert np.isinf(got[hit]).any() and np.isfinite(got).sum() > 500  # the range limit at work
