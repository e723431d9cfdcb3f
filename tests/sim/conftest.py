"""Fixtures of the simulator tests: scenario data built from the shipped files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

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
