"""``manetd report RECORDINGS... [--loss-db DB] --out DIR``: the simulator's report
(``metrics.json``, ``trace.npz``, ``telemetry.npz``, plots) of a real mission, from
the nodes' recordings (files, or folders of ``*.mcap``) and the base logger's
database (:mod:`manetd.telemetry.mission_report`).

Exit status: 0 report written (a recording cut short or damaged is named on stderr
and read up to the damage); 1 a file is not a recording, or the recordings make no
mission (the message says why); 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from manetd.cli_common import plots_available


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recordings", nargs="+", metavar="RECORDING",
                        help="the nodes' recording files (.mcap), or folders of them")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="report directory (replaced if it exists)")
    parser.add_argument("--loss-db", metavar="DB", type=Path,
                        help="the base's packet-loss database (manet-lossd --db)")
    parser.add_argument("--map", metavar="FILE", help="map file whose walls the plots draw")
    parser.add_argument("--name", default="recorded mission", help="the mission's name in the report")
    parser.add_argument("--period", type=float, default=0.1, metavar="S",
                        help="the trace's time step (s, default 0.1)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")


def _say(message: str) -> None:
    print(f"manetd report: {message}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from manetd.recording.reader import RecordingError, expand, read_recording
    from manetd.telemetry.mission_report import ReportError, write_mission_report

    if not (math.isfinite(args.period) and 0.01 <= args.period <= 60.0):
        _say(f"--period {args.period}: give 0.01 to 60 s")
        return 2
    files = expand(args.recordings)
    if not files:
        _say("no recording files in " + " ".join(args.recordings))
        return 1
    recordings = []
    try:
        for f in files:
            rec = read_recording(f)
            if rec.damage is not None:
                _say(rec.damage)
            recordings.append(rec)
    except RecordingError as exc:
        _say(str(exc))
        return 1
    walls = None
    if args.map:
        from manetd.worldmap import load_map
        from manetd.yamlconf import ConfigError

        try:
            walls = load_map(args.map).walls
        except (ConfigError, OSError, ValueError) as exc:
            _say(f"--map: {exc}")
            return 1
    from manetd.telemetry.analysis import AnalysisError
    from manetd.telemetry.store_errors import StoreError

    plots = not args.no_plots and plots_available("manetd report")
    try:
        metrics = write_mission_report(recordings, Path(args.out), args.loss_db, walls, args.name,
                                       args.period, plots=plots)
    except (ReportError, StoreError, AnalysisError) as exc:
        _say(f"--loss-db {exc}" if not isinstance(exc, ReportError) else str(exc))
        return 1
    if args.json:
        print(json.dumps(metrics, indent=2, default=str))
    else:
        nodes = sorted({r.node for r in recordings})
        loss = metrics.get("loss_ratio")
        print(f"{len(recordings)} recordings of {', '.join(nodes)}: {metrics['sim_time_s']:.1f} s, "
              f"agent reached {metrics['max_agent_distance_m'] or 0:.1f} m from the base"
              + (f", loss {loss:.2%}" if loss is not None else "") + f"; report in {args.out}")
    return 0
