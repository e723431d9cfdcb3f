"""The testbed's world gives the link emulator the simulator's shadowing radio per
ordered pair (no namespaces needed: the world and its fake devices only)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.geometry import Pose
from manetd.sim.scenario import load_scenario
from manetd.testbed import world as tbworld
from manetd.testbed.linkemu import STEPS, _loss_step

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
    # drops some frames but not all (10 % steps)
    steps = []
    for x in (24.0, 26.0, 28.0, 30.0):
        walk_agent(w, x)
        p = w.delivery().get(("agent", "base"), 0.0)
        steps.append(_loss_step(p))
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
