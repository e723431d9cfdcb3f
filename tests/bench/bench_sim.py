"""The simulator's speed: realtime factor (simulated time / wall time) of the shipped
corridor mission, disk radio (target >= 200) and realistic radio (shadowing, ETX
routing; target >= 100),
of the corridor with every robot localized by the line-feature EKF (``corridor_ekf``:
the laser cast to its full range, each scan extracted, matched and fused; target
>= 100, the demo's bar for running the whole pipeline) and of the 50-robot scenario
(target >= 20), and where a tick's time goes (the loop's own per-stage clock, no
profiler). Besides wall time, each run's CPU time of this process: on a shared
machine wall time also counts the other processes' turns.

Both scenarios run whole, as shipped (the corridor's 1500 s mission, the swarm's
300 s): a scenario's realtime factor is that of its run, and the first seconds alone
are not typical (the swarm starts packed, every robot seeing dozens of bodies). The
simulator's compiled kernels (numba, :mod:`manetd.sim.jit`) are loaded before the clock
starts, as at any start-up. What-if rows show shorter runs with the laser processed
every 0.5 s instead of at the URG's 10 Hz (not the shipped setting): the share of the
laser pipeline (ray casting and ``scan_to_obstacles``) in the figure.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from tables import Table

from manetd.sim.runner import Simulation
from manetd.sim.scenario import LoadedScenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]
WHAT_IF_S = {"corridor": 300.0, "swarm50": 30.0}


def scenario(name: str, duration_s: float | None = None, **changes: Any) -> LoadedScenario:
    """A shipped scenario, whole (``duration_s`` None) or cut short."""
    loaded = load_scenario(ROOT / "configs" / "scenarios" / f"{name}.yaml")
    if duration_s is not None:
        changes["duration_s"] = duration_s
    return dataclasses.replace(loaded, scenario=dataclasses.replace(loaded.scenario, **changes))


def slow_laser(loaded: LoadedScenario) -> LoadedScenario:
    """The scenario with its laser processed every 0.5 s (not a shipped setting)."""
    laser = dataclasses.replace(loaded.scenario.laser, period_s=0.5)
    return dataclasses.replace(loaded, scenario=dataclasses.replace(loaded.scenario, laser=laser))


def stages(title: str, sim: Simulation) -> Table:
    t = Table(title)
    total = sum(sim.stage_s.values())
    steps = sim.tick * len(sim.ids)
    for name, spent in sim.stage_s.items():
        t.add(f"{name}: share of the loop", 100.0 * spent / total, "%", fmt=".1f")
    t.add("per laser scan (ray casting)", 1e6 * sim.stage_s["laser"] / max(1, sim.scans), "us",
          fmt=".0f")
    t.add("per scan: memory + obstacles (manetd.sim.obstacles)",
          1e6 * sim.stage_s["obstacles"] / max(1, sim.scans), "us", fmt=".0f")
    t.add("per Brain.step (manetd.mission)", 1e6 * sim.stage_s["brain"] / max(1, steps), "us",
          fmt=".0f")
    if sim.localizers:
        scans = sum(loc.scans for loc in sim.localizers.values())
        t.add("per EKF scan (localization stage / scans: extraction, matching, update, "
              "and every tick's prediction and error figures)",
              1e6 * sim.stage_s["localization"] / max(1, scans), "us", fmt=".0f")
    return t


def run() -> list[Table]:
    t = Table("sim: realtime factor (simulated time / wall time, same machine, same run)")
    runs = {}
    for name, target, fmt in (("corridor", 200.0, ".0f"), ("corridor_realistic", 100.0, ".0f"),
                              ("corridor_ekf", 100.0, ".0f"), ("swarm50", 20.0, ".1f")):
        sim = Simulation(scenario(name))
        cpu0 = time.process_time()
        m = sim.run()
        cpu_s = time.process_time() - cpu0
        runs[name] = sim
        t.add(f"{name} ({len(sim.ids)} nodes, {m['sim_time_s']:.0f} s simulated in "
              f"{m['wall_time_s']:.1f} s)", m["realtime_factor"], "x", f">= {target:g}",
              m["realtime_factor"] >= target, fmt=fmt)
        t.add(f"  {name} in CPU time ({cpu_s:.1f} s)", m["sim_time_s"] / cpu_s, "x", fmt=fmt)
    for name, fmt in (("corridor", ".0f"), ("swarm50", ".1f")):
        m = Simulation(slow_laser(scenario(name, WHAT_IF_S[name]))).run()
        t.add(f"what-if: {name}, first {WHAT_IF_S[name]:.0f} s, laser every 0.5 s",
              m["realtime_factor"], "x", fmt=fmt)
    return [t, *(stages(f"sim: {name} loop, per stage", sim) for name, sim in runs.items())]
