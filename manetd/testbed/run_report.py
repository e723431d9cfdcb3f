"""What a testbed run measures and leaves behind: its running figures
(:class:`Accum`), the metrics at the end (:func:`testbed_metrics`: the simulator's
keys, see :data:`manetd.sim.report.METRIC_KEYS`, then the testbed's own) and the
report directory (:func:`write_run_report`: the simulator's report, the logger's, every
process's log, the daemons' recordings and ``manetd report`` of them).
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from manetd.sim.tracemetrics import BACK_AT_START_M, trace_metrics
from manetd.telemetry.missionloss import mission_loss
from manetd.testbed.status_poller import help_requests_made

if TYPE_CHECKING:
    from manetd.testbed.run import TestbedRun


@dataclass
class Accum:
    """Running figures of the mission (true world, link graph, daemons' status)."""

    min_clearance_m: float = math.inf
    max_agent_distance_m: float = 0.0
    """The agent's farthest true distance from the base (m) over every physics step
    of the mission (the trace's 0.2 s samples miss the turn at its far end)."""
    physics_steps: int = 0
    link_checks: int = 0
    max_step_s: float = 0.0
    faults_done: list[dict[str, Any]] = field(default_factory=list)


def testbed_metrics(run: TestbedRun, mission_s: float, finished: bool,
                    exits: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """The metrics of ``run``, stopped after ``mission_s`` (s) of mission (``finished``:
    the agent had passed its whole route; ``exits``: every process's exits by name)
    and its logger's database read (``run.loss``): the simulator's keys first."""
    assert run.loss is not None and run.world is not None
    scn = run.scn
    acc = run.acc
    sx, sy = scn.agent.start[:2]
    tm = trace_metrics(run.trace.arrays(), run.index[run.base], run.index[run.agent], (sx, sy))
    wall = time.monotonic() - run.wall_start
    with run.world.lock:
        w = run.world.world
        agent = w.pose(run.agent)
        collisions = w.collisions
    back = math.hypot(agent.x_m - sx, agent.y_m - sy)
    poller = run.poller
    help_requests = 0
    if poller is not None:
        help_requests = sum(help_requests_made(poller.latest(n) or {}) for n in run.ids)
    return {
        "scenario": scn.name,
        "seed": run.seed,
        "max_agent_distance_m": acc.max_agent_distance_m,
        **run.loss.metrics(),
        "connected_fraction": tm["connected_fraction"],
        "collisions": collisions,
        "min_clearance_m": acc.min_clearance_m,
        "help_requests": help_requests,
        "sim_time_s": mission_s,
        "wall_time_s": wall,
        "realtime_factor": mission_s / wall if wall > 0 else 0.0,
        # beyond the contract
        "testbed": True,
        "routing_daemon": run.daemon,
        "routing_binary": run.routing_binary,
        "mission_finished": finished or run.finished_at_s is not None,
        "mission_finished_at_s": run.finished_at_s,
        "route_points_reached": f"{run.route_points_reached}/{len(scn.agent.finish_points())}",
        "agent_final_distance_to_start_m": back,
        "agent_back_at_start": back <= BACK_AT_START_M,
        # the Brain's, in the status under "brain" (the top level has none)
        "outbound_end": (((poller.latest(run.agent) or {}).get("brain") or {}).get("outbound_end")
                         if poller is not None else None),
        "route_fraction": tm["route_fraction"],
        "packets_lost_by_reason": {},
        **_testbed_figures(run, wall, exits),
    }


def _testbed_figures(run: TestbedRun, wall_s: float,
                     exits: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """The testbed's own metrics: the logger's summary, the real-time loop's rates over
    ``wall_s`` (s), the faults, crashes and exits, the status polls that failed."""
    acc = run.acc
    return {
        "logger": run.summary or {},
        "physics_rate_hz": acc.physics_steps / wall_s if wall_s > 0 else 0.0,
        "max_physics_step_s": acc.max_step_s,
        "link_check_rate_hz": acc.link_checks / wall_s if wall_s > 0 else 0.0,
        "link_updates": run.emu.updates if run.emu is not None else 0,
        "faults": acc.faults_done,
        "crashes": [f"{name}: exit {e.returncode}" + (f" after signal {e.sent_signal}"
                                                     if e.sent_signal else " unasked")
                    for name, e in run.unexpected_exits],
        "process_exits": exits,
        "status_failures": dict(run.poller.failures) if run.poller is not None else {},
    }


def write_run_report(run: TestbedRun, metrics: dict[str, Any], out: Path, plots: bool = True) -> Path:
    """The simulator's report (metrics, trace, telemetry, plots) plus ``loss/`` (the
    logger's report), ``logs/`` (every process's log and the configurations),
    ``recordings/`` (every daemon's) and ``recorded/``: ``manetd report`` of them
    and the logger's database, whose metrics are also ``metrics.json``'s
    ``from_recordings``."""
    from manetd.sim.plots import LinkRanges
    from manetd.sim.report import write_report_dir

    loss = run.loss if run.loss is not None else mission_loss(run.db, None, run.mission_s)
    assert run.world is not None
    recorded = run.work / "recorded"
    metrics = {**metrics, "from_recordings": _report_recordings(run, recorded, plots)}

    def extra(d: Path) -> None:
        if (run.work / "loss").is_dir():
            shutil.copytree(run.work / "loss", d / "loss")
        run.copy_logs(d / "logs")
        for name, src in (("recordings", run.work / "recordings"), ("recorded", recorded)):
            if src.is_dir():
                shutil.copytree(src, d / name)

    return write_report_dir(out, metrics, run.trace, loss.telemetry, run.world.world.walls,
                            loss.lost_per_s,
                            f"{run.scn.name} (testbed)", plots=plots, extra=extra,
                            ranges=LinkRanges.of(run.loaded.brain_params))


def _report_recordings(run: TestbedRun, out: Path, plots: bool) -> dict[str, Any]:
    """``manetd report`` of the daemons' recordings and the logger's database into
    ``out``; its metrics, or ``{"error": why}`` (the testbed's report goes on)."""
    from manetd.recording.reader import RecordingError, read_recordings
    from manetd.telemetry.mission_report import ReportError, write_mission_report

    assert run.world is not None
    try:
        recs = list(read_recordings([run.work / "recordings"]))
        return write_mission_report(recs, out, run.db if run.db.exists() else None,
                                    run.world.world.walls, f"{run.scn.name} (recorded)",
                                    plots=plots)
    except (RecordingError, ReportError) as exc:
        return {"error": str(exc)}
