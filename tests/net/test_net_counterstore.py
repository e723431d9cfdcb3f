"""Counter starts persisted across restarts."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from manetd.mission.messages import HelpRelease
from manetd.net.beacons import BeaconCodec, BeaconVerifier
from manetd.net.counterstore import STEP, next_counter_start

KEY = b"c" * 32


def test_counter_start_grows_even_when_the_clock_goes_back(tmp_path: Path) -> None:
    f = tmp_path / "counter"
    first = next_counter_start(f, 1_765_000_000.0)
    assert first == 1_765_000_000 * 10**6 and f.read_text() == f"{first}\n"
    second = next_counter_start(f, 5.0)  # rebooted without RTC: 1970
    assert second == first + STEP
    third = next_counter_start(f, 1_900_000_000.0)  # the clock is far ahead: it decides
    assert third == 1_900_000_000 * 10**6
    # a receiver that knew the first process accepts the one that started in 1970
    v = BeaconVerifier(KEY, ["r1"], rate_hz=1e6, burst=1e6)
    a = BeaconCodec(KEY, "r1", counter_start=first)
    for _ in range(1000):
        assert v.decode(a.encode(HelpRelease("r1", 1, "r2")), ("10.0.0.1", 1), 0.0) is not None
    b = BeaconCodec(KEY, "r1", counter_start=second)
    assert v.decode(b.encode(HelpRelease("r1", 1, "r2")), ("10.0.0.1", 1), 1.0) is not None


def test_corrupt_or_unwritable_state_falls_back_to_the_clock(tmp_path: Path,
                                                              caplog: pytest.LogCaptureFixture) -> None:
    f = tmp_path / "counter"
    f.write_text("garbage")
    with caplog.at_level(logging.WARNING):
        assert next_counter_start(f, 100.0) == 100 * 10**6
    assert "cannot use the saved beacon counter" in caplog.text
    assert next_counter_start(f, 50.0) == 100 * 10**6 + STEP  # repaired by the last call
    missing_dir = tmp_path / "no" / "such" / "counter"
    with caplog.at_level(logging.WARNING):
        assert next_counter_start(missing_dir, 7.0) == 7 * 10**6
    assert "cannot save" in caplog.text
