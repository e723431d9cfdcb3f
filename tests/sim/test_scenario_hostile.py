"""Hostile scenarios, maps and ``manetd sim`` flags: refused before anything runs,
with an error naming the file and the key (or the flag), exit status 2; what is
accepted shows progress from the start and fits in the machine's memory."""

from __future__ import annotations

import argparse
import dataclasses
import io
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from manetd.sim import budget
from manetd.sim import cli as sim_cli
from manetd.sim.cli import ProgressBar
from manetd.sim.runner import Simulation
from manetd.sim.scenario import MAX_TICKS, RobotSpec, load_scenario
from manetd.yamlconf import ConfigError

from .conftest import WriteScenario

ROOT = Path(__file__).resolve().parents[2]
MAP = (ROOT / "configs" / "maps" / "corridor.yaml").read_text()


def _refused(write_scenario: WriteScenario, data: dict[str, Any]) -> ConfigError:
    path = write_scenario(data)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    # refused while loading, long before a run would start (generous: 2001 robot specs
    # are built before the count is checked, on a machine whose cores may be busy)
    assert time.perf_counter() - t0 < 30.0
    assert err.value.source == str(path)
    return err.value


@pytest.mark.parametrize(("key", "value", "problem"), [
    ("warmup_s", 1e9, "must be <= 3600.0 s, got 1000000000.0"),
    ("tick_s", 1e-7, "must be >= 0.005 s, got 1e-07"),
    ("trace_period_s", 1e9, "must be <= 3600.0 s"),
    ("seed", 2**70, "must be <= 9223372036854775807"),
    ("radio.r_max_m", 1e12, "must be <= 10000.0 m"),
    ("radio.fade_db", 1e6, "must be <= 30.0 dB"),
    ("routing.hello_jitter_s", 1e6, "must be <= 60.0 s"),
    ("laser.period_s", 1e6, "must be <= 60.0 s"),
    ("laser.noise_m", 50.0, "must be <= 1.0 m"),
    ("routing.hello_interval_s", 1e6, "must be <= 60.0 s"),
    ("routing.hellos_to_detect", 10**6, "must be <= 100"),
    ("body.diameter_m", 50.0, "must be <= 2.0 m"),
])
def test_every_value_has_a_bound(write_scenario: WriteScenario, corridor_data: dict[str, Any],
                                 key: str, value: Any, problem: str) -> None:
    node = corridor_data
    *path, last = key.split(".")
    for p in path:
        node = node.setdefault(p, {})
    node[last] = value
    err = _refused(write_scenario, corridor_data)
    assert err.key == key and problem in err.problem


def test_ticks_over_the_whole_run_are_bounded(write_scenario: WriteScenario,
                                              corridor_data: dict[str, Any]) -> None:
    corridor_data.update(duration_s=86400.0, tick_s=0.005)
    err = _refused(write_scenario, corridor_data)
    assert err.key == "tick_s" and f"more than {MAX_TICKS}" in err.problem
    corridor_data.update(tick_s=0.1, warmup_s=3600.0)
    assert load_scenario(write_scenario(corridor_data)).scenario.ticks <= MAX_TICKS


def test_robot_count_is_bounded(write_scenario: WriteScenario, corridor_data: dict[str, Any]) -> None:
    corridor_data["robots"] = [{"id": f"r{i}", "start": [2.0 + 0.02 * i, -1.5, 0.0]}
                               for i in range(2001)]
    err = _refused(write_scenario, corridor_data)
    assert err.key == "robots" and "2001 robots, more than 2000" in err.problem


@pytest.mark.parametrize(("text", "key", "problem"), [
    ("seed: 1\nseed: 2\n", "seed", "given twice at line 2"),
    ("x: &a0 [1]\n" + "".join(f"x{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n"
                              for i in range(1, 10)), "x9", "aliases expand"),
    ("seed: 1" + "0" * 5000 + "\n", "seed", "an integer of 5001 digits"),
    ("seed: " + "[" * 3000 + "]" * 3000 + "\n", "<top>", "nested deeper than 64 levels"),
])
def test_hostile_scenario_yaml(tmp_path: Path, text: str, key: str, problem: str) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert time.perf_counter() - t0 < 5.0
    assert err.value.key.startswith(key) and problem in err.value.problem


@pytest.mark.parametrize(("walls", "key", "problem"), [
    ("walls: [[0, 0, 1" + "0" * 5000 + ", 0]]\nname: m\n", "walls[0][2]", "an integer of 5001 digits"),
    ("walls: [[0, 0, 1e400, 0]]\n", "walls[0]", "expected [x1, y1, x2, y2] in m, got [0, 0, inf, 0]"),
    ("walls: [[0, 0, 1, 0]]\nwalls: [[0, 0, 2, 0]]\n", "walls", "given twice"),
    ("walls: [" + ", ".join(["x" * 10_000] * 4) + "]\n", "walls[0]", "expected [x1, y1, x2, y2]"),
])
def test_hostile_map_yaml(write_scenario: WriteScenario, corridor_data: dict[str, Any],
                          tmp_path: Path, walls: str, key: str, problem: str) -> None:
    path = write_scenario(corridor_data)
    (tmp_path / "corridor.yaml").write_text(walls)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.key == key and problem in err.value.problem and len(str(err.value)) < 1000


def _sim(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    ns = argparse.ArgumentParser()
    sim_cli.add_arguments(ns)
    rc = sim_cli.run(ns.parse_args(args))
    return rc, capsys.readouterr().err


@pytest.mark.parametrize(("flag", "value", "problem"), [
    ("--duration", "1e9", "--duration: must be <= 86400.0 s, got 1000000000.0"),
    ("--duration", "inf", "--duration: expected a finite number, got inf"),
    ("--duration", "nan", "--duration: expected a finite number, got nan"),
    ("--duration", "0", "--duration: must be > 0.0 s, got 0.0"),
    ("--duration", "0.01", "--duration: tick_s: longer than duration_s"),
    ("--seed", "-1", "--seed: must be >= 0, got -1"),
    ("--seed", str(2**64), "--seed: must be <= 9223372036854775807"),
])
def test_flags_obey_the_files_bounds_and_are_named(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str, problem: str) -> None:
    scenario = ROOT / "configs" / "scenarios" / "agent_alone.yaml"
    out = tmp_path / "out"
    rc, err = _sim([str(scenario), "--out", str(out), f"{flag}={value}", "--quiet"], capsys)
    assert rc == 2 and f"{scenario}: {problem}" in err and "<top>" not in err
    assert not out.exists()


def test_a_run_above_the_available_memory_is_refused_before_it_starts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal:        2000000 kB\nMemFree:          100000 kB\n"
                       "MemAvailable:      100000 kB\n")
    monkeypatch.setattr(budget, "MEMINFO", meminfo)
    built: list[object] = []
    monkeypatch.setattr(Simulation, "__init__", lambda self, *a, **k: built.append(a))
    scenario = ROOT / "configs" / "scenarios" / "corridor.yaml"
    out = tmp_path / "out"
    rc, err = _sim([str(scenario), "--out", str(out)], capsys)
    assert rc == 2 and not built and not out.exists()
    assert f"{scenario}: <top>: needs about " in err
    assert "MiB (6 nodes, 1500 s, trace every 0.1 s), the machine has 98 MiB available" in err


def test_memory_estimate_grows_with_nodes_cubed_and_trace_length(corridor_data: dict[str, Any],
                                                                 write_scenario: WriteScenario) -> None:
    scn = load_scenario(write_scenario(corridor_data)).scenario
    big = dataclasses.replace(scn, robots=tuple(RobotSpec(f"r{i}", (2.0, -1.5, 0.0)) for i in range(998)))
    assert budget.memory_estimate_bytes(big, 6) > 1000**3 + budget.BASE_BYTES  # (N, N, N) topology
    etx = dataclasses.replace(big, routing=dataclasses.replace(big.routing, metric="etx"))
    assert budget.memory_estimate_bytes(etx, 6) > 9 * 1000**3  # and its (N, N, N) float64 costs
    longer = dataclasses.replace(scn, duration_s=scn.duration_s * 10)
    coarser = dataclasses.replace(scn, trace_period_s=scn.trace_period_s * 10)
    base = budget.memory_estimate_bytes(scn, 6)
    assert budget.memory_estimate_bytes(longer, 6) > base > budget.memory_estimate_bytes(coarser, 6)
    assert budget.memory_problem(big, 6, None) is None  # unknown memory: not refused
    assert budget.available_memory_bytes(Path("/nonexistent/meminfo")) is None


def test_memory_estimate_covers_a_measured_run(tmp_path: Path) -> None:
    """The estimate is above the peak resident memory of a real (short) run."""
    scenario = ROOT / "configs" / "scenarios" / "swarm50.yaml"
    code = ("import resource, sys; from manetd.cli import main; rc = main(sys.argv[1:]); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    p = subprocess.run([sys.executable, "-c", code, "sim", str(scenario), "--out", str(tmp_path / "o"),
                        "--duration", "10", "--no-plots", "--quiet"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    peak = int(p.stdout.strip().splitlines()[-1]) * 1024
    loaded = load_scenario(scenario)
    scn = dataclasses.replace(loaded.scenario, duration_s=10.0)
    est = budget.memory_estimate_bytes(scn, loaded.world_map.walls.shape[0])
    assert peak <= est <= 4 * peak


def test_progress_bar_lines_come_from_the_first_call_and_with_wall_time() -> None:
    now = [0.0]
    out = io.StringIO()
    bar = ProgressBar(out, clock=lambda: now[0], line_every_s=5.0)
    bar(-10.0, 300.0)
    assert out.getvalue() == "sim:   0% (warm-up -10.0 s)\n"
    for t in (1.0, 2.0, 3.0):  # under 10 %, within 5 s of wall time: quiet
        now[0] += 1.0
        bar(t, 300.0)
    assert out.getvalue().count("\n") == 1
    now[0] += 3.0  # 6 s of wall time since the last line
    bar(4.0, 300.0)
    assert out.getvalue().splitlines()[-1] == "sim:   1% (4.0/300 s)"
    bar(30.0, 300.0)  # a new decile: at once
    bar(300.0, 300.0)
    bar(300.0, 300.0)  # done: said once
    assert out.getvalue().splitlines()[-2:] == ["sim:  10% (30.0/300 s)", "sim: 100% (300.0/300 s)"]


def test_runner_reports_progress_from_the_warm_up_on_every_tick() -> None:
    loaded = load_scenario(ROOT / "configs" / "scenarios" / "agent_alone.yaml")
    loaded = dataclasses.replace(loaded, scenario=dataclasses.replace(
        loaded.scenario, duration_s=2.0, warmup_s=1.0))
    calls: list[float] = []
    Simulation(loaded).run(progress=lambda now_s, total_s: calls.append(now_s))
    assert calls[0] == pytest.approx(-1.0)  # before the first warm-up tick
    assert len(calls) == 10 + 20 and calls[-1] == pytest.approx(2.0)


def test_a_large_team_shows_progress_within_seconds(tmp_path: Path) -> None:
    """300 robots: lines on stderr from the start, not after a whole simulated second."""
    (tmp_path / "corridor.yaml").write_text(MAP)
    robots = "".join(f"  - {{id: r{i}, start: [{2.2 + 0.3 * (i // 6):.2f}, "
                     f"{-3.0 + 0.6 * (i % 6):.1f}, 0.0]}}\n" for i in range(300))
    text = (ROOT / "configs" / "scenarios" / "swarm50.yaml").read_text()
    head, rest = text.split("robots:\n", 1)
    tail = "".join(line + "\n" for line in rest.splitlines() if not line.startswith("  - {id: r"))
    path = tmp_path / "s.yaml"
    path.write_text(head.replace("../maps/corridor.yaml", "corridor.yaml") + "robots:\n" + robots + tail)
    proc = subprocess.Popen([sys.executable, "-m", "manetd.cli", "sim", str(path), "--out",
                             str(tmp_path / "o"), "--no-plots"], stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()
        assert proc.stderr is not None
        first = proc.stderr.readline()
        t_first = time.monotonic() - t0
        second = proc.stderr.readline()
        t_second = time.monotonic() - t0
    finally:
        proc.kill()
        proc.wait()
    assert first.startswith("sim: swarm50, 302 nodes") and t_first < 20.0
    assert second.startswith("sim:   0% (warm-up -10.0 s)") and t_second < 40.0
