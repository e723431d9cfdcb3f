"""The simulator runs the daemon's guard (:mod:`manetd.control.guard`): a node whose
latest laser scan is stale does not drive blind, as on a robot."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from manetd.control.guard import BlindGuard
from manetd.sim.runner import Simulation
from manetd.sim.scenario import LaserSpec, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


def travelled_m(scan_period_s: float, guard: BlindGuard, duration_s: float = 20.0) -> float:
    """How far the agent alone gets from its start in ``duration_s`` (m), with a scan
    every ``scan_period_s`` (s)."""
    loaded = load_scenario(SCENARIOS / "agent_alone.yaml")
    scn = dataclasses.replace(loaded.scenario, duration_s=duration_s, warmup_s=2.0,
                              laser=LaserSpec(period_s=scan_period_s), control=guard)
    sim = Simulation(dataclasses.replace(loaded, scenario=scn))
    sim.run()
    p = sim.world.pose(scn.agent.id)
    return p.x_m - scn.agent.start[0]


def test_a_blind_agent_stops_between_its_scans() -> None:
    # a scan every 2 s, stale after 0.5 s: the agent sees 6 ticks of every 20
    seeing = travelled_m(2.0, BlindGuard(laser_stale_s=3.0))
    stopping = travelled_m(2.0, BlindGuard(laser_stale_s=0.5, blind="stop"))
    assert seeing == pytest.approx(0.2 * 20.0, rel=0.15)  # it drives the whole time
    assert stopping < 0.4 * seeing


def test_a_blind_agent_creeps_at_the_creep_speed() -> None:
    creeping = travelled_m(2.0, BlindGuard(laser_stale_s=0.5, blind="creep", creep_speed_mps=0.05))
    stopping = travelled_m(2.0, BlindGuard(laser_stale_s=0.5, blind="stop"))
    # blind 14 ticks of every 20: 20 s x 0.7 x 0.05 m/s = 0.7 m more than stopping
    assert creeping - stopping == pytest.approx(0.7, abs=0.2)
