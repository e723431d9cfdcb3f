"""A radio that makes the goal unreachable (sigma 30 dB, r_max 2 m: no link lasts)
does not hang or crash the mission: it runs, the agent's outbound leg ends and the
agent comes back to its start."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from manetd.mission.brain import Brain
from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario
from manetd.sim.scenario_params import brain_params

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


@pytest.mark.slow
def test_an_unreachable_goal_still_brings_the_agent_home() -> None:
    loaded = load_scenario(SCENARIOS / "corridor_realistic.yaml")
    scn = loaded.scenario
    radio = dataclasses.replace(scn.radio, sigma_db=30.0, r_max_m=2.0)
    scn = dataclasses.replace(scn, radio=radio, brain={**scn.brain, "r_max_m": 2.0})
    sim = Simulation(dataclasses.replace(loaded, scenario=scn, brain_params=brain_params(scn, "test")))
    agent = sim.controllers[sim.agent_i]
    assert isinstance(agent, Brain)
    sim.warm_up()
    n = round(scn.duration_s / scn.tick_s)
    while sim.tick < n and not agent.route.done:
        sim.step()
    m = sim.metrics()
    assert agent.route.done, f"still out after {m['sim_time_s']:.0f} s"
    assert m["outbound_end"] in ("link_lost", "no_relay")
    assert m["agent_back_at_start"] and m["collisions"] == 0
    assert m["max_agent_distance_m"] < 60.0
