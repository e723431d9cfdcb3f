"""A restarted daemon knows where its robot is: the wheels take up the pose state a
previous daemon left (and the travel since, from the encoders), or start at the
initial pose and say why; the daemon and its EKF start from that belief."""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path

import pytest
import serial

from manetd.daemon.core import Daemon
from manetd.daemon.devices import KheperaWheels
from manetd.daemon.wiring import EkfLocalizer
from manetd.geometry import Pose, wrap_angle
from manetd.hw.fake_khepera import FakeKhepera
from manetd.hw.khepera_config import KheperaConfig
from manetd.hw.posestate import load_state
from manetd.hw.wheelstop import stop_wheels
from manetd.loc.odometry import compose, delta_from_wheels
from manetd.loc.params import LocParams

from .daemon_fakes import make_config, make_fakes

START = Pose(2.0, 0.5, 0.3)


def _wheels(fake: FakeKhepera, tmp: Path, **kw: object) -> KheperaWheels:
    opts: dict[str, object] = {"node": "r1", "state_file": str(tmp / "pose-state.json"),
                               "state_period_s": 0.05}
    opts.update(kw)
    return KheperaWheels(fake.port, KheperaConfig(), START, **opts)  # type: ignore[arg-type]


async def _drive(w: KheperaWheels, left: float, right: float, seconds: float) -> None:
    """Ticks at 20 Hz as the daemon makes them: pose, belief, command."""
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        w.remember(w.pose())
        await w.command(left, right)
        await asyncio.sleep(0.05)


def _off(a: Pose, b: Pose) -> tuple[float, float]:
    """Position (m) and heading (deg) difference."""
    return (math.hypot(a.x_m - b.x_m, a.y_m - b.y_m),
            abs(math.degrees(wrap_angle(a.theta_rad - b.theta_rad))))


async def test_wheels_resume_the_pose_with_the_turn_made_while_no_daemon_ran(tmp_path: Path) -> None:
    with FakeKhepera(pose=START) as fake:
        first = _wheels(fake, tmp_path)
        await first.open()
        assert first.resumed() is None and first.resume["reason"] == "missing"
        await _drive(first, 0.08, 0.02, 1.5)  # an arc to the right
        await first.close()
        saved = load_state(tmp_path / "pose-state.json")
        # the robot turns on the spot for 1.2 s with nobody to stop it (a daemon
        # killed mid-turn leaves its last command running)
        with serial.serial_for_url(fake.port, timeout=0.5) as port:
            port.write(b"D,l-11000,l11000\n")
            assert port.read_until(b"\n").strip() == b"d"
        await asyncio.sleep(1.2)
        await asyncio.to_thread(stop_wheels, fake.port)
        truth = fake.pose
        turned = abs(math.degrees(wrap_angle(truth.theta_rad - saved.odometry.theta_rad)))
        assert turned > 60.0

        second = _wheels(fake, tmp_path)
        await second.open()
        try:
            assert second.resumed() == (saved.belief, (0.0, 0.0))
            dist, heading = _off(second.pose(), truth)
            # the EKF of the new daemon predicts the turn from the wheel travel since
            # the saved reading: the same turn as the odometry's
            left, right = second.travel_m()
            turn = wrap_angle(second.pose().theta_rad - saved.odometry.theta_rad)
            assert left < 0.0 < right
            assert wrap_angle((right - left) / second.driver.config.axle_m - turn) == pytest.approx(
                0.0, abs=1e-9)
            snap = second.snapshot()["resume"]
        finally:
            await second.close()
    # within what the odometry of the first daemon's drive was off (a few mm: two wheel
    # speeds within one reading), though the robot turned by > 60 deg in between
    assert dist < 0.01 and heading < 0.2, (second.pose(), truth)
    assert snap["resumed"] is True and snap["down_s"] >= 1.2
    assert snap["travel_m"][0] < -0.05 < 0.05 < snap["travel_m"][1]


async def test_wheels_refuse_another_boots_state_and_start_at_the_initial_pose(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    boot = tmp_path / "boot_id"
    boot.write_text("0b7c4a39-5a1f-4e0c-9d9e-3f1f2a6b7c8d\n")
    with FakeKhepera(pose=START) as fake:
        first = _wheels(fake, tmp_path, boot_id_path=boot)
        await first.open()
        await _drive(first, 0.1, 0.1, 0.5)
        await first.close()
        assert load_state(tmp_path / "pose-state.json").boot_id == boot.read_text().strip()
        boot.write_text("ffffffff-5a1f-4e0c-9d9e-3f1f2a6b7c8d\n")  # the robot rebooted
        second = _wheels(fake, tmp_path, boot_id_path=boot)
        await second.open()
        try:
            pose, snap = second.pose(), second.snapshot()["resume"]
        finally:
            await second.close()
    assert pose == START
    assert snap["resumed"] is False and snap["reason"] == "other_boot"
    assert snap["refused"] == {"other_boot": 1}
    assert "starting at the initial pose (2.000 m, 0.500 m, 17.2 deg): written during boot" in caplog.text


@pytest.mark.parametrize("content", [b"{\"version\": 1, \"node\": ", b"\x00" * 100, b"[" * 2000])
async def test_a_broken_state_file_is_logged_and_the_daemon_starts_at_the_initial_pose(
        tmp_path: Path, caplog: pytest.LogCaptureFixture, content: bytes) -> None:
    (tmp_path / "pose-state.json").write_bytes(content)
    with FakeKhepera(pose=START) as fake:
        w = _wheels(fake, tmp_path)
        await w.open()
        try:
            pose, snap = w.pose(), w.snapshot()["resume"]
            await _drive(w, 0.05, 0.05, 0.3)
        finally:
            await w.close()
    assert pose == START and snap["reason"] == "malformed" and snap["refused"] == {"malformed": 1}, snap
    assert "not a JSON state" in caplog.text
    assert load_state(tmp_path / "pose-state.json").node == "r1"  # replaced by a good one


async def test_a_state_file_that_cannot_be_written_is_counted_and_the_wheels_go_on(
        tmp_path: Path) -> None:
    with FakeKhepera(pose=START) as fake:
        w = _wheels(fake, tmp_path, state_file=str(tmp_path / "no-such-dir" / "s.json"))
        await w.open()
        try:
            await _drive(w, 0.05, 0.05, 0.4)
            snap = w.snapshot()
        finally:
            await w.close()
    assert snap["state"]["writes"] == 0 and snap["state"]["write_failures"] >= 2
    assert snap["healthy"] and snap["commands"] >= 4


async def test_the_daemon_and_its_ekf_start_from_the_resumed_belief(tmp_path: Path) -> None:
    room = tmp_path / "room.yaml"
    room.write_text("name: room\nwalls:\n  - [0, 0, 6, 0]\n  - [6, 0, 6, 4]\n  - [6, 4, 0, 4]\n"
                    "  - [0, 4, 0, 0]\n")
    belief, axle = Pose(3.0, 2.0, 1.0), 0.0885
    loc = EkfLocalizer(str(room), START, LocParams(), axle)
    f = make_fakes()
    f.wheels.resumed_from = (belief, (0.1, 0.1))
    f.wheels.travel = (0.3, 0.3 + axle * 0.25)  # from there: an arc, 0.2 m and 0.25 rad
    parts = f.parts(with_laser=False)
    parts.localizer = loc
    d = Daemon(make_config(tmp_path), parts)
    await d.start()
    try:
        assert d.pose == belief  # before the first tick
        await f.decider.wait_steps(2)
    finally:
        await d.close()
    # the EKF moved from the belief by the wheel travel since the belief's, as an arc
    want = compose(belief, delta_from_wheels(0.2, 0.2 + axle * 0.25, axle))
    got = f.wheels.beliefs[-1]  # what the Brain was given, handed back to the wheels
    assert (got.x_m, got.y_m, got.theta_rad) == pytest.approx((want.x_m, want.y_m, want.theta_rad),
                                                              abs=1e-9)
    assert d.pose == got
