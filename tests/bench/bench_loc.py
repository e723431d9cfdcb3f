"""Localization: one scan's line extraction + EKF update (the EKF step) against its
0.3 ms target, with the scan's own ray casting (what the simulator spends to make it)
as the reference measured in the same run.

Scans: the URG's 682 steps in the door-recessed L corridor of the localization
tests (82 walls; range noise max(1 cm, 1 %), 1 % invalid returns), 40 noisy scans
at each of 5 poses, cycled so no call sees the same data twice in a row.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
from tables import Table, median_time_s

from manetd.geometry import Pose, raycast
from manetd.loc.ekf import LineEkf
from manetd.loc.lines import extract_lines
from manetd.loc.params import LocParams
from manetd.sim.lines_kernel import line_extractor
from manetd.yamlconf import build

REPEAT = 2000
WARMUP = 200
TARGET_MS = 0.3


def _simrun() -> ModuleType:
    """The localization tests' simulation helpers (tests/loc/simrun.py), by path."""
    path = Path(__file__).resolve().parent.parent / "loc" / "simrun.py"
    spec = importlib.util.spec_from_file_location("loc_simrun_bench", path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def run() -> list[Table]:
    sim = _simrun()
    world = sim.corridor_map()
    angles = sim.URG_ANGLES
    # every update fuses its scan: the filters stand still here, and at rest a
    # converged filter would skip the correction (LocParams.still)
    params = build(LocParams, {"still": {"sigma_xy_m": 0.0, "sigma_theta_rad": 0.0}},
                   "bench_loc", "loc")
    rng = np.random.default_rng(0)
    poses = [Pose(4.2, 1.1, 0.1), Pose(10.3, 0.8, -0.2), Pose(19.0, 1.2, 0.05),
             Pose(28.9, 4.0, 1.5), Pose(29.1, 14.0, 1.7)]
    work = [(LineEkf(world, p, params), sim.scan(world, p, rng, params))
            for p in poses for _ in range(40)]
    filters = {id(f): f for f, _ in work}
    cycle = itertools.cycle(work)

    def update() -> object:
        ekf, ranges = next(cycle)
        return ekf.update(ranges, angles)

    def extract() -> object:
        _, ranges = next(cycle)
        return extract_lines(ranges, angles, params.laser, params.lines)

    kernel = line_extractor(params.laser, params.lines)

    def extract_compiled() -> object:
        _, ranges = next(cycle)
        assert kernel is not None
        return kernel(ranges, angles)

    pose_cycle = itertools.cycle(poses)

    def cast() -> object:
        p = next(pose_cycle)
        return raycast(p.x_m, p.y_m, angles + p.theta_rad, world.walls, params.laser.max_range_m)

    one = work[0][0]

    def predict() -> None:
        one.predict(0.004, 0.0041, 0.0885)

    t_update = median_time_s(update, REPEAT, WARMUP)
    t_extract = median_time_s(extract, REPEAT, WARMUP)
    t_kernel = median_time_s(extract_compiled, REPEAT, WARMUP) if kernel else math.nan
    t_cast = median_time_s(cast, REPEAT, WARMUP)
    t_predict = median_time_s(predict, REPEAT, WARMUP)
    assert all(f.last_report.fused for f in filters.values() if f.last_report)
    matched = [f.last_report.matched for f in filters.values() if f.last_report]
    lines = [f.last_report.lines for f in filters.values() if f.last_report]

    t = Table("loc: line extraction + EKF update per scan (682 steps, 82-wall map)")
    t.add("extraction + update, median", t_update * 1e3, "ms", f"<= {TARGET_MS:g} ms",
          t_update * 1e3 <= TARGET_MS)
    t.add("  of which line extraction", t_extract * 1e3, "ms")
    t.add("  the simulator's compiled extraction (sim/lines_kernel.py)", t_kernel * 1e3, "ms")
    t.add("  numpy extraction / compiled", t_extract / t_kernel, "x")
    t.add("reference: ray casting the scan", t_cast * 1e3, "ms")
    t.add("extraction + update / ray casting", t_update / t_cast, "x")
    t.add("odometry prediction, median", t_predict * 1e6, "us")
    t.add("lines per scan (mean)", float(np.mean(lines)), "")
    t.add("matched per scan (mean)", float(np.mean(matched)), "")
    t.add("budget used at 10 Hz", 100.0 * t_update / 0.1, "%", fmt=".2f")
    assert math.isfinite(t_update)
    return [t]
