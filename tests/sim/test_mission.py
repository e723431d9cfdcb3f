"""Whole missions with the real Brain: reach with and without relays, determinism."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from manetd.sim.runner import Simulation
from manetd.sim.scenario import LoadedScenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


def shortened(loaded: LoadedScenario, duration_s: float, **changes: Any) -> LoadedScenario:
    scn = dataclasses.replace(loaded.scenario, duration_s=duration_s, **changes)
    return dataclasses.replace(loaded, scenario=scn)


def first_route_loss_distance(sim: Simulation) -> float | None:
    tr = sim.trace.arrays()
    ai, bi = sim.agent_i, sim.base_i
    lost = np.flatnonzero(tr["hop_to_base"][:, ai] < 0)
    if lost.size == 0:
        return None
    p = tr["pose"][lost[0]]
    return float(np.hypot(p[ai, 0] - p[bi, 0], p[ai, 1] - p[bi, 1]))


def test_the_agent_alone_loses_the_base_near_r_max() -> None:
    loaded = load_scenario(SCENARIOS / "agent_alone.yaml")
    r_max = loaded.scenario.radio.r_max_m
    sim = Simulation(shortened(loaded, 150.0))
    m = sim.run()
    d_lost = first_route_loss_distance(sim)
    assert d_lost is not None, "the agent never lost its route to the base"
    # the route outlives the link by at most the hold time: a few decimetres at 0.2 m/s
    assert r_max <= d_lost <= r_max + 0.2 * loaded.scenario.routing.neighbour_hold_s + 0.1
    assert m["max_agent_distance_m"] < r_max + 2.0
    assert m["packets_lost"] > 0 and m["connected_fraction"] < 1.0


def test_relays_carry_the_agent_beyond_r_max() -> None:
    """The same walk with two support robots: the relays are what make the reach."""
    loaded = load_scenario(SCENARIOS / "corridor.yaml")
    scn = loaded.scenario
    robots = scn.robots[:2]
    agent = dataclasses.replace(scn.agent, waypoints=((45.0, -1.5),))
    sim = Simulation(shortened(loaded, 200.0, robots=robots, agent=agent))
    m = sim.run()
    r_max = scn.radio.r_max_m
    assert m["max_agent_distance_m"] > r_max + 10.0
    assert first_route_loss_distance(sim) is None
    assert m["loss_ratio"] < 0.02
    assert m["collisions"] == 0


def test_runs_are_deterministic_for_a_seed() -> None:
    loaded = shortened(load_scenario(SCENARIOS / "corridor_walls.yaml"), 15.0)
    a, b, c = Simulation(loaded, seed=7), Simulation(loaded, seed=7), Simulation(loaded, seed=8)
    ma, mb, mc = a.run(), b.run(), c.run()
    for m in (ma, mb, mc):
        for k in ("wall_time_s", "realtime_factor"):
            m.pop(k)
    assert ma == mb
    ta, tb, tc = a.trace.arrays(), b.trace.arrays(), c.trace.arrays()
    assert all(np.array_equal(ta[k], tb[k]) for k in ta)
    assert not np.array_equal(ta["pose"], tc["pose"])  # laser noise and jitter differ


def test_baseline_support_robots_never_move() -> None:
    loaded = shortened(load_scenario(SCENARIOS / "corridor_baseline.yaml"), 20.0)
    sim = Simulation(loaded)
    sim.run()
    pose = sim.trace.arrays()["pose"]
    robots = [i for i, k in enumerate(sim.kinds) if k == "robot"]
    assert np.array_equal(pose[0, robots], pose[-1, robots])
    assert not np.array_equal(pose[0, sim.agent_i], pose[-1, sim.agent_i])


@pytest.mark.parametrize("pose_source", ["odometry"])
def test_odometry_pose_source_drives_the_brain(pose_source: str) -> None:
    loaded = load_scenario(SCENARIOS / "agent_alone.yaml")
    odo = dataclasses.replace(loaded.scenario.odometry, pose_source=pose_source, wheel_noise=0.05)
    sim = Simulation(shortened(loaded, 30.0, odometry=odo))
    sim.run()
    assert sim.odometry is not None
    est = sim.odometry[sim.agent_i].pose
    true = sim.world.pose("agent")
    drift = np.hypot(est.x_m - true.x_m, est.y_m - true.y_m)
    assert 0.0 < drift < 2.0  # noisy wheels: the estimate drifts, but slowly


def test_the_agent_goes_out_and_comes_back_once() -> None:
    """The Brain comes back by the waypoints itself: the simulator gives it the way
    out only (a doubled route would send it out again)."""
    loaded = load_scenario(SCENARIOS / "agent_alone.yaml")
    scn = loaded.scenario
    agent = dataclasses.replace(scn.agent, waypoints=((6.0, -1.0), (8.5, -1.5)))
    sim = Simulation(shortened(loaded, 90.0, agent=agent))
    m = sim.run()
    assert m["max_agent_distance_m"] == pytest.approx(8.5 - 1.3, abs=0.35)
    assert m["agent_back_at_start"], m["agent_final_distance_to_start_m"]
    assert m["loss_ratio"] == 0.0
