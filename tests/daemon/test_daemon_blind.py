"""The daemon feeds the Brain the laser's blind sector from its recent scans, with the
simulator's code (:class:`manetd.hw.obstacle_memory.ObstacleMemory`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from manetd.daemon.config import load_config
from manetd.daemon.parts import LaserScan
from manetd.daemon.wiring import build_parts
from manetd.geometry import Pose, raycast
from manetd.sim.laser import urg_angles_rad

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_a_wall_turned_behind_the_robot_still_reaches_the_brain(tmp_path: Path) -> None:
    cfg_file = tmp_path / "robot.yaml"
    cfg_file.write_text((CONFIGS / "robot.yaml").read_text().replace("/etc/manetd/team.key", "team.key"))
    (tmp_path / "team.key").write_bytes(bytes(range(32)))
    (tmp_path / "team.key").chmod(0o600)
    parts = build_parts(load_config(cfg_file))
    assert parts.obstacles is not None
    angles = urg_angles_rad()
    wall = np.array([[0.5, -3.0, 0.5, 3.0]])  # x = 0.5 m
    obs = []
    for k in range(19):  # face the wall, then turn until it is straight behind
        pose = Pose(0.0, 0.0, k * math.pi / 18)
        ranges = raycast(0.0, 0.0, angles + pose.theta_rad, wall, 5.6)
        obs = list(parts.obstacles(LaserScan(ranges, angles, 0.1 * k), pose))
    # the laser alone sees it only where the blind sector's edges cut it, 1 m off
    near = min(math.hypot(*o.closest_point(0.0, 0.0)) for o in obs)
    assert near == pytest.approx(0.5, abs=0.01)
