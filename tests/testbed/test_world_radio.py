"""The testbed's world gives the link emulator the simulator's shadowing radio per
ordered pair, with the simulator's random stream for the seed, and the emulator turns
it into the simulator's per-frame loss: one try for broadcasts and beacons, MAC
retries for other unicast (no namespaces needed: the world, its fake devices and the
emulator's tables only)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.geometry import Pose
from manetd.sim.radio import pair_delivery
from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario
from manetd.sim.world import World
from manetd.testbed import world as tbworld
from manetd.testbed.linkemu import STEPS, loss_step, loss_steps

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


@pytest.fixture
def worlds(tmp_path: Path) -> Iterator[list[tbworld.TestbedWorld]]:
    made: list[tbworld.TestbedWorld] = []
    yield made
    for w in made:
        w.close()


def realistic(tmp: Path, worlds: list[tbworld.TestbedWorld], seed: int) -> tbworld.TestbedWorld:
    w = tbworld.TestbedWorld(load_scenario(SCENARIOS / "corridor_realistic.yaml"),
                     tmp / f"dev{len(worlds)}", seed=seed)
    worlds.append(w)
    return w


def walk_agent(w: tbworld.TestbedWorld, x_m: float) -> None:
    with w.lock:
        w.world.set_pose("agent", Pose(x_m, -1.5, 0.0))


def test_delivery_is_the_shadowing_radio_per_ordered_pair(tmp_path: Path,
                                                          worlds: list[tbworld.TestbedWorld]) -> None:
    w = realistic(tmp_path, worlds, seed=3)
    pdr = w.delivery()
    ids = w.world.ids
    assert {(a, b) for a in ids for b in ids if a != b} == set(pdr)  # all close: in range
    assert all(pdr[(a, b)] == pdr[(b, a)] for a, b in pdr)
    # still nodes: the 10 Hz updates do not redraw the shadowing (no flicker)
    assert w.delivery() == pdr
    # the agent 24 m down the corridor: in the transitional region, where the emulator
    # drops some frames but not all (1 % steps)
    steps = []
    for x in (24.0, 26.0, 28.0, 30.0):
        walk_agent(w, x)
        p = w.delivery().get(("agent", "base"), 0.0)
        steps.append(loss_step(p))
    assert any(0 < k < STEPS for k in steps), steps


def test_delivery_is_deterministic_for_a_seed(tmp_path: Path,
                                               worlds: list[tbworld.TestbedWorld]) -> None:
    a, b, c = (realistic(tmp_path, worlds, seed=s) for s in (5, 5, 6))
    runs = []
    for w in (a, b, c):
        seen = []
        for x in (10.0, 15.0, 20.0, 25.0):
            walk_agent(w, x)
            seen.append(w.delivery())
        runs.append(seen)
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


BEHIND_WALL = {"r1": (39.0, -1.5), "agent": (52.0, 2.0)}
"""r1 before the turn, the agent 13.5 m away past the corner: the corridor's inner
wall between them (6 dB), in the transitional region for seed 1."""


PATH: list[dict[str, tuple[float, float]]] = [
    {}, {"agent": (20.0, -1.5)}, {"agent": (30.0, -1.0), "r1": (12.0, -1.0)}, BEHIND_WALL]
"""Moves from the start poses (each node's position after each step, m)."""


def place(world: World, poses: dict[str, tuple[float, float]]) -> None:
    for node, (x, y) in poses.items():
        world.set_pose(node, Pose(x, y, 0.0))


def test_same_seed_same_radio_as_the_simulator(tmp_path: Path,
                                               worlds: list[tbworld.TestbedWorld]) -> None:
    loaded = load_scenario(SCENARIOS / "corridor_realistic.yaml")
    tb = realistic(tmp_path, worlds, seed=1)
    sim = Simulation(loaded, seed=1)
    assert tb.world.ids == sim.world.ids
    for poses in PATH:  # the same moves: the same AR(1) draws of the shadowing
        with tb.lock:
            place(tb.world, poses)
        place(sim.world, poses)
        expected = pair_delivery(sim.world.ids, sim.radio.quality(sim.world.xy),
                                 loaded.scenario.radio.min_quality)
        assert tb.delivery() == expected
    assert 0.05 < expected[("r1", "agent")] < 0.95  # behind the wall, in the transitional region


def test_emulated_loss_per_pair_is_the_radios_frame_loss(tmp_path: Path,
                                                         worlds: list[tbworld.TestbedWorld]) -> None:
    tb = realistic(tmp_path, worlds, seed=1)
    for poses in PATH:
        with tb.lock:
            place(tb.world, poses)
        q = tb.delivery()
    retries = tb.loaded.scenario.radio.mac_retries
    steps = loss_steps(tb.world.ids, q, retries)
    for pair in (("r1", "agent"), ("agent", "r1")):
        one = 1.0 - q[pair]
        assert steps["one_try"][pair] == round(100 * one)  # beacons, hellos: once
        assert steps["retried"][pair] == round(100 * one ** (1 + retries))  # telemetry hops
        assert 0 < steps["retried"][pair] < steps["one_try"][pair] < STEPS
    far = ("base", "agent")  # out of range: no frame of either kind gets through
    assert far not in q
    assert steps["one_try"][far] == steps["retried"][far] == STEPS
    assert loss_steps(tb.world.ids, q, 0)["retried"] == steps["one_try"]  # no retries: once
