"""The simulator's speed: realtime factor (simulated time / wall time) of the shipped
corridor mission (target >= 100) and of the 50-robot scenario (target >= 10), and
where a tick's time goes (the loop's own per-stage clock, no profiler).

The corridor run covers its first ``CORRIDOR_S`` simulated seconds and the swarm its
first ``SWARM_S``: long enough for the chain to form and the agent to walk, short
enough for ``make bench``. What-if rows show each scenario with the laser processed
every 0.5 s instead of at the URG's 10 Hz (not the shipped setting): the share of
the laser pipeline (ray casting and ``scan_to_obstacles``) in the figure.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from tables import Table

from manetd.sim.runner import Simulation
from manetd.sim.scenario import LoadedScenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]
CORRIDOR_S = 300.0
SWARM_S = 30.0
WHAT_IF_S = 120.0


def scenario(name: str, duration_s: float, **changes: Any) -> LoadedScenario:
    loaded = load_scenario(ROOT / "configs" / "scenarios" / f"{name}.yaml")
    scn = dataclasses.replace(loaded.scenario, duration_s=duration_s, **changes)
    return dataclasses.replace(loaded, scenario=scn)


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
    t.add("per scan_to_obstacles (manetd.hw)", 1e6 * sim.stage_s["obstacles"] / max(1, sim.scans),
          "us", fmt=".0f")
    t.add("per Brain.step (manetd.mission)", 1e6 * sim.stage_s["brain"] / max(1, steps), "us",
          fmt=".0f")
    return t


def run() -> list[Table]:
    t = Table("sim: realtime factor (simulated time / wall time, same machine, same run)")
    corridor = Simulation(scenario("corridor", CORRIDOR_S))
    m = corridor.run()
    t.add(f"corridor ({len(corridor.ids)} nodes, {CORRIDOR_S:.0f} s simulated in "
          f"{m['wall_time_s']:.1f} s)", m["realtime_factor"], "x", ">= 100",
          m["realtime_factor"] >= 100.0, fmt=".0f")
    swarm = Simulation(scenario("swarm50", SWARM_S))
    m = swarm.run()
    t.add(f"swarm50 ({len(swarm.ids)} nodes, {SWARM_S:.0f} s simulated in {m['wall_time_s']:.1f} s)",
          m["realtime_factor"], "x", ">= 10", m["realtime_factor"] >= 10.0, fmt=".1f")
    for name, duration_s, fmt in (("corridor", WHAT_IF_S, ".0f"), ("swarm50", SWARM_S, ".1f")):
        m = Simulation(slow_laser(scenario(name, duration_s))).run()
        t.add(f"what-if: {name}, laser every 0.5 s", m["realtime_factor"], "x", fmt=fmt)
    return [t, stages(f"sim: corridor loop, per stage (first {CORRIDOR_S:.0f} s)", corridor),
            stages(f"sim: swarm50 loop, per stage (first {SWARM_S:.0f} s)", swarm)]
