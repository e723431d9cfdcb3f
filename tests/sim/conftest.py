"""Fixtures of the simulator tests: scenario data built from the shipped files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "configs" / "scenarios"


WriteScenario = Callable[[dict[str, Any]], Path]


@pytest.fixture
def write_scenario(tmp_path: Path) -> WriteScenario:
    """Writes scenario data to ``tmp_path/s.yaml`` next to a copy of the corridor map
    (``map: corridor.yaml``) and returns the path."""
    (tmp_path / "corridor.yaml").write_text((ROOT / "configs/maps/corridor.yaml").read_text())

    def write(data: dict[str, Any]) -> Path:
        p = tmp_path / "s.yaml"
        p.write_text(yaml.safe_dump(data, sort_keys=False))
        return p

    return write


@pytest.fixture
def scenarios_dir() -> Path:
    return SCENARIOS


@pytest.fixture
def corridor_data() -> dict[str, Any]:
    """The shipped corridor scenario as plain data, its map next to it."""
    data: dict[str, Any] = yaml.safe_load((SCENARIOS / "corridor.yaml").read_text())
    data["map"] = "corridor.yaml"
    return data


@pytest.fixture(scope="session")
def corridor_run() -> tuple[Simulation, dict[str, Any]]:
    """The shipped corridor (seed 1, its four support robots) run once to its duration,
    and its metrics: the tests that ask of that one mission share it (the walls and the
    heading chatter in test_clearance.py, the full team in test_team_size.py)."""
    sim = Simulation(load_scenario(SCENARIOS / "corridor.yaml"), seed=1)
    return sim, sim.run()
