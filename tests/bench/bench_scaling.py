"""How the simulator's cost grows: wall time per simulated second against the number
of robots (5, 10, 20, 50, 100) and against the laser's scan rate, with the fitted
exponent (least squares of log cost on log n) of the whole loop and of each stage.

Two layouts, both on a straight 4 m wide corridor as long as the team needs, disk
radio of 25 m, the agent walking out along it:

- ``packed``: swarm50's layout (rows of 5 robots 0.8 m apart near the base): every
  robot hears every other, so a tick has about n^2 beacon receptions whatever the
  simulator does; this is the worst case.
- ``spread``: one robot every 4 m along the corridor: each hears about a dozen
  others however many there are (constant density), the case in which the radio and
  routing model must grow no faster than n log n.

Each row is measured over ``SIM_S`` simulated seconds after the routing warm-up
(same machine, same run); ratios are against the smallest team of the same layout.
``BENCH_SCALING_S`` sets the simulated seconds (default 10).
"""

from __future__ import annotations

import cProfile
import dataclasses
import math
import os
import pstats
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tables import Table

from manetd.sim.babel_routing import routing_model
from manetd.sim.build import make_radio
from manetd.sim.runner import Simulation
from manetd.sim.scenario import AgentSpec, LoadedScenario, RobotSpec, load_scenario
from manetd.worldmap import WorldMap

ROOT = Path(__file__).resolve().parents[2]
COUNTS = (5, 10, 20, 50, 100)
SCAN_PERIODS_S = (1.0, 0.5, 0.2, 0.1, 0.05)
SIM_S = float(os.environ.get("BENCH_SCALING_S", "10"))
SPREAD_M = 4.0
"""Robot spacing (m) along the corridor in the ``spread`` layout."""


def corridor_map(length_m: float) -> WorldMap:
    """A straight corridor from x = -1 to ``length_m``, y in [-3.5, 0.5] (the shipped
    corridor's first leg, as long as asked)."""
    walls = np.array([[-1.0, -3.5, -1.0, 0.5], [-1.0, 0.5, length_m, 0.5],
                      [-1.0, -3.5, length_m, -3.5], [length_m, -3.5, length_m, 0.5]])
    return WorldMap(f"straight{length_m:.0f}", walls)


def team(n: int, layout: str, scan_period_s: float = 0.1) -> LoadedScenario:
    """swarm50's scenario (disk radio, its routing timers, the base at (1.3, -1.5))
    with ``n`` robots in ``layout`` and the agent past the last of them."""
    loaded = load_scenario(ROOT / "configs" / "scenarios" / "swarm50.yaml")
    if layout == "packed":
        robots = [(2.2 + 0.8 * (k // 5), -3.0 + 0.75 * (k % 5)) for k in range(n)]
    else:
        robots = [(2.2 + SPREAD_M * k, -1.5 + (0.8 if k % 2 else -0.8)) for k in range(n)]
    last_x = max(x for x, _ in robots)
    length = last_x + 60.0
    scn = loaded.scenario
    agent = AgentSpec(start=(last_x + 1.6, -1.5, 0.0), waypoints=((length - 5.0, -1.5),))
    scn = dataclasses.replace(
        scn, duration_s=SIM_S, robots=tuple(RobotSpec(f"r{k + 1}", (x, y, 0.0))
                                            for k, (x, y) in enumerate(robots)),
        agent=dataclasses.replace(scn.agent, start=agent.start, waypoints=agent.waypoints),
        laser=dataclasses.replace(scn.laser, period_s=scan_period_s))
    return dataclasses.replace(loaded, scenario=scn, world_map=corridor_map(length))


PARTS = ("radio", "routing", "brain")
"""The parts timed in CPU time (thread time) on their own: the radio model, the routing
model, every ``Brain.step``; the rest of the loop is the remainder."""
DOMINANT = {"brain": "every Brain.step: its beacon receive path, n x neighbours in range",
            "routing": "the routing model: hellos and TC floods",
            "radio": "the radio model's N x N matrix",
            "rest": "laser, obstacles, traffic and physics, per node"}
"""What each part's cost is made of, for the row that names the dominant term."""
LARGE = (100, 200, 400)
"""Team sizes (spread layout) at which the radio and routing models are timed alone."""


@dataclass(frozen=True)
class Cost:
    """One run's cost per simulated second of the mission loop (s)."""

    wall_s: float
    cpu_s: float
    """This process's CPU time: what the fits use, as other work on the machine
    inflates wall time unevenly from row to row."""
    parts: dict[str, float]
    """CPU time of each of :data:`PARTS`, and ``rest``."""
    stages: dict[str, float]
    """Wall time per stage (:attr:`Simulation.stage_s`)."""
    receptions: float
    """Beacon and other broadcast receptions a tick."""
    tc_receptions: float
    """TC messages taken in by the routing model per simulated second."""


def _timed(fn: Callable[..., Any], acc: dict[str, float], name: str) -> Callable[..., Any]:
    clock = time.thread_time

    def call(*args: Any) -> Any:
        c = clock()
        out = fn(*args)
        acc[name] += clock() - c
        return out
    return call


class _TimedRadio:
    def __init__(self, radio: Any, acc: dict[str, float]) -> None:
        self.quality = _timed(radio.quality, acc, "radio")


class _TimedController:
    def __init__(self, ctl: Any, acc: dict[str, float]) -> None:
        self._ctl = ctl
        self.step = _timed(ctl.step, acc, "brain")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ctl, name)


def measure(loaded: LoadedScenario, duration_s: float = SIM_S) -> Cost:
    sim = Simulation(loaded)
    sim.warm_up()
    acc = dict.fromkeys(PARTS, 0.0)
    sim.radio = _TimedRadio(sim.radio, acc)  # type: ignore[assignment]
    sim.routing.step = _timed(sim.routing.step, acc, "routing")  # type: ignore[method-assign]
    sim.controllers = [_TimedController(c, acc) for c in sim.controllers]
    ticks = round(duration_s / loaded.scenario.tick_s)
    tc0 = sim.routing.tc_receptions
    t0, c0 = time.perf_counter(), time.process_time()
    while sim.tick < ticks:
        sim.step()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim_s = sim.tick * loaded.scenario.tick_s
    parts = {k: v / sim_s for k, v in acc.items()}
    parts["rest"] = cpu / sim_s - sum(parts.values())
    return Cost(wall / sim_s, cpu / sim_s, parts, {k: v / sim_s for k, v in sim.stage_s.items()},
                sim.bus.counters.broadcast_receptions / max(1, sim.tick),
                (sim.routing.tc_receptions - tc0) / sim_s)


def exponent(xs: list[float], ys: list[float]) -> float:
    """Slope of log y on log x (least squares): cost ~ x^slope."""
    lx = np.log(np.asarray(xs))
    ly = np.log(np.maximum(np.asarray(ys), 1e-9))
    return float(np.polyfit(lx, ly, 1)[0])


def by_robots(layout: str) -> list[Table]:
    t = Table(f"sim scaling, {layout} layout: cost per simulated second against robots "
              f"({SIM_S:g} s simulated per row; CPU time, wall in brackets; ratio to "
              f"{COUNTS[0]} robots)")
    costs = [measure(team(n, layout)) for n in COUNTS]
    for n, c in zip(COUNTS, costs, strict=True):
        top = max(c.stages, key=lambda k: c.stages[k])
        t.add(f"{n} robots: CPU per simulated s (wall {1e3 * c.wall_s:.0f} ms, realtime "
              f"{1 / c.wall_s:.1f} x; {c.receptions:.0f} receptions a tick; largest stage {top} "
              f"{100 * c.stages[top] / sum(c.stages.values()):.0f} %)", 1e3 * c.cpu_s, "ms", fmt=".1f")
        t.add(f"{n} robots: ratio to {COUNTS[0]} robots", c.cpu_s / costs[0].cpu_s, "x", fmt=".1f")
    ns = [float(n) for n in COUNTS]
    t.add("fitted exponent, whole loop (cost ~ n^k)", exponent(ns, [c.cpu_s for c in costs]), fmt=".2f")
    per_rx = [c.parts["brain"] / (10.0 * c.receptions) for c in costs]  # 10 ticks a second
    per_tc = [c.parts["routing"] / max(1.0, c.tc_receptions) for c in costs]
    t.add("fitted exponent, beacon receptions a tick", exponent(ns, [c.receptions for c in costs]),
          fmt=".2f")
    t.add(f"Brain.step time per beacon reception at {COUNTS[0]} / {COUNTS[-1]} robots: "
          f"{1e6 * per_rx[0]:.1f} / {1e6 * per_rx[-1]:.1f} us; exponent", exponent(ns, per_rx), fmt=".2f")
    t.add("fitted exponent, TC receptions a second (every TC reaches every node)",
          exponent(ns, [max(1.0, c.tc_receptions) for c in costs]), fmt=".2f")
    t.add(f"routing model time per TC reception at {COUNTS[0]} / {COUNTS[-1]} robots: "
          f"{1e6 * per_tc[0]:.0f} / {1e6 * per_tc[-1]:.0f} us; exponent", exponent(ns, per_tc), fmt=".2f")
    s = Table(f"sim scaling, {layout} layout: CPU time of each part, fitted exponent, and where "
              f"the wall time goes at {COUNTS[-1]} robots")
    nlogn = exponent(ns, [n * math.log(n) for n in ns])  # n log n's own slope over COUNTS
    for name in (*PARTS, "rest"):
        ys = [c.parts[name] for c in costs]
        target, met = (f"<= {nlogn:.2f} (n log n)", exponent(ns, ys) <= nlogn) if (
            name in ("radio", "routing") and layout == "spread") else ("", None)
        s.add(f"{name}: exponent; {1e3 * ys[0]:.2f} / {1e3 * ys[-1]:.1f} ms CPU per simulated s at "
              f"{COUNTS[0]} / {COUNTS[-1]} robots ({100 * ys[-1] / costs[-1].cpu_s:.0f} %)",
              exponent(ns, ys), "", target, met, fmt=".2f")
    top = max((*PARTS, "rest"), key=lambda k: costs[-1].parts[k])
    s.add(f"dominant term at {COUNTS[-1]} robots: {top} ({DOMINANT[top]})",
          100 * costs[-1].parts[top] / costs[-1].cpu_s, "%", fmt=".0f")
    last = costs[-1].stages
    for name in sorted(last, key=lambda k: -last[k])[:4]:
        s.add(f"stage {name}: share of the loop's wall time at {COUNTS[-1]} robots",
              100 * last[name] / sum(last.values()), "%", fmt=".0f")
    return [t, s]


def by_scan_rate(n: int = 20) -> Table:
    t = Table(f"sim scaling: cost per simulated second against the scan rate ({n} robots, spread "
              f"layout; CPU time; ratio to {1 / SCAN_PERIODS_S[0]:g} Hz)")
    rates = [1.0 / p for p in SCAN_PERIODS_S]
    costs = [measure(team(n, "spread", p)) for p in SCAN_PERIODS_S]
    for rate, c in zip(rates, costs, strict=True):
        laser = c.stages["laser"] + c.stages["obstacles"]
        t.add(f"{rate:g} Hz: CPU per simulated s (laser + obstacles {1e3 * laser:.1f} ms wall)",
              1e3 * c.cpu_s, "ms", fmt=".1f")
        t.add(f"{rate:g} Hz: ratio", c.cpu_s / costs[0].cpu_s, "x", fmt=".2f")
    cpu = [c.cpu_s for c in costs]
    slope = float(np.polyfit(np.asarray(rates), np.asarray(cpu), 1)[0])
    t.add("fitted exponent (cost ~ rate^k)", exponent(rates, cpu), fmt=".2f")
    t.add("fitted exponent of laser + obstacles alone",
          exponent(rates, [c.stages["laser"] + c.stages["obstacles"] for c in costs]), fmt=".2f")
    t.add("cost of one scan (linear fit: CPU per simulated s per Hz per robot)", 1e6 * slope / n, "us",
          fmt=".0f")
    return t


def radio_routing_alone(duration_s: float = 2.0) -> Table:
    """The radio and routing models alone (no Brains, nodes still) at :data:`LARGE`
    spread teams: how their cost grows past the teams above, and the function that
    spends most of it at the largest."""
    t = Table(f"sim scaling: the radio and routing models alone, spread layout, {LARGE[0]}-{LARGE[-1]} "
              f"robots ({duration_s:g} s simulated after the warm-up; CPU time per simulated s)")
    costs: list[tuple[float, float, float]] = []
    prof = cProfile.Profile()
    for n in LARGE:
        loaded = team(n, "spread")
        scn = loaded.scenario
        xy = np.array([s.start[:2] for s in scn.robots], dtype=np.float64)
        radio = make_radio(scn.radio, loaded.world_map.walls, np.random.default_rng(1))
        routing = routing_model(tuple(r.id for r in scn.robots), scn.routing, np.random.default_rng(1),
                                start_s=-scn.warmup_s)
        ticks = round(scn.warmup_s / scn.tick_s)
        for k in range(ticks):  # warm-up: links and TCs in place
            routing.step(-scn.warmup_s + k * scn.tick_s, radio.quality(xy))
        r_cpu = 0.0
        tc0 = routing.tc_receptions
        c0 = time.process_time()
        if n == LARGE[-1]:
            prof.enable()
        for k in range(round(duration_s / scn.tick_s)):
            c = time.process_time()
            q = radio.quality(xy)
            r_cpu += time.process_time() - c
            routing.step(k * scn.tick_s, q)
        prof.disable()
        costs.append((r_cpu / duration_s, (time.process_time() - c0 - r_cpu) / duration_s,
                      (routing.tc_receptions - tc0) / duration_s))
        t.add(f"{n} robots: radio / routing (TC receptions a second: {costs[-1][2]:.0f}; routing per "
              f"TC reception {1e6 * costs[-1][1] / max(1.0, costs[-1][2]):.1f} us)",
              f"{1e3 * costs[-1][0]:.2f} / {1e3 * costs[-1][1]:.1f}", "ms")
    ns = [float(n) for n in LARGE]
    nlogn = exponent(ns, [n * math.log(n) for n in ns])
    t.add(f"radio: fitted exponent over {LARGE[0]}-{LARGE[-1]} (n log n: {nlogn:.2f})",
          exponent(ns, [c[0] for c in costs]), fmt=".2f")
    t.add(f"routing: fitted exponent over {LARGE[0]}-{LARGE[-1]} (n log n: {nlogn:.2f})",
          exponent(ns, [c[1] for c in costs]), fmt=".2f")
    t.add("TC receptions a second: fitted exponent (every TC reaches every node: n^2 the protocol's own)",
          exponent(ns, [max(1.0, c[2]) for c in costs]), fmt=".2f")
    t.add("routing per TC reception: fitted exponent (each rebroadcast draws a frame for all n nodes)",
          exponent(ns, [c[1] / max(1.0, c[2]) for c in costs]), fmt=".2f")
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    total = sum(v[2] for v in stats.values())
    (path, line, name), v = max(stats.items(), key=lambda kv: kv[1][2])
    t.add(f"largest own time at {LARGE[-1]} robots: {name} ({Path(path).name}:{line})",
          100.0 * v[2] / total, "%", fmt=".0f")
    return t


def profile(n: int = COUNTS[-1], layout: str = "packed", duration_s: float = 2.0, top: int = 6) -> Table:
    """Where the time goes at ``n`` robots by function (cProfile, own time): the
    dominant term named by the code that spends it."""
    sim = Simulation(team(n, layout))
    sim.warm_up()
    settle = round(1.0 / sim.scenario.tick_s)  # the first second: every link is new
    while sim.tick < settle:
        sim.step()
    prof = cProfile.Profile()
    ticks = settle + round(duration_s / sim.scenario.tick_s)
    prof.enable()
    while sim.tick < ticks:
        sim.step()
    prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    total = sum(v[2] for v in stats.values())
    t = Table(f"sim scaling: profile at {n} robots ({layout}, {duration_s:g} s simulated after the "
              f"first), functions by own time (share of the profiled loop)")
    for (path, line, name), v in sorted(stats.items(), key=lambda kv: -kv[1][2])[:top]:
        where = f"{Path(path).parent.name}/{Path(path).name}:{line}" if line else path
        t.add(f"{name} ({where}), {v[1]} calls", 100.0 * v[2] / total, "%", fmt=".0f")
    return t


def run() -> list[Table]:
    measure(team(COUNTS[0], "packed"), 1.0)  # the compiled kernels load before any clock
    return [*by_robots("spread"), *by_robots("packed"), by_scan_rate(), profile(), radio_routing_alone()]
