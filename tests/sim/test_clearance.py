"""Walls behind the laser: the shipped corridor keeps its bodies off the walls without
heading chatter, and the chatter figure itself."""

from __future__ import annotations

from typing import Any

import numpy as np

from manetd.sim.runner import Simulation
from manetd.sim.trace import heading_reversals_per_min


def test_heading_reversals_count_flips_not_turns() -> None:
    t = np.arange(0.0, 120.0, 0.1)
    flipping = np.where(np.arange(t.size) % 2 == 0, -0.8, -1.2)  # 0.4 rad back and forth per tick
    flipping[t >= 60.0] = -1.0  # for the first minute only
    turning = 0.5 * t  # 0.5 rad/s all along, wrapping round
    weaving = 0.3 * np.sin(2.0 * np.pi * t / 10.0)  # round obstacles: 0.19 rad/s at most
    theta = np.stack([flipping, (turning + np.pi) % (2 * np.pi) - np.pi, weaving], axis=1)
    got = heading_reversals_per_min(t, theta)
    assert got[0] == 599.0  # 600 flips in the worst minute, the first one starts them
    assert got[1] == 0.0 and got[2] == 0.0


def test_corridor_keeps_off_the_walls_without_heading_chatter(
        corridor_run: tuple[Simulation, dict[str, Any]]) -> None:
    """The shipped corridor, seed 1 (:func:`corridor_run`): a robot pressed against the
    inner wall past the turn with the wall behind it (in the laser's blind sector) came
    to 0.056 m of it and flipped its heading by 20 degrees on every tick (187 reversals
    in its worst minute) while it saw only the wall's pieces at the blind sector's edges."""
    sim, m = corridor_run
    assert m["collisions"] == 0
    assert m["min_clearance_m"] >= 0.10
    tr = sim.trace.arrays()
    per_node = heading_reversals_per_min(tr["t_s"], tr["pose"][:, sim.mobile_idx, 2])
    assert per_node.max() <= 40.0, dict(zip([sim.ids[i] for i in sim.mobile_idx], per_node.tolist(),
                                            strict=True))
    assert m["heading_reversals_max_per_min"] == per_node.max()
    # the mission is no worse for it
    assert m["max_agent_distance_m"] >= 98.5
    assert m["agent_back_at_start"]
    assert m["loss_ratio"] <= 0.01
