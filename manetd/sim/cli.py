"""``manetd sim SCENARIO --out DIR [--seed N]``: run a mission in the simulator.

Shows progress on stderr from the start (a bar on a terminal, else a line every
10 % and at least every 5 s), prints a summary table, and writes the report
directory (``metrics.json``, ``trace.npz``, ``telemetry.npz``, PNG plots; with
``odometry.pose_source: ekf`` also ``localization.npz`` and ``localization.png``, and
the summary lists every localized node's EKF and dead-reckoning errors). A bad
scenario, an out-of-range ``--duration`` or ``--seed`` (named as the flag) or a run
whose memory estimate (:mod:`manetd.sim.budget`) is above the machine's available
memory prints an error naming the file, the key and what is wrong, and exits
with status 2 without touching ``DIR``.

``--seeds LIST [--jobs N | --scheduler ADDRESS]`` runs a sweep instead
(:mod:`manetd.sim.sweep`): every seed its own run, ``DIR/seed-N/`` each, and the
aggregate table (``DIR/sweep.md``, printed).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from manetd.cli_common import plots_available
from manetd.yamlconf import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario file (YAML), e.g. configs/scenarios/corridor.yaml")
    parser.add_argument("--out", required=True, help="report directory (replaced if it exists; "
                        "with --seeds: holds seed-N/, sweep.json and sweep.md)")
    seed = parser.add_mutually_exclusive_group()
    seed.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    seed.add_argument("--seeds", default=None, metavar="LIST",
                      help="a sweep: every seed of LIST (1-20, 1,3,5 or 1-3,7), each its own run, "
                           "then a table of every figure's median, min, max and targets met")
    parser.add_argument("--jobs", type=int, default=None,
                        help="with --seeds: parallel processes on this machine (default 1: here, "
                             "one after the other)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="with --seeds: run each seed as one task of the Dask distributed "
                             "scheduler at ADDRESS (tcp://HOST:8786; extra 'dask')")
    parser.add_argument("--brain", action="append", default=[], metavar="KEY=VALUE",
                        help="a manetd.mission.params.BrainParams field on top of the scenario's "
                             "brain: (repeatable; VALUE as YAML), e.g. link_awareness=distance")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time (s) instead of the scenario's duration_s")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def parse_brain(items: list[str]) -> dict[str, Any]:
    """``--brain KEY=VALUE`` items as a mapping (VALUE parsed as YAML: 3, 0.5, true,
    distance). Raises ConfigError naming the item without ``=`` or with a bad value."""
    from manetd.yamlconf import parse_yaml

    out: dict[str, Any] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError("--brain", item, "is not KEY=VALUE", "e.g. --brain link_awareness=distance")
        out[key.strip()] = parse_yaml(value, f"--brain {key.strip()}")
    return out


class ProgressBar:
    """Progress of a run on ``stream``: a one-line bar on a terminal, else plain lines.

    Called as ``bar(now_s, total_s)`` (simulated s; negative during the routing
    warm-up) as often as the runner likes: a terminal is redrawn at most every
    ``redraw_s`` of wall time, plain lines come every 10 % of the run and at least
    every ``line_every_s`` of wall time, the first one on the first call.
    """

    def __init__(self, stream: TextIO, width: int = 40, clock: Callable[[], float] = time.monotonic,
                 redraw_s: float = 0.1, line_every_s: float = 5.0) -> None:
        self.stream = stream
        self.width = width
        self.tty = stream.isatty()
        self.clock = clock
        self.redraw_s = redraw_s
        self.line_every_s = line_every_s
        self._last_decile = -1
        self._last_s = -math.inf
        self._done = False

    def __call__(self, now_s: float, total_s: float) -> None:
        if self._done:
            return
        frac = max(0.0, min(1.0, now_s / total_s)) if total_s > 0 else 1.0
        wall = self.clock()
        self._done = frac >= 1.0
        dec = int(frac * 10)
        due = wall - self._last_s >= (self.redraw_s if self.tty else self.line_every_s)
        if not (due or self._done or (not self.tty and dec != self._last_decile)):
            return
        self._last_s = wall
        self._last_decile = dec
        what = f"warm-up {now_s:.1f} s" if now_s < 0 else f"{now_s:.1f}/{total_s:.0f} s"
        if self.tty:
            n = int(frac * self.width)
            self.stream.write(f"\r[{'#' * n}{'.' * (self.width - n)}] {frac * 100:5.1f}% {what:>14}")
            if self._done:
                self.stream.write("\n")
        else:
            self.stream.write(f"sim: {frac * 100:3.0f}% ({what})\n")
        self.stream.flush()


def summary_table(m: dict[str, Any]) -> str:
    """The terminal summary of a run's metrics."""
    rows = [
        ("scenario", f"{m['scenario']} (seed {m['seed']})"),
        ("max agent distance from base", f"{m['max_agent_distance_m']:.1f} m"),
        ("agent back at start", f"{m['agent_back_at_start']} "
                                f"({m['agent_final_distance_to_start_m']:.2f} m from it)"),
        ("telemetry sent / lost", f"{m['packets_sent']} / {m['packets_lost']}"),
        ("loss ratio", f"{m['loss_ratio'] * 100:.2f} %"),
        ("  lost by reason", ", ".join(f"{k} {v}" for k, v in m["packets_lost_by_reason"].items())),
        ("longest outage", f"{m['longest_outage_s']:.1f} s"),
        ("connected fraction", f"{m['connected_fraction'] * 100:.1f} %"),
        ("agent route fraction", f"{m['route_fraction'] * 100:.1f} %"),
        ("collisions", str(m["collisions"])),
        ("min clearance", f"{m['min_clearance_m']:.3f} m"),
        ("help requests", str(m["help_requests"])),
        ("simulated / wall time", f"{m['sim_time_s']:.0f} s / {m['wall_time_s']:.1f} s"),
        ("realtime factor", f"{m['realtime_factor']:.0f} x"),
    ]
    loc = m.get("localization")
    if loc:
        rows.append(("localization (EKF)", "position RMSE / max, heading RMSE; dead reckoning "
                                           "final error"))
        for nid, f in loc.items():
            rows.append((f"  {nid}", f"{_num(f['position_rmse_m'], 3)} / "
                                     f"{_num(f['position_max_m'], 3)} m, "
                                     f"{_num(f['heading_rmse_deg'], 2)} deg; "
                                     f"{_num(f['dead_reckoning_final_m'], 2)} m"))
    w = max(len(k) for k, _ in rows)
    line = "-" * (w + 2 + max(len(v) for _, v in rows))
    return "\n".join([line, *(f"{k.ljust(w)}  {v}" for k, v in rows), line])


def _num(v: Any, digits: int) -> str:
    """``v`` with ``digits`` decimals, ``n/a`` for nan or None (no samples)."""
    if v is None or v != v:
        return "n/a"
    return f"{v:.{digits}f}"


def run(args: argparse.Namespace) -> int:
    from manetd.sim.budget import available_memory_bytes, memory_problem
    from manetd.sim.report import write_report
    from manetd.sim.runner import Simulation
    from manetd.sim.scenario import load_scenario, with_overrides

    if args.seeds is None and (args.jobs is not None or args.scheduler is not None):
        print("manetd sim: --jobs and --scheduler go with --seeds (a sweep)", file=sys.stderr)
        return 2
    try:
        loaded = with_overrides(load_scenario(args.scenario), args.duration, args.seed,
                                parse_brain(args.brain))
        scn = loaded.scenario
        problem = memory_problem(scn, loaded.world_map.walls.shape[0], available_memory_bytes())
        if problem is not None:
            raise ConfigError(loaded.source, "", problem, "simulate fewer robots, a shorter "
                              "duration_s or a longer trace_period_s")
    except ConfigError as exc:
        print(f"manetd sim: bad scenario: {exc}", file=sys.stderr)
        return 2
    plots = not args.no_plots and plots_available("manetd sim")
    if args.seeds is not None:
        return run_sweep(args, loaded, plots)
    bar = None if args.quiet else ProgressBar(sys.stderr)
    if bar is not None:
        print(f"sim: {scn.name}, {len(scn.node_ids)} nodes, {scn.duration_s:g} s after "
              f"{scn.warmup_s:g} s of routing warm-up, tick {scn.tick_s:g} s; setting up",
              file=sys.stderr, flush=True)
    sim = Simulation(loaded)
    metrics = sim.run(progress=bar)
    try:
        out = write_report(sim, metrics, Path(args.out), plots=plots)
    except OSError as exc:
        print(f"manetd sim: cannot write the report to {args.out}: {exc}", file=sys.stderr)
        return 1
    print(summary_table(metrics))
    loc = ", localization.npz" if sim.localizers else ""
    print(f"report: {out}/ (metrics.json, trace.npz, telemetry.npz{loc}"
          f"{', plots' if plots else ''})")
    return 0


def run_sweep(args: argparse.Namespace, loaded: Any, plots: bool) -> int:
    """``--seeds``: every seed its own run (:mod:`manetd.sim.sweep`), the table printed."""
    from manetd.sim import sweep

    try:
        seeds = sweep.parse_seeds(args.seeds)
        jobs = sweep.check_jobs(1 if args.jobs is None else args.jobs)
        if args.scheduler is not None and args.jobs is not None:
            raise ValueError("--jobs: with --scheduler the cluster's workers run the seeds")
        runner = (sweep.dask_cluster(args.scheduler) if args.scheduler is not None
                  else sweep.in_process if jobs == 1 else sweep.local_processes(jobs))
        sweep.check_seeds(loaded, seeds)
    except (ValueError, ConfigError) as exc:
        print(f"manetd sim: {exc}", file=sys.stderr)
        return 2
    where = f"scheduler {args.scheduler}" if args.scheduler else f"{jobs} process{'es' * (jobs > 1)}"
    if not args.quiet:
        print(f"sweep: {loaded.scenario.name}, {len(seeds)} seeds on {where}", file=sys.stderr,
              flush=True)
    label = " ".join([loaded.scenario.name, *args.brain])
    try:
        outcome = sweep.sweep(loaded, seeds, Path(args.out), runner, plots=plots,
                              progress=None if args.quiet else sys.stderr, label=label)
    except OSError as exc:
        print(f"manetd sim: cannot write the sweep to {args.out}: {exc}", file=sys.stderr)
        return 1
    print(outcome.text)
    print(f"sweep: {len(seeds)} seeds in {outcome.wall_time_s:.0f} s; reports in {args.out}/seed-N/, "
          f"table in {args.out}/sweep.md")
    return 1 if outcome.failed else 0

