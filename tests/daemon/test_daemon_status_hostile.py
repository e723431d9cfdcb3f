"""Clients of the status socket against hostile answers: huge numbers, deep nesting,
bytes that are not JSON. ``parse_answer`` and ``pose_from_status`` raise only
``StatusAnswerError``; the telemetry sender's poller thread counts the bad answer and
goes on."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from manetd.daemon.status_query import (
    MAX_ANSWER_DEPTH,
    MAX_NUMBER_DIGITS,
    StatusAnswerError,
    parse_answer,
    query_status,
)
from manetd.geometry import Pose
from manetd.telemetry.status_client import PosePoller, pose_from_status

HOSTILE = {
    "huge_int": b'{"pose": {"x_m": 1' + b"0" * 400 + b', "y_m": 0, "theta_rad": 0}}\n',
    "5000_digits": b'{"pose": {"x_m": ' + b"9" * 5000 + b', "y_m": 0, "theta_rad": 0}}\n',
    "huge_float": b'{"pose": {"x_m": 1e999, "y_m": 0, "theta_rad": 0}}\n',
    "deep_list": b'{"pose": ' + b"[" * 100_000 + b"]" * 100_000 + b"}\n",
    "deep_object": b'{"a": ' * 200 + b"1" + b"}" * 200 + b"\n",
    "not_utf8": b'{"pose": "\xff\xfe"}\n',
    "nan": b'{"pose": {"x_m": NaN, "y_m": 0, "theta_rad": 0}}\n',
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_answers_raise_only_the_answer_error(name: str) -> None:
    with pytest.raises(StatusAnswerError) as err:
        pose_from_status(parse_answer(HOSTILE[name], "s.sock"))
    assert len(str(err.value)) < 300  # names the problem, does not quote the flood


def test_pose_from_status_refuses_ints_beyond_float_range() -> None:
    with pytest.raises(StatusAnswerError, match=r"pose\.x_m is a huge integer"):
        pose_from_status({"pose": {"x_m": 10**400, "y_m": 0, "theta_rad": 0}})
    assert pose_from_status({"pose": {"x_m": 10**18, "y_m": -1, "theta_rad": 0}}) == Pose(1e18, -1.0, 0.0)


def test_limits_leave_the_daemons_own_answer_alone() -> None:
    ok = {"loop": {"ticks": 2**64 - 1}, "parts": {"wheels": {"a": [[1, 2], {"b": None}]}}}
    assert parse_answer(json.dumps(ok).encode() + b"\n") == ok
    depth_ok: Any = 1
    for _ in range(MAX_ANSWER_DEPTH - 1):
        depth_ok = [depth_ok]
    assert parse_answer(json.dumps({"d": depth_ok}).encode() + b"\n")["d"] == depth_ok
    with pytest.raises(StatusAnswerError, match="nested deeper"):
        parse_answer(json.dumps({"d": [depth_ok]}).encode() + b"\n")
    with pytest.raises(StatusAnswerError, match="digits"):
        parse_answer(b'{"n": 1' + b"0" * MAX_NUMBER_DIGITS + b"}\n")


# -- properties --------------------------------------------------------------------

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4),
    max_leaves=30)


@seed(12_8)
@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=300) | json_values.map(lambda v: json.dumps(v).encode() + b"\n"))
def test_fuzz_answer_parser_raises_only_its_error(data: bytes) -> None:
    with contextlib.suppress(StatusAnswerError):
        obj = parse_answer(data)
        assert isinstance(obj, dict)
        with contextlib.suppress(StatusAnswerError):
            pose_from_status(obj)


@seed(12_8)
@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(["x_m", "y_m", "theta_rad", "z"]),
                       json_values | st.integers(-(10**400), 10**400), max_size=4) | json_values)
def test_fuzz_pose_from_status_raises_only_its_error(pose: Any) -> None:
    try:
        p = pose_from_status({"pose": pose})
    except StatusAnswerError:
        return
    assert p is None or all(abs(v) < float("inf") for v in (p.x_m, p.y_m, p.theta_rad))


# -- the poller thread ---------------------------------------------------------------


@contextlib.contextmanager
def _serving(path: Path, answers: list[bytes]) -> Iterator[list[int]]:
    """A status socket that answers ``answers[0]`` to every request (the test swaps it)."""
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(path))
    listener.listen(8)
    listener.settimeout(0.05)
    count = [0]
    stop = threading.Event()

    def run() -> None:
        while not stop.is_set():
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            with conn:
                conn.settimeout(1.0)
                with contextlib.suppress(OSError):
                    conn.recv(64)
                    conn.sendall(answers[0])
                    count[0] += 1

    t = threading.Thread(target=run, name="hostile-status")
    t.start()
    try:
        yield count
    finally:
        stop.set()
        t.join(2.0)
        listener.close()


@pytest.mark.parametrize("name", ["huge_int", "deep_list", "5000_digits"])
def test_the_poller_thread_survives_hostile_answers(short_tmp: Path, name: str) -> None:
    answers = [HOSTILE[name]]
    poller = PosePoller(str(short_tmp / "s.sock"), interval_s=0.01, timeout_s=0.5, max_age_s=100.0)
    with _serving(short_tmp / "s.sock", answers) as served:
        poller.start()
        try:
            deadline = time.monotonic() + 10.0
            while poller.bad_answers < 3:
                assert time.monotonic() < deadline, (poller.queries, poller.last_error)
                time.sleep(0.01)
            assert poller.latest() is None
            assert poller._thread is not None and poller._thread.is_alive()
            answers[0] = b'{"pose": {"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5}}\n'
            while poller.latest() is None:
                assert time.monotonic() < deadline, (poller.queries, poller.last_error)
                time.sleep(0.01)
        finally:
            poller.close()
    assert poller.latest() == Pose(1.0, 2.0, 0.5)
    assert poller.failures == poller.bad_answers >= 3 and served[0] >= 4
    assert "pose" in poller.last_error or "JSON" in poller.last_error or "nested" in poller.last_error


def test_query_status_on_a_hostile_answer_names_it(short_tmp: Path) -> None:
    with _serving(short_tmp / "s.sock", [HOSTILE["deep_list"]]), \
            pytest.raises(StatusAnswerError, match="nested deeper"):
        query_status(short_tmp / "s.sock", 2.0)
