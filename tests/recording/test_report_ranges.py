"""The report of recordings draws the Brain's r_max and hold lengths, as the
simulator's does: they travel in every recording's metadata."""

from __future__ import annotations

from pathlib import Path

from manetd.daemon.config import DaemonConfig
from manetd.daemon.config_sections import NodeSection, TeamSection
from manetd.daemon.recorder import file_metadata
from manetd.mission.params import BrainParams
from manetd.recording.reader import Recording
from manetd.sim.plots import LinkRanges
from manetd.telemetry.mission_report import link_ranges


def test_the_metadata_carries_the_brains_lengths_and_the_report_takes_the_agents() -> None:
    cfg = DaemonConfig(node=NodeSection("agent", "agent"),  # type: ignore[arg-type]
                       team=TeamSection("base", "agent", {"base": "10.0.0.1", "agent": "10.0.0.2"}),
                       brain=BrainParams(r_max_m=28.0, hold_fraction=0.85))
    meta = file_metadata(cfg)
    robot = Recording(Path("r1.mcap"), {"kind": "robot", "r_max_m": "20.0", "hold_m": "17.0"})
    agent = Recording(Path("agent.mcap"), meta)
    assert link_ranges([robot, agent]) == LinkRanges(28.0, 0.85 * 28.0)
    assert link_ranges([robot]) == LinkRanges(20.0, 17.0)


def test_old_or_garbled_metadata_gives_plots_without_the_lines() -> None:
    old = Recording(Path("a.mcap"), {"kind": "agent"})
    bad = Recording(Path("b.mcap"), {"kind": "robot", "r_max_m": "nan", "hold_m": "x"})
    worse = Recording(Path("c.mcap"), {"kind": "robot", "r_max_m": "lots"})
    assert link_ranges([old, bad, worse]) is None
    half = Recording(Path("d.mcap"), {"kind": "robot", "r_max_m": "25", "hold_m": "-1"})
    assert link_ranges([half]) == LinkRanges(25.0, None)
