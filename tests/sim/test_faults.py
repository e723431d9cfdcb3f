"""Fault injection in the simulator (manetd.sim.faults), the testbed's vocabulary: a
routing daemon restart empties a table that then refills, a killed manetd neither
sends nor hears and comes back with a Brain that knows nothing, mesh loss drops that
fraction of frames; and the mission with every fault on its relays still finishes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from manetd.mission.brain import Brain
from manetd.sim.faults import WAIT, Fault, FaultSchedule, fault_target
from manetd.sim.runner import Simulation
from manetd.sim.scenario import LoadedScenario, load_scenario, parse_scenario
from manetd.yamlconf import ConfigError, read_yaml

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
ROBOTS = ["r1", "r2"]


def with_faults(name: str, *faults: Fault, duration_s: float | None = None) -> LoadedScenario:
    loaded = load_scenario(SCENARIOS / name)
    scn = dataclasses.replace(loaded.scenario, faults=faults,
                              duration_s=duration_s or loaded.scenario.duration_s)
    return dataclasses.replace(loaded, scenario=scn)


def test_a_relay_fault_waits_for_a_robot_on_the_path_then_falls_back() -> None:
    f = Fault(at_s=10.0, action="kill_manetd", wait_for_relay_s=5.0)
    assert fault_target(f, 10.0, ROBOTS, lambda: "r2", lambda: "r1") == "r2"
    assert fault_target(f, 14.9, ROBOTS, lambda: None, lambda: "r1") is WAIT
    assert fault_target(f, 15.0, ROBOTS, lambda: None, lambda: "r1") == "r1"  # agent's hop
    assert fault_target(f, 15.0, ROBOTS, lambda: None, lambda: "base") == "r1"  # first robot
    assert fault_target(Fault(at_s=0.0, action="mesh_loss"), 0.0, ROBOTS, lambda: "r2",
                        lambda: None) is None
    with pytest.raises(ValueError, match="support robot"):
        fault_target(f, 20.0, [], lambda: None, lambda: None)


def test_a_waiting_fault_holds_back_the_later_ones() -> None:
    sched = FaultSchedule([Fault(at_s=5.0, action="mesh_loss"),
                           Fault(at_s=1.0, action="restart_routing"),
                           Fault(at_s=2.0, action="mesh_loss_clear")])
    waiting = sched.due(3.0, lambda f: WAIT if f.action == "restart_routing" else None)
    assert waiting == [] and len(sched.pending) == 3
    done = sched.due(3.0, lambda f: "r1" if f.action == "restart_routing" else None)
    assert [(f.action, n) for f, n in done] == [("restart_routing", "r1"), ("mesh_loss_clear", None)]
    assert [f.action for f in sched.pending] == ["mesh_loss"]


@pytest.mark.parametrize(("fault", "key", "problem"), [
    ({"at_s": 1.0, "action": "kill_manetd", "node": "r9"}, "faults[0].node", "unknown node 'r9'"),
    ({"at_s": 1.0, "action": "reboot"}, "faults[0].action", "not one of"),
    ({"at_s": -1.0, "action": "mesh_loss"}, "faults[0].at_s", ""),
    ({"at_s": 1.0, "action": "mesh_loss", "loss": 1.5}, "faults[0].loss", ""),
])
def test_bad_faults_are_refused_naming_the_key(fault: dict[str, object], key: str, problem: str) -> None:
    path = SCENARIOS / "testbed_short.yaml"
    data = read_yaml(path)
    data["faults"] = [fault]
    with pytest.raises(ConfigError) as e:
        parse_scenario(data, str(path), path.parent)
    assert e.value.key == key and problem in e.value.problem


def test_a_relay_fault_in_a_team_without_robots_is_refused() -> None:
    path = SCENARIOS / "agent_alone.yaml"
    data = read_yaml(path)
    data["faults"] = [{"at_s": 1.0, "action": "restart_routing"}]
    with pytest.raises(ConfigError) as e:
        parse_scenario(data, str(path), path.parent)
    assert e.value.key == "faults[0].node"


@pytest.mark.parametrize("metric", ["hop_count", "etx"])
def test_a_routing_restart_empties_the_table_which_refills_from_hellos(metric: str) -> None:
    loaded = with_faults("testbed_short.yaml", Fault(at_s=5.0, action="restart_routing", node="r1"),
                         duration_s=20.0)
    routing = dataclasses.replace(loaded.scenario.routing, metric=metric)
    sim = Simulation(dataclasses.replace(loaded, scenario=dataclasses.replace(loaded.scenario,
                                                                             routing=routing)))
    sim.warm_up()
    r1 = sim.ids.index("r1")
    while sim.now_s < 4.9:
        sim.step()
    assert (sim.routing.next_hop[r1] >= 0).sum() == len(sim.ids) - 1
    sim.step()
    sim.step()
    assert (sim.routing.next_hop[r1] >= 0).sum() == 0  # the kernel table is empty
    assert sim.faults_done[0] == {"at_s": 5.0, "action": "restart_routing", "node": "r1",
                                  "node_on_path": False}
    hello = sim.scenario.routing.hello_interval_s
    refilled = None
    while sim.now_s < 19.0:
        sim.step()
        if refilled is None and (sim.routing.next_hop[r1] >= 0).sum() == len(sim.ids) - 1:
            refilled = sim.now_s
    # two hellos to detect a neighbour, then a TC (etx: the link quality's quick start
    # first): within a few hello intervals
    assert refilled is not None
    slack = (2 if metric == "hop_count" else 6) * hello + 2 * sim.scenario.routing.tc_interval_s
    assert refilled - 5.0 <= slack


def test_a_killed_daemon_is_silent_and_comes_back_knowing_nothing() -> None:
    sim = Simulation(with_faults("testbed_short.yaml",
                                 Fault(at_s=30.0, action="kill_manetd", node="r2", restart_after_s=3.0),
                                 duration_s=40.0))
    sim.warm_up()
    r2 = sim.ids.index("r2")
    agent = sim.controllers[sim.agent_i]
    old = sim.controllers[r2]
    assert isinstance(old, Brain) and isinstance(agent, Brain)
    while sim.now_s < 29.95:
        sim.step()
    heard_before = agent.table.entries["r2"].rx_s
    while sim.now_s < 32.9:
        sim.step()
    # nothing from r2 while it is dead: the agent last heard it when it died
    assert 29.8 <= agent.table.entries["r2"].rx_s <= 30.0 and heard_before >= 29.8
    assert sim.controllers[r2] is old
    assert tuple(sim.world.wheels[r2].tolist()) == (0.0, 0.0)  # stopped after it died
    while sim.now_s < 34.0:
        sim.step()
    new = sim.controllers[r2]
    assert new is not old and isinstance(new, Brain)
    assert agent.table.entries["r2"].rx_s > 33.0  # it beacons again
    # the new Brain knows only what it heard since it started
    assert min(new.table.entries[n].rx_s for n in new.table.entries) >= 33.0


def test_mesh_loss_drops_that_fraction_of_broadcast_frames() -> None:
    def reception_ratio(faults: tuple[Fault, ...]) -> float:
        sim = Simulation(with_faults("testbed_short.yaml", *faults, duration_s=20.0))
        sim.run()
        c = sim.bus.counters
        return c.broadcast_receptions / c.broadcast_frames

    clear = reception_ratio(())
    lossy = reception_ratio((Fault(at_s=0.0, action="mesh_loss", loss=0.4),))
    assert lossy == pytest.approx(0.6 * clear, rel=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_the_short_mission_with_faults_on_its_relays_finishes(seed: int) -> None:
    """The testbed's fault test in the simulator (testbed_short_faults.yaml)."""
    sim = Simulation(load_scenario(SCENARIOS / "testbed_short_faults.yaml"), seed=seed)
    m = sim.run()
    assert [f["action"] for f in m["faults"]] == ["restart_routing", "kill_manetd", "mesh_loss",
                                                  "mesh_loss_clear"]
    assert m["faults"][0]["node_on_path"] and m["faults"][1]["node_on_path"]
    assert m["max_agent_distance_m"] >= 55.0 and m["outbound_end"] == "goal_reached"
    assert m["agent_back_at_start"], m["agent_final_distance_to_start_m"]
    assert m["collisions"] == 0
