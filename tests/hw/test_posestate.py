"""Pose continuity across daemon restarts: the odometry resumes from a saved reading,
the state file is taken up only when it is this node's, from this boot, and the
wheel travel since is possible; hostile files are refused with a reason, never a
crash."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from manetd.geometry import Pose
from manetd.hw.fake_khepera import FakeKhepera
from manetd.hw.khepera import KheperaDriver
from manetd.hw.khepera_codec import MOTOR_MAX_SPEED_MPS
from manetd.hw.odometry import EncoderOdometry
from manetd.hw.posestate import (
    MAX_STATE_BYTES,
    PoseState,
    ResumeContext,
    StateFileError,
    decode_state,
    encode_state,
    load_state,
    read_boot_id,
    resume_problem,
    save_state,
)

BOOT = "0b7c4a39-5a1f-4e0c-9d9e-3f1f2a6b7c8d"
MPC = 0.03068e-3  # m per count, firmware >= 3
AXLE = 0.0885


def _state(**kw: object) -> PoseState:
    base: dict[str, object] = dict(node="r2", boot_id=BOOT, monotonic_s=100.0,
                                   belief=Pose(30.1, -1.4, 0.47), odometry=Pose(30.0, -1.5, 0.45),
                                   counts=(120_000, 95_000))
    base.update(kw)
    return PoseState(**base)  # type: ignore[arg-type]


def _ctx(counts: tuple[int, int], monotonic_s: float, **kw: object) -> ResumeContext:
    base: dict[str, object] = dict(node="r2", boot_id=BOOT, monotonic_s=monotonic_s, counts=counts,
                                   m_per_count=MPC, counter_bits=32,
                                   max_speed_mps=MOTOR_MAX_SPEED_MPS)
    base.update(kw)
    return ResumeContext(**base)  # type: ignore[arg-type]


# -- odometry ----------------------------------------------------------------------


def test_odometry_resumes_exactly_with_the_travel_made_while_down() -> None:
    # one daemon: 1 m straight, then its state; the robot then turns on with the last
    # command (constant wheel speeds: 45 deg to the left on a 3 cm radius)
    # while no daemon runs; an odometry resumed from the state ends, with one
    # reading, where one that never stopped reading (50 readings) ends
    mpc = 1e-5
    live = EncoderOdometry(mpc, AXLE, pose=Pose(2.0, 0.5, 0.0))
    live.update(1000, 2000)
    saved_pose = live.update(101_000, 102_000)
    saved_counts = live.counts
    assert saved_counts == (101_000, 102_000)
    for k in range(1, 51):  # 50 readings of -0.2 mm (left) and +1.2 mm (right)
        truth = live.update(101_000 - 20 * k, 102_000 + 120 * k)
    end = (101_000 - 1000, 102_000 + 6000)

    resumed = EncoderOdometry(mpc, AXLE)
    resumed.resume(saved_pose, saved_counts)
    got = resumed.update(*end)  # one reading: the whole travel while down
    assert (got.x_m, got.y_m, got.theta_rad) == pytest.approx(
        (truth.x_m, truth.y_m, truth.theta_rad), abs=1e-9)
    assert math.degrees(truth.theta_rad) == pytest.approx(45.3, abs=0.1)
    # what the restarted daemon did before: a new odometry at its start pose
    restarted = EncoderOdometry(mpc, AXLE, pose=saved_pose)
    stale = restarted.update(*end)
    assert abs(stale.theta_rad - truth.theta_rad) > math.radians(40.0)


def test_odometry_step_is_the_exact_arc_however_long() -> None:
    # constant wheel speeds for a long time (a robot turning on with no daemon):
    # one reading gives the circle the wheels drove, not a chord at mid heading
    o = EncoderOdometry(1e-5, AXLE)
    o.update(0, 0)
    radius, turn = 0.2, math.pi / 2  # a quarter circle of 0.2 m radius, to the left
    left = round((radius - AXLE / 2) * turn / 1e-5)
    right = round((radius + AXLE / 2) * turn / 1e-5)
    p = o.update(left, right)
    assert (p.x_m, p.y_m, p.theta_rad) == pytest.approx((radius, radius, turn), abs=1e-4)


# -- the decision ------------------------------------------------------------------


def test_a_state_of_this_node_boot_and_possible_travel_is_taken_up() -> None:
    s = _state()
    # 2 s down, the right wheel 0.6 m (0.3 m/s): possible
    assert resume_problem(s, _ctx((120_000, 95_000 + round(0.6 / MPC)), 102.0)) is None
    # across the 32-bit wrap of the counters: a small step
    wrap = _state(counts=(2**31 - 100, -(2**31) + 50))
    assert resume_problem(wrap, _ctx((-(2**31) + 900, -(2**31) + 50), 101.0)) is None


REFUSED = [
    ("other-boot", _state(), _ctx((120_000, 95_000), 101.0,
                                  boot_id="ffffffff-5a1f-4e0c-9d9e-3f1f2a6b7c8d"), "other_boot"),
    ("boot-unknown", _state(), _ctx((120_000, 95_000), 101.0, boot_id=""), "no_boot_id"),
    ("other-node", _state(node="r1"), _ctx((120_000, 95_000), 101.0), "other_node"),
    ("future", _state(), _ctx((120_000, 95_000), 50.0), "clock"),
    # a Khepera reset: 120000 counts (3.7 m) back in 1 s
    ("counters-reset", _state(), _ctx((0, 0), 101.0), "impossible_travel"),
]


@pytest.mark.parametrize(("state", "now", "reason"), [r[1:] for r in REFUSED],
                         ids=[r[0] for r in REFUSED])
def test_a_state_that_cannot_be_this_robots_now_is_refused(state: PoseState, now: ResumeContext,
                                                           reason: str) -> None:
    problem = resume_problem(state, now)
    assert problem is not None and problem[0] == reason, problem


def test_impossible_travel_names_the_wheel_and_the_bound() -> None:
    # 1 m of the left wheel in 1 s: the motors make at most 0.333 m/s
    problem = resume_problem(_state(), _ctx((120_000 + round(1.0 / MPC), 95_000), 101.0))
    assert problem is not None
    reason, why = problem
    assert reason == "impossible_travel"
    assert "left wheel travelled +1.000 m in 1.000 s" in why and "at most 0.383 m" in why


# -- the file ----------------------------------------------------------------------


def test_state_round_trips_through_an_atomic_file(tmp_path: Path) -> None:
    path = tmp_path / "pose-state.json"
    s = _state()
    save_state(path, s)
    assert load_state(path) == s
    assert not (tmp_path / "pose-state.json.tmp").exists()
    assert len(path.read_bytes()) < 300
    boot = read_boot_id()
    assert len(boot) == 36  # this machine's /proc/sys/kernel/random/boot_id
    assert read_boot_id(tmp_path / "none") == ""


HOSTILE_FILES: list[tuple[str, bytes, str]] = [
    ("empty", b"", "malformed"),
    ("truncated", encode_state(_state())[:57], "malformed"),
    ("garbage", bytes(range(256)), "malformed"),
    ("not-an-object", b"[1, 2, 3]", "malformed"),
    ("nan", encode_state(_state()).replace(b"30.1", b"NaN"), "malformed"),
    ("deep", b"[" * 3000 + b"]" * 3000, "too_large"),
    ("nested-1000", b"[" * 1500 + b"]" * 1500, "malformed"),
    ("version", encode_state(_state()).replace(b'"version":1', b'"version":2'), "unknown_version"),
    ("missing-key", json.dumps({"version": 1, "node": "r2"}).encode(), "bad_field"),
    ("huge-x", encode_state(_state()).replace(b"30.1", b"1e300"), "bad_field"),
    ("heading", encode_state(_state()).replace(b"0.47", b"7.0"), "bad_field"),
    ("bool-count", encode_state(_state()).replace(b"120000", b"true"), "bad_field"),
    ("huge-count", encode_state(_state()).replace(b"120000", b"9" * 40), "bad_field"),
    ("boot-id", encode_state(_state()).replace(BOOT.encode(), b"../../etc/passwd"), "bad_field"),
    ("negative-time", encode_state(_state()).replace(b"100.0", b"-1.0"), "bad_field"),
]


@pytest.mark.parametrize(("data", "reason"), [(d, r) for _, d, r in HOSTILE_FILES],
                         ids=[n for n, _, _ in HOSTILE_FILES])
def test_a_hostile_state_file_is_refused_with_its_reason(tmp_path: Path, data: bytes,
                                                         reason: str) -> None:
    path = tmp_path / "state.json"
    path.write_bytes(data)
    with pytest.raises(StateFileError) as err:
        load_state(path)
    assert err.value.reason == reason, err.value
    assert len(str(err.value)) < 300  # a message, not the file


def test_a_state_path_that_is_not_a_regular_file_never_blocks(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "zero").symlink_to("/dev/zero")
    (tmp_path / "dir").mkdir()
    t0 = time.monotonic()
    for name in ("fifo", "zero", "dir"):
        with pytest.raises(StateFileError) as err:
            load_state(tmp_path / name)
        assert err.value.reason == "unreadable", (name, err.value)
    assert time.monotonic() - t0 < 1.0
    with pytest.raises(StateFileError) as err:
        load_state(tmp_path / "absent")
    assert err.value.reason == "missing"
    (tmp_path / "big").write_bytes(b" " * (MAX_STATE_BYTES + 1))
    with pytest.raises(StateFileError) as err:
        load_state(tmp_path / "big")
    assert err.value.reason == "too_large"


_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=40),
                     lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=10), c,
                                                                         max_size=8),
                     max_leaves=30)
_FIELDS = ("version", "node", "boot_id", "monotonic_s", "belief", "odometry", "counts")


@seed(12_1)
@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=600))
def test_fuzz_any_bytes_are_a_state_or_a_state_file_error(data: bytes) -> None:
    try:
        decode_state(data)
    except StateFileError as exc:
        assert exc.reason in {"malformed", "too_large", "bad_field", "unknown_version"}


@seed(12_1)
@settings(max_examples=500, deadline=None)
@given(st.dictionaries(st.sampled_from(_FIELDS), _json, max_size=7), st.booleans())
def test_fuzz_state_shaped_json_is_a_valid_state_or_refused(doc: dict[str, object],
                                                            complete: bool) -> None:
    if complete:  # the good document with the drawn fields put over it
        doc = {**json.loads(encode_state(_state())), **doc}
    try:
        data = json.dumps(doc).encode()
    except ValueError:
        return
    try:
        s = decode_state(data)
    except StateFileError:
        return
    # whatever got through is a usable pose state
    for p in (s.belief, s.odometry):
        assert all(math.isfinite(v) for v in (p.x_m, p.y_m, p.theta_rad))
        assert -math.pi <= p.theta_rad <= math.pi
    assert all(isinstance(c, int) and not isinstance(c, bool) for c in s.counts)
    assert s.monotonic_s >= 0.0 and s.node


def test_the_driver_takes_the_counters_as_they_are() -> None:
    # the pose continuity rests on this: connecting does not reset the encoders
    with FakeKhepera(encoder_start=(123_456, -7_890)) as fake:
        d = KheperaDriver(fake.port)
        try:
            d.connect(watchdog=False)
            assert d.odometry is not None and d.odometry.counts == (123_456, -7_890)
        finally:
            d.close()
