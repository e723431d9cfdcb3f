"""The report directory of a run: ``metrics.json``, ``trace.npz``, ``telemetry.npz``
and the PNG plots (with the EKF also ``localization.npz``, every localized node's
track, and ``localization.png``; of a simulated run, :func:`write_report`, or of any run's parts,
:func:`write_report_dir`, e.g. the namespace testbed's), written into a temporary
sibling directory and renamed into place, so a failed run never leaves a
half-written report.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.localization import TRACK_COLUMNS
from manetd.sim.plot_files import write_localization_plot, write_plots
from manetd.sim.plots import LinkRanges
from manetd.sim.runner import Simulation
from manetd.sim.trace import Trace

METRIC_KEYS = ("max_agent_distance_m", "packets_sent", "packets_lost", "loss_ratio",
               "longest_outage_s", "connected_fraction", "collisions", "min_clearance_m",
               "help_requests", "sim_time_s", "wall_time_s", "realtime_factor", "seed", "scenario")
"""Keys of ``metrics.json`` that are a contract (more may follow them)."""

LOCALIZATION_KEYS = ("position_rmse_m", "position_max_m", "heading_rmse_rad",
                     "dead_reckoning_final_m")
"""Keys of every node's entry under ``metrics.json``'s ``localization`` (runs with
``odometry.pose_source: ekf``) that are a contract."""


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    return v


def write_report(sim: Simulation, metrics: dict[str, Any], out: Path, plots: bool = True) -> Path:
    """Write the report of a finished run into ``out`` (replacing an older one)."""
    tel = sim.telemetry
    telemetry = {"send_s": np.asarray(tel.send_s), "hops": np.asarray(tel.hops, dtype=np.int16),
                 "reason": np.asarray(tel.reason, dtype=np.int8)}
    extra = None
    if sim.localizers:
        tracks = {sim.ids[i]: loc.track() for i, loc in sim.localizers.items()}

        def extra(d: Path) -> None:
            np.savez_compressed(d / "localization.npz",
                                columns=np.asarray(TRACK_COLUMNS),
                                **tracks)  # type: ignore[arg-type]
            if plots:
                write_localization_plot(d, tracks, sim.world.walls, sim.scenario.name)

    return write_report_dir(out, metrics, sim.trace, telemetry, sim.world.walls,
                            tel.lost_per_second(sim.tick * sim.scenario.tick_s), sim.scenario.name,
                            plots=plots, extra=extra, ranges=LinkRanges.of(sim.loaded.brain_params))


def write_report_dir(out: Path, metrics: dict[str, Any], trace: Trace,
                     telemetry: Mapping[str, npt.NDArray[Any]], walls: FloatArray,
                     lost_per_s: npt.NDArray[np.int64], title: str, plots: bool = True,
                     extra: Callable[[Path], None] | None = None,
                     ranges: LinkRanges | None = None) -> Path:
    """Write a report into ``out`` from its parts (a simulated run or a testbed run):
    ``metrics.json``, ``trace.npz``, ``telemetry.npz`` (the arrays of ``telemetry``),
    the plots from the trace, ``walls`` and the packets lost per second (``ranges``:
    the ``r_max`` and hold lengths the plots draw); ``extra(dir)`` adds files before
    the directory is renamed into place."""
    out = Path(out)
    parent = out.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a report is not
    try:
        (tmp / "metrics.json").write_text(json.dumps(_jsonable(metrics), indent=2) + "\n",
                                          encoding="utf-8")
        trace.save(tmp / "trace.npz")
        np.savez_compressed(tmp / "telemetry.npz", **telemetry)  # type: ignore[arg-type]
        if plots:
            write_plots(tmp, trace.arrays(), walls, lost_per_s, title, ranges=ranges)
        if extra is not None:
            extra(tmp)
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=parent))
            out.rename(old / out.name)
        tmp.rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
