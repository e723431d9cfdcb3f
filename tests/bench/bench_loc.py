"""Localization: one scan's EKF step (line extraction, matching and update) on the
robot path (manetd/loc, numpy and plain Python, no compiler) against its targets:
<= 0.3 ms median a scan, and >= 5x faster than today's implementation
(``loc_reference.py``, frozen) timed in the same run on the same scans, calls
interleaved so both see the same load. The scan's own ray casting (what the
simulator spends to make it), the simulator's compiled extraction and its whole
step (compiled extraction and matching, ``manetd/sim/*_kernel.py``) are shown
beside it.

Scans: the URG's 682 steps in the door-recessed L corridor of the localization
tests (82 walls; range noise max(1 cm, 1 %), 1 % invalid returns), 40 noisy scans
at each of 5 poses, cycled so no call sees the same data twice in a row.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np
from tables import Table, median_time_s

from manetd.geometry import Pose, raycast
from manetd.loc.ekf import LineEkf
from manetd.loc.lines import LineExtractor
from manetd.loc.params import LocParams
from manetd.sim.lines_kernel import line_extractor
from manetd.sim.matching_kernel import line_matcher
from manetd.yamlconf import build

REPEAT = 2000
WARMUP = 200
TARGET_MS = 0.3
TARGET_RATIO = 5.0
HERE = Path(__file__).resolve().parent


def _load(path: Path, name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def paired_median_s(fns: list[Callable[[], object]], repeat: int,
                    warmup: int) -> list[float]:
    """Median wall time (s) of one call of each of ``fns``, called in turn
    ``repeat`` times (after ``warmup`` rounds), so a change of load on a shared
    machine hits them alike."""
    clock = time.perf_counter
    samples: list[list[float]] = [[] for _ in fns]
    for i in range(warmup + repeat):
        for fn, out in zip(fns, samples, strict=True):
            t0 = clock()
            fn()
            if i >= warmup:
                out.append(clock() - t0)
    return [statistics.median(s) for s in samples]


def run() -> list[Table]:
    sim = _load(HERE.parent / "loc" / "simrun.py", "loc_simrun_bench")
    ref = _load(HERE / "loc_reference.py", "loc_reference_bench")
    world = sim.corridor_map()
    angles = sim.URG_ANGLES
    # every update fuses its scan: the filters stand still here, and at rest a
    # converged filter would skip the correction (LocParams.still)
    params = build(LocParams, {"still": {"sigma_xy_m": 0.0, "sigma_theta_rad": 0.0}},
                   "bench_loc", "loc")
    rng = np.random.default_rng(0)
    poses = [Pose(4.2, 1.1, 0.1), Pose(10.3, 0.8, -0.2), Pose(19.0, 1.2, 0.05),
             Pose(28.9, 4.0, 1.5), Pose(29.1, 14.0, 1.7)]
    work = [(LineEkf(world, p, params), ref.ReferenceEkf(world, p, params),
             sim.scan(world, p, rng, params)) for p in poses for _ in range(40)]
    cycle = itertools.cycle(work)
    current = work[0]

    def update() -> object:
        nonlocal current
        current = next(cycle)
        return current[0].update(current[2], angles)

    def update_reference() -> object:
        return current[1].update(current[2], angles)  # the same scan

    extractor = LineExtractor(params.laser, params.lines)
    kernel = line_extractor(params.laser, params.lines)
    matcher = line_matcher()
    sim_work = [LineEkf(world, p, params, extractor=kernel, matcher=matcher)
                for p in poses for _ in range(40)] if kernel and matcher else []
    sim_cycle = itertools.cycle(zip(sim_work, [r for _, _, r in work], strict=False))

    def update_simulator() -> object:
        ekf, ranges = next(sim_cycle)
        return ekf.update(ranges, angles)

    def extract() -> object:
        return extractor(current[2], angles)

    def extract_reference() -> object:
        return ref.extract_lines(current[2], angles, params.laser, params.lines)

    def extract_compiled() -> object:
        assert kernel is not None
        return kernel(current[2], angles)

    pose_cycle = itertools.cycle(poses)

    def cast() -> object:
        p = next(pose_cycle)
        return raycast(p.x_m, p.y_m, angles + p.theta_rad, world.walls, params.laser.max_range_m)

    one = work[0][0]

    def predict() -> None:
        one.predict(0.004, 0.0041, 0.0885)

    t_update, t_ref = paired_median_s([update, update_reference], REPEAT, WARMUP)
    steps = [update, extract, extract_reference] + ([extract_compiled] if kernel else [])
    t_ext = paired_median_s(steps, REPEAT, WARMUP)[1:]
    t_kernel = t_ext[2] if kernel else math.nan
    t_sim = median_time_s(update_simulator, REPEAT, WARMUP) if sim_work else math.nan
    t_cast = median_time_s(cast, REPEAT, WARMUP)
    t_predict = median_time_s(predict, REPEAT, WARMUP)
    reports = [(f.last_report, r.last_report) for f, r, _ in work]
    assert all(a and b and a.fused and b.fused for a, b in reports)
    # the same step: the same matches (tests/loc/test_reference_step.py checks more)
    assert all(a.walls == b.walls for a, b in reports if a and b)
    matched = [a.matched for a, _ in reports if a]
    lines = [a.lines for a, _ in reports if a]

    t = Table("loc: EKF step per scan, robot path (682 steps, 82-wall map)")
    t.add("extraction + matching + update, median", t_update * 1e3, "ms",
          f"<= {TARGET_MS:g} ms", t_update * 1e3 <= TARGET_MS)
    t.add("reference: today's implementation (loc_reference.py), median", t_ref * 1e3, "ms")
    t.add("reference / robot path", t_ref / t_update, "x", f">= {TARGET_RATIO:g}",
          t_ref / t_update >= TARGET_RATIO, fmt=".2f")
    t.add("  of which line extraction", t_ext[0] * 1e3, "ms")
    t.add("  reference's line extraction", t_ext[1] * 1e3, "ms")
    t.add("  the simulator's compiled extraction (sim/lines_kernel.py)", t_kernel * 1e3, "ms")
    t.add("  numpy extraction / compiled", t_ext[0] / t_kernel, "x")
    t.add("the simulator's step (compiled extraction and matching, sim/*_kernel.py)",
          t_sim * 1e3, "ms")
    t.add("ray casting the scan (the simulator's cost to make it)", t_cast * 1e3, "ms")
    t.add("odometry prediction, median", t_predict * 1e6, "us")
    t.add("lines per scan (mean)", float(np.mean(lines)), "")
    t.add("matched per scan (mean)", float(np.mean(matched)), "")
    t.add("budget used at 10 Hz", 100.0 * t_update / 0.1, "%", fmt=".2f")
    assert math.isfinite(t_update)
    return [t]
