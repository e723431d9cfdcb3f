"""Known map of the environment: wall segments in the world frame (m).

File format (YAML)::

    name: corridor
    walls:            # each wall: [x1, y1, x2, y2] in m
      - [0.0, 0.0, 90.0, 0.0]
      - ...

Used by the simulator (ray casting, radio wall attenuation) and by localization
(line features to match).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from manetd.geometry import FloatArray, distance_to_segments
from manetd.yamlconf import ConfigError, read_yaml
from manetd.yamlstrict import quote


@dataclass(frozen=True)
class WorldMap:
    """Wall segments (n, 4) ``x1, y1, x2, y2`` in m, and the map's bounding box."""

    name: str
    walls: FloatArray = field(repr=False)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` in m of all wall end points."""
        if self.walls.shape[0] == 0:
            return (-math.inf, -math.inf, math.inf, math.inf)
        xs = self.walls[:, [0, 2]]
        ys = self.walls[:, [1, 3]]
        return (float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max()))

    def contains(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies inside the bounding box of the walls."""
        xmin, ymin, xmax, ymax = self.bounds
        return xmin <= x <= xmax and ymin <= y <= ymax

    def clearance(self, x: float, y: float) -> float:
        """Distance (m) from ``(x, y)`` to the nearest wall (inf without walls)."""
        if self.walls.shape[0] == 0:
            return math.inf
        return float(distance_to_segments(x, y, self.walls).min())


def parse_map(data: object, source: str) -> WorldMap:
    """Build a :class:`WorldMap` from YAML data; errors name the file and the key."""
    if not isinstance(data, dict):
        raise ConfigError(source, "", "a map must be a mapping with 'walls'", "see worldmap.py")
    unknown = set(data) - {"name", "walls"}
    if unknown:
        raise ConfigError(source, sorted(map(str, unknown))[0], "unknown key",
                          "a map has only 'name' and 'walls'")
    walls = data.get("walls")
    if not isinstance(walls, list) or not walls:
        raise ConfigError(source, "walls", "missing or empty", "list walls as [x1, y1, x2, y2]")
    rows = []
    for i, w in enumerate(walls):
        ok = isinstance(w, list) and len(w) == 4 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in w)
        if not ok:
            raise ConfigError(source, f"walls[{i}]", f"expected [x1, y1, x2, y2] in m, got {quote(w)}")
        rows.append([float(v) for v in w])
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise ConfigError(source, "name", "expected a string")
    return WorldMap(name=name, walls=np.asarray(rows, dtype=np.float64))


def load_map(path: str | Path) -> WorldMap:
    """Read a map file."""
    return parse_map(read_yaml(path), str(path))
