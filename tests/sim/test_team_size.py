"""The shipped corridor with 0 to 4 support robots: however small the team, the
agent's outbound leg ends (goal reached, or no relay came, or, alone, the link was
lost) and it comes back to its start. Each relay carries it farther."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from manetd.mission.brain import Brain
from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
# team size -> (how the outbound leg must end, least reach in m). The reach grows by
# about the hold distance (0.85 r_max = 21 m) per relay; the figures measured with
# seed 1 were 25.6, 42.1, 62.6, 82.8 and 99.0 m.
EXPECTED = {0: ("link_lost", 24.0), 1: ("no_relay", 40.0), 2: ("no_relay", 58.0),
            3: ("no_relay", 78.0), 4: ("goal_reached", 95.0)}


@pytest.mark.slow
@pytest.mark.parametrize("team", sorted(EXPECTED))
def test_the_agent_comes_back_whatever_the_team_size(team: int, request: pytest.FixtureRequest) -> None:
    loaded = load_scenario(SCENARIOS / "corridor.yaml")
    if team == len(loaded.scenario.robots):  # the shipped team: the corridor run other tests share
        m = request.getfixturevalue("corridor_run")[1]  # (to its duration: home, then standing)
    else:
        scn = dataclasses.replace(loaded.scenario, robots=loaded.scenario.robots[:team])
        sim = Simulation(dataclasses.replace(loaded, scenario=scn))
        agent = sim.controllers[sim.agent_i]
        assert isinstance(agent, Brain)
        sim.warm_up()
        n = round(scn.duration_s / scn.tick_s)
        while sim.tick < n and not agent.route.done:  # home: the rest would be standing still
            sim.step()
        m = sim.metrics()
    end, reach = EXPECTED[team]
    print(f"team {team}: reach {m['max_agent_distance_m']:.1f} m, {m['outbound_end']}, back at "
          f"{m['agent_final_distance_to_start_m']:.2f} m from the start after {m['sim_time_s']:.0f} s")
    assert m["outbound_end"] == end
    assert m["max_agent_distance_m"] >= reach
    assert m["agent_back_at_start"], m["agent_final_distance_to_start_m"]
    assert m["collisions"] == 0
