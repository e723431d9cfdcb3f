"""``manetd report`` joins each node's files (rotation, daemon restarts) in time
order: a gap longer than the staleness bound leaves the node unknown, help
requests are summed over its daemon runs (each run's counter starts at 0)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from manetd.mission.role import Role
from manetd.recording.files import RecordingFiles
from manetd.recording.reader import expand, read_recording
from manetd.recording.schemas import LINKS, STATE
from manetd.recording.section import RecordingSection
from manetd.telemetry.mission_report import build_trace, join, mission_metrics

T0 = 1_800_000_000 * 10**9
ROSTER = json.dumps(["base", "r1", "agent"])


def _run(folder: Path, node: str, kind: str, session: str, t0_s: float, t1_s: float, x0: float,
         helps: int = 0, role: str = "off_path") -> None:
    meta = {"node": node, "kind": kind, "base": "base", "agent": "agent", "roster": ROSTER}
    now = [t0_s]
    files = RecordingFiles(RecordingSection(dir=str(folder), max_file_s=10.0), node, meta, session,
                           clock=lambda: now[0])
    files.open()
    for k, i in enumerate(range(round(t0_s * 10), round(t1_s * 10))):
        t = now[0] = i / 10
        st = {"t_mono_s": t, "tick": k, "pose": {"x_m": x0 + 0.1 * t, "y_m": 0.0, "theta_rad": 0.0},
              "role": role, "on_path": False,
              "path": {"hop_to_base": "base" if node != "base" else None, "hop_to_agent": None},
              "neighbours": [n for n in ("base", "r1", "agent") if n != node]}
        files.write(STATE, T0 + round(t * 1e9), json.dumps(st).encode())
        if k % 10 == 0:
            files.write(LINKS, T0 + round(t * 1e9), json.dumps(
                {"help_requests_sent": min(helps, k // 10), "outbound_end": None}).encode())
            files.flush()
    files.close()


def test_restarts_and_rotation_join_in_time_order(tmp_path: Path) -> None:
    _run(tmp_path / "base", "base", "base", "b", 0.0, 60.0, 0.0, role="base")
    _run(tmp_path / "agent", "agent", "agent", "a", 0.0, 60.0, 5.0, role="agent_outbound")
    # r1: one run 0-20 s (3 help requests), down 20-30 s, a second run 30-60 s (2 more)
    _run(tmp_path / "r1", "r1", "robot", "first", 0.0, 20.0, 2.0, helps=3)
    _run(tmp_path / "r1", "r1", "robot", "second", 30.0, 60.0, 2.0, helps=2)
    files = expand([tmp_path])
    assert sum(1 for f in files if f.parent.name == "r1") == 2 + 3  # rotated every 10 s, two runs
    recs = [read_recording(f) for f in reversed(files)]  # any order
    m = join(recs)
    assert m.ids == ("base", "r1", "agent")
    trace, t0 = build_trace(m, 0.1, stale_s=1.0)
    assert t0 == T0
    tr = trace.arrays()
    assert tr["t_s"][0] == 0.0 and tr["t_s"][-1] == pytest.approx(59.9)
    r1 = tr["role"][:, 1]
    t = tr["t_s"]
    assert (r1[t < 20.0] == int(Role.OFF_PATH)).all()
    assert (r1[(t > 21.0) & (t < 30.0)] == -1).all(), "down: unknown"
    assert (r1[t >= 30.0] == int(Role.OFF_PATH)).all()
    # while r1 is down, nobody has it as a link: its own state is gone
    np.testing.assert_array_equal(tr["hop_to_base"][(t > 21.0) & (t < 30.0), 1], -1)
    # its pose holds where it was last heard
    assert tr["pose"][np.searchsorted(t, 25.0), 1, 0] == pytest.approx(2.0 + 0.1 * 19.9, abs=1e-5)
    metrics = mission_metrics(m, trace, "joined")
    assert metrics["help_requests"] == 3 + 2
    assert metrics["max_agent_distance_m"] == pytest.approx(5.0, abs=1e-4)  # both move alike
    assert metrics["route_fraction"] == 1.0
