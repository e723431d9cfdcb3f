"""Khepera III: values that would reverse or over-drive the wheels.

A factor or limit out of range is a configuration error naming the key and the
range; the driver refuses (counted, wheels stopped) any command the wire must not
carry, and the encoder never sends a speed beyond the motors' top speed.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from manetd.daemon import config_cli
from manetd.daemon.config import load_config
from manetd.hw import khepera_codec as khc
from manetd.hw.fake_khepera import FakeKhepera
from manetd.hw.khepera import KheperaDriver
from manetd.hw.khepera_codec import KheperaCommandRefusedError
from manetd.hw.khepera_config import KHEPERA_RANGES, KheperaConfig
from manetd.yamlconf import ConfigError

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

HOSTILE = [
    ("speed_units_per_mps", -218720.0),
    ("speed_units_per_mps", 0.0),
    ("speed_units_per_mps", 1.0e12),
    ("m_per_count", -3.0e-5),
    ("speed_units_per_mps_new", -218720.0),
    ("max_wheel_speed_mps", 3.0),
    ("watchdog_timeout_s", 60.0),
]


@pytest.mark.parametrize(("key", "value"), HOSTILE, ids=[f"{k}={v!r}" for k, v in HOSTILE])
def test_check_config_rejects_a_reversing_or_over_driving_factor(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str, value: float) -> None:
    data: dict[str, Any] = yaml.safe_load((CONFIGS / "robot.yaml").read_text())
    data["hardware"]["base"]["khepera"][key] = value
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    lo, hi, unit, _ = KHEPERA_RANGES[key]
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: hardware.base.khepera.{key}: must be in "
                          f"[{lo:.6g}, {hi:.6g}] {unit}, got {value!r}"), msg
    assert config_cli.run(argparse.Namespace(files=[str(path)], no_files=True, json=False)) == 2
    assert f"REJECTED {path}: hardware.base.khepera.{key}:" in capsys.readouterr().err


@pytest.mark.parametrize("key", sorted(KHEPERA_RANGES))
def test_every_factor_and_limit_has_both_bounds(key: str) -> None:
    lo, hi, _, _ = KHEPERA_RANGES[key]
    default = getattr(KheperaConfig(), key)
    assert default is None or all(lo <= v <= hi for v in (default if isinstance(default, tuple)
                                                           else (default,)))
    for bad in (lo - abs(lo) * 0.01 - 1e-9, hi * 1.01 + 1e-9, -hi, math.nan, math.inf):
        value: Any = bad if not isinstance(default, tuple) else (*default[:-1], bad)
        if isinstance(default, int) and not isinstance(default, bool):
            if not math.isfinite(bad):
                continue
            value = math.floor(bad) if bad < lo else math.ceil(bad)
        with pytest.raises(ConfigError, match=rf"^: {key}(\[5\])?: must be in \["):
            KheperaConfig(**{key: value}).validate()


def test_a_driver_refuses_a_config_that_was_never_loaded() -> None:
    with pytest.raises(ConfigError, match="speed_units_per_mps: must be in"):
        KheperaDriver("loop://", KheperaConfig(speed_units_per_mps=-218720.0))


def test_a_factor_of_zero_is_not_the_default() -> None:
    with pytest.raises(ConfigError, match=r"got 0\.0 \(fix"):
        KheperaConfig(speed_units_per_mps=0.0).validate()


# -- the encoder boundary ------------------------------------------------------------


def test_encoder_refuses_what_the_motors_cannot_do() -> None:
    assert khc.set_speed_command(khc.MAX_SPEED_UNITS, -khc.MAX_SPEED_UNITS) == (
        f"D,l{khc.MAX_SPEED_UNITS},l-{khc.MAX_SPEED_UNITS}\n".encode())
    for left, right in ((100_000_000_000, 0), (0, -khc.MAX_SPEED_UNITS - 1), (70_000, 0)):
        with pytest.raises(khc.KheperaProtocolError, match="beyond"):
            khc.set_speed_command(left, right, limit_units=65_000)
    with pytest.raises(khc.KheperaProtocolError, match="not an integer"):
        khc.set_speed_command(1.5, 0)  # type: ignore[arg-type]


@seed(12_4)
@settings(max_examples=400, deadline=None)
@given(st.integers(-(1 << 40), 1 << 40), st.integers(-(1 << 40), 1 << 40),
       st.integers(0, khc.MAX_SPEED_UNITS * 2))
def test_fuzz_speed_encoder_sends_in_range_or_refuses(left: int, right: int, limit: int) -> None:
    bound = min(limit, khc.MAX_SPEED_UNITS)
    try:
        line = khc.set_speed_command(left, right, limit)
    except khc.KheperaProtocolError:
        assert max(abs(left), abs(right)) > bound
        return
    assert max(abs(left), abs(right)) <= bound
    assert [int(f.lstrip("l")) for f in line.decode().strip().split(",")[1:]] == [left, right]


speeds = st.floats(allow_nan=True, allow_infinity=True) | st.floats(-1.0, 1.0)


@seed(12_4)
@settings(max_examples=400, deadline=None)
@given(speeds, speeds,
       st.floats(*khc.SPEED_UNITS_PER_MPS_RANGE), st.floats(khc.MOTOR_MIN_SPEED_MPS, khc.MOTOR_MAX_SPEED_MPS))
def test_fuzz_wheel_speeds_never_reverse_or_over_drive(
        left: float, right: float, factor: float, max_mps: float) -> None:
    d = KheperaDriver("loop://", KheperaConfig(speed_units_per_mps=factor, max_wheel_speed_mps=max_mps))
    try:
        _, lu, ru = d.speed_request(left, right)
    except KheperaCommandRefusedError as exc:
        assert not (math.isfinite(left) and math.isfinite(right)), exc
        return
    for mps, units in ((left, lu), (right, ru)):
        assert units == 0 or (units > 0) == (mps > 0), (mps, units)
        assert abs(units) <= round(khc.MOTOR_MAX_SPEED_MPS * factor) <= khc.MAX_SPEED_UNITS


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_speed_that_is_not_finite_is_refused_counted_and_stops_the_wheels(bad: float) -> None:
    fake = FakeKhepera()
    d = KheperaDriver(fake.port)
    try:
        d.connect(watchdog=False)
        d.set_speeds(0.1, 0.1)
        moving = fake.speed_commands()[-1]
        assert not moving.is_stop
        with pytest.raises(KheperaCommandRefusedError, match="not finite"):
            d.set_speeds(bad, 0.1)
        after = [c for c in fake.speed_commands() if c.time_s > moving.time_s]
        assert after and all(c.is_stop for c in after), after
        assert d.stats.refused_commands == 1 and "not finite" in d.stats.last_error
        assert d.set_speeds(0.1, 0.1) == (21872, 21872)  # the next good command goes out
    finally:
        d.close()
        fake.close()
