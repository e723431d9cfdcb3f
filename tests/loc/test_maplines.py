"""Map walls as line features."""

from __future__ import annotations

import numpy as np

from manetd.loc.maplines import map_lines
from manetd.worldmap import WorldMap


def test_wall_end_points_lie_on_their_lines_and_r_is_not_negative() -> None:
    rng = np.random.default_rng(0)
    walls = rng.uniform(-20.0, 20.0, (200, 4))
    walls[7] = [3.0, 3.0, 3.0, 3.0]  # zero length: no line
    ml = map_lines(WorldMap("random", walls))
    assert len(ml) == 199 and 7 not in ml.wall_index.tolist()
    w = walls[ml.wall_index]
    ca, sa = np.cos(ml.alpha_rad), np.sin(ml.alpha_rad)
    assert np.all(ml.r_m >= 0.0)
    assert np.allclose(w[:, 0] * ca + w[:, 1] * sa, ml.r_m)
    assert np.allclose(w[:, 2] * ca + w[:, 3] * sa, ml.r_m)
    assert np.all((ml.alpha_rad > -np.pi) & (ml.alpha_rad <= np.pi))
    # start + length * direction is the wall's other end
    end = ml.start + ml.length_m[:, None] * ml.direction
    assert np.allclose(end, w[:, 2:4])
