"""Hostile robot configurations: every one is refused fast with a ConfigError naming
the key, and ``manetd check-config`` exits 2 with one line (never a traceback, a hang
or a whole huge value in the message)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from manetd.cli import main as cli_main
from manetd.daemon.config import load_config
from manetd.daemon.config_sections import BeaconSection, ControlSection
from manetd.yamlconf import MAX_FILE_BYTES, ConfigError, build

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
ROBOT = (CONFIGS / "robot.yaml").read_text()


def _alias_bomb(levels: int, width: int) -> str:
    """``levels`` anchors, each a list of ``width`` aliases of the one before:
    ``width ** levels`` strings once expanded, a few KB as written."""
    parts = ['a0: &a0 ["lol"]']
    parts += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    return "{" + ", ".join(parts) + "}"


def _edit(old: str, new: str) -> Callable[[], str]:
    def make() -> str:
        assert old in ROBOT
        return ROBOT.replace(old, new, 1)
    return make


HOSTILE = {
    # name: (text maker, key in the message, problem text)
    "alias_bomb_9_levels": (_edit("  id: r1", "  id: " + _alias_bomb(9, 9)), "node.id",
                            "aliases expand to more than 10000 extra nodes"),
    "alias_inside_itself": (_edit("  id: r1", "  id: &loop [*loop]"), "node.id",
                            "an alias refers to a node that contains it"),
    "int_too_large_for_a_float": (_edit("rate_hz: 20.0", "rate_hz: 1" + "0" * 400),
                                  "control.rate_hz", "an integer of 401 digits (at most 64)"),
    "int_of_5000_digits": (_edit("rate_hz: 20.0", "rate_hz: 1" + "0" * 5000),
                           "control.rate_hz", "an integer of 5001 digits"),
    "deep_sequences": (_edit("rate_hz: 20.0", "rate_hz: " + "[" * 5000 + "]" * 5000),
                       "<top>", "nested deeper than 64 levels"),
    "deep_mappings": (_edit("rate_hz: 20.0", "rate_hz: " + "{a: " * 3000 + "1" + "}" * 3000),
                      "<top>", "nested deeper than 64 levels"),
    "deep_through_aliases": (_edit("  id: r1", "  id: {" + ", ".join(
        ["a0: &a0 [x]"] + [f"a{i}: &a{i} [*a{i - 1}]" for i in range(1, 100)]) + "}"),
        "node.id", "nested deeper than 64 levels once aliases are expanded"),
    "duplicate_key_flow": (_edit("node:\n  id: r1\n  kind: robot ", "node: {id: r1, id: r2}\n#"),
                           "node.id",
                           "given twice at line 6"),
    "duplicate_key_block": (_edit("  rate_hz: 20.0", "  rate_hz: 20.0\n  rate_hz: 10.0"),
                            "control.rate_hz", "given twice"),
    "sexagesimal": (_edit("rate_hz: 20.0", "rate_hz: 1:20"), "control.rate_hz",
                    "expected a number, got '1:20'"),
    "bad_explicit_bool": (_edit("blind: stop", "blind: !!bool maybe"), "<top>",
                          "'maybe' is not true or false"),
    "date": (_edit("interface: wlan0", "interface: !!timestamp 2024-01-01"), "<top>",
             "timestamp is not supported"),
    "huge_string": (_edit("  id: r1", "  id: " + "r" * 600_000), "node.id", "is not in team.roster"),
}


def _write(name: str, tmp_path: Path) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(HOSTILE[name][0]())
    return path


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_check_config_refuses_hostile_file_fast_with_exit_2(name: str, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    _, key, problem = HOSTILE[name]
    path = _write(name, tmp_path)
    t0 = time.monotonic()
    code = cli_main(["check-config", "--no-files", str(path)])  # in-process: the process one is below
    took_s = time.monotonic() - t0
    err = capsys.readouterr().err
    assert code == 2, err[-2000:]
    line = err.strip()
    assert line.startswith(f"REJECTED {path}: {key}") and problem in line, line[:500]
    assert len(line) < 600  # the value is quoted in bounded length
    assert took_s < 20.0  # a bounded parse (the bomb hung for minutes)


def test_check_config_process_refuses_every_hostile_file_with_one_line_each(tmp_path: Path) -> None:
    paths = [_write(name, tmp_path) for name in sorted(HOSTILE)]
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "check-config", "--no-files", *map(str, paths)],
                       capture_output=True, text=True, timeout=120)
    took_s = time.monotonic() - t0
    assert p.returncode == 2, p.stderr[-2000:]
    assert "Traceback" not in p.stderr and not p.stdout
    lines = p.stderr.strip().split("\n")
    assert [ln.split(": ", 1)[0] for ln in lines] == [f"REJECTED {path}" for path in paths], p.stderr[:2000]
    assert all(len(ln) < 600 for ln in lines)
    assert took_s < 60.0  # a process start and a bounded parse each (the bomb alone hung for minutes)


def test_alias_bomb_is_refused_in_milliseconds(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    bomb = _alias_bomb(9, 9)
    path.write_text(ROBOT.replace("  id: r1", "  id: " + bomb))
    assert len(bomb) < 1000  # under a kilobyte as written: 9 ** 9 strings expanded
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="aliases expand"):
        load_config(path)
    assert time.perf_counter() - t0 < 2.0


def test_aliases_within_the_bound_still_work(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    text = ROBOT.replace("drive:", "drive: &geometry", 1)
    text = text.replace("initial_pose:", "extra_drive_alias_check: *geometry\ninitial_pose:", 1)
    path.write_text(text)
    with pytest.raises(ConfigError, match="extra_drive_alias_check: unknown key"):
        load_config(path)  # the alias expanded (to a known mapping) under an unknown key


@pytest.mark.parametrize(("old", "new", "field", "value"), [
    ("rate_hz: 20.0", "rate_hz: 1.5e1", "rate_hz", 15.0),  # YAML 1.1: the string '1.5e1'
    ("rate_hz: 20.0", "rate_hz: 2e1", "rate_hz", 20.0),
    ("max_obstacles: 16", "max_obstacles: 010", "max_obstacles", 10),  # YAML 1.1: octal 8
    ("max_obstacles: 16", "max_obstacles: 0x10", "max_obstacles", 16),
])
def test_numbers_are_read_as_the_user_means(tmp_path: Path, old: str, new: str, field: str,
                                            value: float) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(ROBOT.replace(old, new, 1))
    got = getattr(load_config(path).control, field)
    assert got == value and type(got) is type(value)


def test_yes_and_no_are_strings_not_booleans(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(ROBOT.replace("interface: wlan0", "interface: no", 1))
    assert load_config(path).mesh.interface == "no"  # YAML 1.1: False, then "expected a string"


def test_python_values_out_of_float_range_give_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"rate_hz: expected a finite number, got <integer of 401"):
        build(ControlSection, {"rate_hz": 10**400}, "test")
    with pytest.raises(ConfigError, match=r"port: must be <= 65535, got <integer of 5001 digits>"):
        build(BeaconSection, {"port": 10**5000}, "test")
    with pytest.raises(ConfigError) as err:
        build(ControlSection, {"x" * 100_000: 1}, "test")
    assert "unknown key" in str(err.value) and len(str(err.value)) < 1000


def test_unreadable_kinds_of_file_are_config_errors(tmp_path: Path) -> None:
    not_utf8 = tmp_path / "latin1.yaml"
    not_utf8.write_bytes(ROBOT.replace("r1", "r\xe91").encode("latin-1"))
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        load_config(not_utf8)
    with pytest.raises(ConfigError, match="cannot read file: Is a directory"):
        load_config(tmp_path)
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        load_config(fifo)  # and does not wait for a writer
    big = tmp_path / "big.yaml"
    big.write_text(ROBOT + "#" * MAX_FILE_BYTES)
    with pytest.raises(ConfigError, match="file larger than"):
        load_config(big)
