"""The simulator's speed: realtime factor (simulated time / wall time) of the shipped
corridor mission (target >= 100) and of the 50-robot scenario (target >= 10), and
where a tick's time goes (cProfile of a short corridor run: each part's share of
the loop, and its cost per call).

The corridor run covers its first ``CORRIDOR_S`` simulated seconds and the swarm its
first ``SWARM_S``: long enough for the chain to form and the agent to walk, short
enough for ``make bench``.
"""

from __future__ import annotations

import cProfile
import dataclasses
import pstats
from pathlib import Path

from tables import Table

from manetd.sim.runner import Simulation
from manetd.sim.scenario import LoadedScenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]
CORRIDOR_S = 300.0
SWARM_S = 60.0
PROFILE_S = 60.0

PARTS = [  # (label, file suffix, function)
    ("Brain.step (mission core)", "manetd/mission/brain.py", "step"),
    ("scan_to_obstacles (hw)", "manetd/hw/obstacles.py", "scan_to_obstacles"),
    ("World.scan (sim laser)", "manetd/sim/world.py", "scan"),
    ("LinkStateRouting.step", "manetd/sim/routing.py", "step"),
    ("radio quality matrix", "manetd/sim/radio.py", "quality"),
    ("MessageBus.send", "manetd/sim/traffic.py", "send"),
    ("World.step (physics)", "manetd/sim/world.py", "step"),
    ("metrics + trace", "manetd/sim/runner.py", "_measure"),
]


def scenario(name: str, duration_s: float) -> LoadedScenario:
    loaded = load_scenario(ROOT / "configs" / "scenarios" / f"{name}.yaml")
    return dataclasses.replace(loaded, scenario=dataclasses.replace(loaded.scenario,
                                                                    duration_s=duration_s))


def realtime(name: str, duration_s: float) -> tuple[float, float, int]:
    sim = Simulation(scenario(name, duration_s))
    m = sim.run()
    return float(m["realtime_factor"]), float(m["wall_time_s"]), len(sim.ids)


def breakdown() -> Table:
    sim = Simulation(scenario("corridor", PROFILE_S))
    prof = cProfile.Profile()
    prof.enable()
    sim.run()
    prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    total = max(v[3] for k, v in stats.items() if k[0].endswith("manetd/sim/runner.py")
                and k[2] == "run")
    t = Table(f"sim: where the corridor loop's time goes (cProfile, first {PROFILE_S:.0f} s; "
              "profiling inflates small calls)")
    for label, suffix, fn in PARTS:
        hit = [v for k, v in stats.items() if k[0].endswith(suffix) and k[2] == fn]
        if not hit:
            continue
        calls, cum = hit[0][1], hit[0][3]
        t.add(f"{label}: share", 100.0 * cum / total, "%", fmt=".1f")
        t.add(f"{label}: per call", 1e6 * cum / calls, "us", fmt=".0f")
    return t


def run() -> list[Table]:
    t = Table("sim: realtime factor (simulated time / wall time, same machine, same run)")
    rtf, wall, n = realtime("corridor", CORRIDOR_S)
    t.add(f"corridor ({n} nodes, {CORRIDOR_S:.0f} s simulated in {wall:.1f} s)", rtf, "x",
          ">= 100", rtf >= 100.0, fmt=".0f")
    rtf, wall, n = realtime("swarm50", SWARM_S)
    t.add(f"swarm50 ({n} nodes, {SWARM_S:.0f} s simulated in {wall:.1f} s)", rtf, "x",
          ">= 10", rtf >= 10.0, fmt=".1f")
    return [t, breakdown()]
