"""``manet-loss``: reports from a logger database.

``manet-loss report DB --out DIR [--run ID] [--clocks auto|synced|unsynced] [--base X,Y]
[--distance-bin M]`` writes, for each run (or the one chosen): ``<run>-summary.json``,
``<run>-loss.png`` (packets lost per second against time, as in the seed paper's
figure), ``<run>-loss_per_second.csv``, ``<run>-loss_by_distance.png`` and ``.csv``
(loss against the agent's distance from the base at ``--base``, in bins of
``--distance-bin`` m: the pose every datagram carries), ``<run>-loss_by_hops.png``
and ``.csv`` (loss against the hop count of the route, from each datagram's IP TTL;
a database written before the logger stored hop counts says "hop count unknown")
and ``<run>-packets.csv`` (every stored row), plus ``summary.csv`` (one line per
run), ``rejects.json`` (rejected datagrams by reason, and ``hops_refused``: stored
packets whose TTL gave no hop count), and prints the summaries with a table of loss
per hop count.

What a database holds never stops the report: a run whose rows cannot be analysed
(a sequence number outside ``[0, 2**62)``, a value that is not an integer) is
reported as bad, with the reason, on stderr, in its ``<run>-summary.json`` and in
the ``problem`` column of ``summary.csv``, and the report goes on with the other
runs. A run whose time axis is implausible (forged send times or sequence
numbers) gets its summary but no per-second series or PNG, and says why the same
way. The exit status is 0 once the report is written, 1 when it cannot be (no
database, no such run, an unwritable ``--out``).
``manet-loss runs DB`` lists the runs. Definitions: :mod:`manetd.telemetry.analysis`.

The database is opened read-only, so a report can be made while the logger runs.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from manetd.cli_common import add_version, plots_available
from manetd.telemetry.analysis import (
    AnalysisError,
    DistanceBins,
    HopBins,
    LossSeries,
    RunSummary,
    loss_by_distance,
    loss_by_hops,
    loss_series,
    summarise,
)
from manetd.telemetry.loss_plots import plot_loss, plot_loss_by_distance, plot_loss_by_hops
from manetd.telemetry.store import PacketStore, RunRows
from manetd.telemetry.store_errors import StoreError
from manetd.telemetry.wire import parse_run_id, run_id_hex

SUMMARY_FIELDS = [f.name for f in dataclasses.fields(RunSummary)]
CSV_FIELDS = [*SUMMARY_FIELDS, "problem"]
"""``summary.csv`` columns: the summary's, then what was wrong with the run (or empty)."""
def summarise_run(store: PacketStore, rows: RunRows, clocks: bool | None) -> RunSummary:
    """The summary of one run read from ``store``."""
    return summarise(rows.run_id, rows.seq, rows.send_ns, rows.recv_ns, rows.flags,
                     logger_synced=store.run_logger_synced(rows.run_id), clocks=clocks)


def format_summary(s: RunSummary) -> str:
    """A few human lines for one run."""
    lines = [
        f"run {run_id_hex(s.run_id)}: {s.duration_s:.1f} s at {1 / s.period_s if s.period_s else 0:.4g} Hz",
        f"  sent {s.sent}  received {s.received}  lost {s.lost}  loss ratio {s.loss_ratio:.4%}",
        f"  duplicates {s.duplicates}  reordered {s.reordered}  longest outage {s.longest_outage_s:.3f} s"
        f"  with pose {s.with_pose}",
    ]
    if s.clocks_synced and s.latency_p50_s is not None:
        lines.append(f"  one-way latency (clocks synced): p50 {s.latency_p50_s * 1e3:.3f} ms"
                     f"  p90 {(s.latency_p90_s or 0) * 1e3:.3f} ms  p99 {(s.latency_p99_s or 0) * 1e3:.3f} ms"
                     f"  max {(s.latency_max_s or 0) * 1e3:.3f} ms")
    else:
        lines.append("  one-way latency: not quoted (clocks not known to be synced)")
    return "\n".join(lines)


def format_hops(bins: HopBins) -> str:
    """The loss per hop count as a few lines of a table."""
    lines = ["  hops      sent  received      lost    loss"]
    for k in range(len(bins.hops)):
        if bins.sent[k]:
            lines.append(f"  {int(bins.hops[k]):4d} {int(bins.sent[k]):9d} {int(bins.received[k]):9d} "
                         f"{int(bins.lost[k]):9d} {bins.loss_ratio[k]:7.2%}")
    return "\n".join(lines)


def write_hops_csv(bins: HopBins, path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["hops", "sent", "received", "lost", "loss_ratio"])
        for k in range(len(bins.hops)):
            r = bins.loss_ratio[k]
            w.writerow([int(bins.hops[k]), int(bins.sent[k]), int(bins.received[k]), int(bins.lost[k]),
                        "" if r != r else f"{r:.6f}"])


def write_distance_csv(bins: DistanceBins, path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["from_m", "to_m", "sent", "received", "lost", "loss_ratio"])
        for k in range(len(bins.sent)):
            r = bins.loss_ratio[k]
            w.writerow([f"{bins.edges_m[k]:g}", f"{bins.edges_m[k + 1]:g}", int(bins.sent[k]),
                        int(bins.received[k]), int(bins.lost[k]), "" if r != r else f"{r:.6f}"])


def write_series_csv(series: LossSeries, path: Path) -> None:
    table = np.column_stack((series.t_s, series.sent, series.received, series.lost))
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "sent", "received", "lost"])
        w.writerows(table.tolist())


def write_packets_csv(store: PacketStore, run_id: int, path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row_id", "session_id", "seq", "send_ns", "recv_ns", "flags", "x_m", "y_m",
                    "theta_rad", "size_b", "src", "hops"])
        for row in store.iter_packets(run_id):
            w.writerow(["" if v is None else v for v in row])


def _stderr(message: str) -> None:
    print(f"manet-loss: {message}", file=sys.stderr)


def report(db: str, out: Path, run: int | None = None, clocks: bool | None = None,
           plot: bool = True, warn: Callable[[str], None] = _stderr,
           base_xy_m: tuple[float, float] = (0.0, 0.0), distance_bin_m: float = 2.0,
           hop_tables: dict[int, str] | None = None) -> list[RunSummary]:
    """Write the report files for ``db`` into ``out``; returns the summaries of the
    runs that have one. A bad run, or one whose time axis cannot be drawn, gets a
    ``warn`` message and its reason in the files (see the module docstring); so does
    one whose loss cannot be put against the distance from the base at ``base_xy_m``
    (m; in bins of ``distance_bin_m``), in the summary's ``distance_problem``, or
    against hop count, in ``hops_problem`` (hop counts unknown is said there, not
    warned). ``hop_tables`` (optional) receives per run the loss per hop count as
    text (:func:`format_hops`), or why there is none."""
    out.mkdir(parents=True, exist_ok=True)
    summaries: list[RunSummary] = []
    table: list[dict[str, object]] = []
    with PacketStore.open_readonly(db) as store:
        infos = {r.run_id: r for r in store.runs()}
        run_ids = list(infos)
        if run is not None:
            if run not in run_ids:
                raise StoreError(f"{db}: no run {run_id_hex(run)} (runs: "
                                 f"{', '.join(run_id_hex(r) for r in run_ids) or 'none'})")
            run_ids = [run]
        for rid in run_ids:
            row, s = _report_run(store, rid, infos[rid].rows, out, clocks, plot, warn,
                                 base_xy_m, distance_bin_m, hop_tables)
            table.append(row)
            if s is not None:
                summaries.append(s)
        rejects = store.reject_counts()
    with (out / "summary.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_FIELDS)
        for row in table:
            w.writerow(["" if row.get(k) is None else row[k] for k in CSV_FIELDS])
    (out / "rejects.json").write_text(json.dumps(rejects, indent=2) + "\n")
    return summaries


def _report_run(store: PacketStore, rid: int, stored_rows: int, out: Path, clocks: bool | None,
                plot: bool, warn: Callable[[str], None], base_xy_m: tuple[float, float],
                distance_bin_m: float, hop_tables: dict[int, str] | None,
                ) -> tuple[dict[str, object], RunSummary | None]:
    """Run ``rid``'s files (``stored_rows`` rows in the database) in ``out``: its
    ``summary.csv`` row and its summary (None for a bad run); see :func:`report`."""
    stem = run_id_hex(rid)
    try:
        write_packets_csv(store, rid, out / f"{stem}-packets.csv")
        rows = store.run_rows(rid)
        s = summarise_run(store, rows, clocks)
    except (AnalysisError, StoreError) as exc:
        problem = f"bad run, no summary: {exc}"
        warn(f"run {stem}: {problem}")
        (out / f"{stem}-summary.json").write_text(json.dumps(
            {"run_id": stem, "rows": stored_rows, "problem": problem}, indent=2) + "\n")
        return {"run_id": stem, "rows": stored_rows, "problem": problem}, None
    problem = _write_series(rows, s, out / stem, plot)
    if problem:
        warn(f"run {stem}: {problem}")
    far = _write_distance(store, rows, s, out / stem, plot, base_xy_m, distance_bin_m)
    if far:
        warn(f"run {stem}: {far}")
    hops, hop_text = _write_hops(store, rows, s, out / stem, plot)
    if hops and store.has_hops:
        warn(f"run {stem}: {hops}")
    if hop_tables is not None:
        hop_tables[rid] = hop_text
    d = dataclasses.asdict(s)
    (out / f"{stem}-summary.json").write_text(
        json.dumps({**d, "run_id": stem, "problem": problem or None,
                    "base_xy_m": list(base_xy_m), "distance_problem": far or None,
                    "hops_problem": hops or None}, indent=2) + "\n")
    return {**d, "run_id": stem, "problem": problem}, s


def _write_series(rows: RunRows, s: RunSummary, stem: Path, plot: bool) -> str:
    """The run's per-second CSV and PNG (``stem`` + suffix); what kept them from
    being written, or ``""``."""
    try:
        series = loss_series(rows.seq, rows.send_ns)
    except AnalysisError as exc:
        return f"no loss-per-second series or PNG: {exc}"
    write_series_csv(series, stem.with_name(f"{stem.name}-loss_per_second.csv"))
    if plot:
        plot_loss(series, s, stem.with_name(f"{stem.name}-loss.png"))
    return ""


def _write_distance(store: PacketStore, rows: RunRows, s: RunSummary, stem: Path, plot: bool,
                    base_xy_m: tuple[float, float], bin_m: float) -> str:
    """The run's loss-by-distance CSV and PNG; what kept them from being written, or ``""``."""
    try:
        x, y = store.run_positions(rows.run_id)
        bins = loss_by_distance(rows.seq, rows.send_ns, rows.flags, x, y, base_xy_m, bin_m)
    except (AnalysisError, StoreError) as exc:
        return f"no loss by distance: {exc}"
    write_distance_csv(bins, stem.with_name(f"{stem.name}-loss_by_distance.csv"))
    if plot:
        plot_loss_by_distance(bins, s, base_xy_m, stem.with_name(f"{stem.name}-loss_by_distance.png"))
    return ""


def _write_hops(store: PacketStore, rows: RunRows, s: RunSummary, stem: Path,
                plot: bool) -> tuple[str, str]:
    """The run's loss-by-hops CSV and PNG; what kept them from being written (or
    ``""``), and the table's text (or that reason)."""
    hops = store.run_hops(rows.run_id)
    if hops is None:
        why = ("hop count unknown: the database was written before the logger stored hop "
               "counts (schema 1)")
        return why, f"  loss by hop count: {why}"
    try:
        bins = loss_by_hops(rows.seq, rows.send_ns, hops)
    except AnalysisError as exc:
        why = f"no loss by hop count: {exc}"
        return why, f"  loss by hop count: {why}"
    write_hops_csv(bins, stem.with_name(f"{stem.name}-loss_by_hops.csv"))
    if plot:
        plot_loss_by_hops(bins, s, stem.with_name(f"{stem.name}-loss_by_hops.png"))
    return "", "  loss by hop count:\n" + format_hops(bins)


def _point(text: str) -> tuple[float, float]:
    """``X,Y`` (m) for ``--base``."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give X,Y in metres, e.g. 1.3,-1.5") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"{text!r}: X and Y must be finite")
    return x, y


def _bin(text: str) -> float:
    """A bin width (m) for ``--distance-bin``: finite, in (0, 1000]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a number of metres") from None
    if not (math.isfinite(v) and 0.0 < v <= 1000.0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be above 0 and at most 1000 m")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="manet-loss", description="Reports from a manet-lossd database.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    r = sub.add_parser("report", help="summary, loss-per-second PNG and CSV export")
    r.add_argument("db", help="the logger's SQLite database")
    r.add_argument("--out", required=True, type=Path, help="output directory (created)")
    r.add_argument("--run", default=None, help="only this run id (hex, as printed)")
    r.add_argument("--clocks", default="auto", choices=("auto", "synced", "unsynced"),
                   help="quote latency: auto = when sender and logger both report synced clocks")
    r.add_argument("--base", type=_point, default=(0.0, 0.0), metavar="X,Y",
                   help="the base's position (m, the map frame of the agent's pose) for loss "
                        "against distance (default 0,0: configs/base.yaml's initial_pose)")
    r.add_argument("--distance-bin", type=_bin, default=2.0, metavar="M",
                   help="width of the distance bins (m, default 2)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    ls = sub.add_parser("runs", help="list the runs in a database")
    ls.add_argument("db")
    ls.add_argument("--json", action="store_true",
                    help="print a JSON list instead: per run its id (hex), rows and span_s")
    add_version(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "runs":
            with PacketStore.open_readonly(args.db) as store:
                runs = [{"run": run_id_hex(i.run_id), "rows": i.rows,
                         "span_s": (i.last_recv_ns - i.first_recv_ns) / 1e9} for i in store.runs()]
            if args.json:
                print(json.dumps(runs, indent=2))
            for r in runs if not args.json else []:
                print(f"{r['run']}  rows {r['rows']}  {r['span_s']:.1f} s")
            return 0
        run = parse_run_id(args.run) if args.run is not None else None
        clocks = {"auto": None, "synced": True, "unsynced": False}[args.clocks]
        plot = not args.no_plots and plots_available("manet-loss")
        tables: dict[int, str] = {}
        summaries = report(args.db, args.out, run=run, clocks=clocks, plot=plot,
                           base_xy_m=args.base, distance_bin_m=args.distance_bin, hop_tables=tables)
    except (StoreError, ValueError, OSError) as exc:
        print(f"manet-loss: error: {exc}", file=sys.stderr)
        return 1
    for s in summaries:
        print(format_summary(s))
        if s.run_id in tables:
            print(tables[s.run_id])
    if not summaries:
        print(f"manet-loss: {args.db} holds no runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
