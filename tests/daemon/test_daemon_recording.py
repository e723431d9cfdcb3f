"""``manetd run`` records its own state (``manetd.recording``): a real daemon process
on fake devices, stopped by SIGTERM (a finished file) or killed by SIGKILL (at most
the last second lost)."""

from __future__ import annotations

import itertools
import math
import signal
import time
from typing import Any

from manetd.recording.reader import Recording, expand, read_recording
from manetd.recording.schemas import FAULTS, LINKS, POSE, SCAN, STATE
from manetd.testing.daemon_harness import DaemonRehearsal


def _run_then(stop: str, seconds: float = 4.0) -> tuple[list[Recording], int, dict[str, Any], str]:
    """Run r1 with beaconing peers for ``seconds``, stop it (``term`` or ``kill``);
    returns its recordings, the wall time (ns) just before the stop, the last
    status and the daemon's log."""
    with DaemonRehearsal(watchdog_usec=None) as r:
        assert r.khepera is not None
        r.start()
        with r.peers(["base", "agent"]):
            moving = r.khepera.wait_for_command(lambda c: not c.is_stop, 0.0, 15.0)
            assert moving is not None, r.log()
            time.sleep(seconds)
            st = r.status()
            before_ns = time.time_ns()
            if stop == "kill":
                assert r.kill() == -signal.SIGKILL
            else:
                assert r.terminate() == 0
        recs = [read_recording(p) for p in expand([r.recording_dir])]
        return recs, before_ns, st, r.log()


def test_recording_holds_every_tick_and_sigterm_finishes_the_file() -> None:
    recs, stop_ns, st, log = _run_then("term")
    assert st["parts"]["recording"]["state"] == "recording", st["parts"]["recording"]
    assert len(recs) == 1, log
    rec = recs[0]
    assert rec.complete and rec.damage is None
    assert rec.meta["node"] == "r1" and rec.meta["kind"] == "robot" and rec.meta["base"] == "base"
    states = rec.topic(STATE)
    t = [m["t_mono_s"] for _, m in states]
    wall = [ns for ns, _ in states]
    assert all(b > a for a, b in itertools.pairwise(t)), "loop time must increase"
    assert all(b >= a for a, b in itertools.pairwise(wall))
    # at the control rate: one state per tick, none missing (however loaded the host)
    ticks = [m["tick"] for _, m in states]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks)))
    assert st["parts"]["recording"]["dropped"] == 0
    span = t[-1] - t[0]
    roles = {m["role"] for _, m in states}
    assert "off_path" in roles, roles
    last = states[-1][1]
    assert last["neighbours"] == ["agent", "base"]
    assert last["path"]["hop_to_base"] == "base" and last["laser"] == "fresh"
    assert all(math.isfinite(v) for v in last["pose"].values())
    moving = [m for _, m in states if m["wheels_mps"] != [0.0, 0.0]]
    assert moving, "the wheel commands are recorded"
    assert len(rec.topic(POSE)) == len(states)
    # decimated scans (one a second, every 4th beam of the fake URG's 682)
    scans = rec.topic(SCAN)
    assert 1 <= len(scans) <= span + 2 and all(len(m["ranges"]) == 171 for _, m in scans)
    links = rec.topic(LINKS)
    assert links and {row["id"] for row in links[-1][1]["links"]} == {"agent", "base"}
    # the laser came up after the start: the fault log says so
    laser = [m["message"] for _, m in rec.topic(FAULTS) if m["message"].startswith("laser")]
    assert laser[0] == "laser missing" and "laser fresh" in laser, laser
    assert stop_ns - wall[-1] < 1.0e9


def test_sigkill_loses_at_most_the_last_second() -> None:
    recs, kill_ns, _st, log = _run_then("kill", seconds=3.0)
    assert len(recs) == 1, log
    rec = recs[0]
    # killed: no footer; everything flushed before is read, the cut is named
    assert not rec.complete
    assert rec.damage is not None and str(rec.path) in rec.damage and "cut short" in rec.damage
    states = rec.topic(STATE)
    lost_s = (kill_ns - states[-1][0]) / 1e9
    print(f"SIGKILL: the last state recorded {lost_s:.3f} s before the kill")
    assert lost_s <= 1.0, lost_s
    ticks = [m["tick"] for _, m in states]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks))), "no tick missing before the cut"
