"""``tools/testbed SCENARIO --out DIR [--seed N]`` and ``tools/testbed --cleanup``.

Runs a scenario (the simulator's format) in network namespaces with its real
routing daemon (``routing.daemon``: olsrd or babeld; ``--daemon`` overrides),
the real daemon on every node and the telemetry logger, in real time; writes the
same report as ``manetd sim`` plus ``loss/`` (the logger's packet-loss report) and
``logs/``. Needs root. Ctrl-C or SIGTERM tears everything down; ``--cleanup``
removes what an interrupted run left (from its run record, never by name).

Exit status: 0 the run finished and its report is written; 1 the run failed (the
logs are kept in ``DIR.failed-logs``); 2 bad arguments or scenario; 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from manetd.cli_common import add_version, plots_available
from manetd.testbed.netns import TestbedError, cleanup_leftovers
from manetd.testbed.teardown import install_signal_teardown
from manetd.yamlconf import ConfigError

if TYPE_CHECKING:
    from manetd.testbed.run import TestbedRun

HELP_DESCRIPTION = """\
Run a scenario in network namespaces on this machine (needs root): every node is a
namespace running the real routing daemon (olsrd or babeld) and the real manetd
daemon, links are emulated from the scenario's radio model, in real time. The
report directory is the same as manetd sim's, plus the packet-loss report (loss/)
and every process's log (logs/)."""

HELP_EPILOG = """\
examples:
  sudo tools/testbed configs/scenarios/testbed_short.yaml --out tb-report
  sudo tools/testbed --cleanup      # remove what an interrupted run left

exit status: 0 report written, 1 the run failed (logs kept in DIR.failed-logs),
2 bad arguments or scenario, 130 interrupted."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="testbed", description=HELP_DESCRIPTION, epilog=HELP_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", help="scenario file (YAML), e.g. configs/scenarios/corridor.yaml")
    p.add_argument("--out", help="report directory (replaced if it exists)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--duration", type=float, default=None, help="mission time limit (s)")
    p.add_argument("--hello-interval", type=float, default=None, metavar="S",
                   help="the routing daemon's hello interval (s) instead of the scenario's "
                        "routing.hello_interval_s")
    p.add_argument("--daemon", choices=("olsrd", "babeld"), default=None,
                   help="routing daemon instead of the scenario's routing.daemon")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--state-dir", type=Path, default=None,
                   help="where run records are kept (default /run/manetd-testbed)")
    p.add_argument("--cleanup", action="store_true",
                   help="tear down what interrupted runs left (from their records) and exit")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    add_version(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from manetd.testbed.run import TestbedRun
    from manetd.testbed.run_options import DEFAULT_STATE_DIR, RunOptions

    args = build_parser().parse_args(argv)
    state_dir = args.state_dir or DEFAULT_STATE_DIR
    if os.geteuid() != 0:
        print("testbed: needs root (network namespaces, nftables)", file=sys.stderr)
        return 2
    if args.cleanup:
        done = cleanup_leftovers(state_dir)
        print(f"testbed: removed {len(done)} namespace(s)"
              + (f": {', '.join(done)}" if done else ""))
        return 0
    if not args.scenario or not args.out:
        print("testbed: give SCENARIO and --out DIR (or --cleanup)", file=sys.stderr)
        return 2
    from manetd.sim.cli import ProgressBar, summary_table
    from manetd.sim.scenario import load_scenario

    try:
        loaded = load_scenario(args.scenario)
        if args.seed is not None and args.seed < 0:
            raise ConfigError("--seed", "", f"must be >= 0, got {args.seed}")
        if args.hello_interval is not None and not 0.05 <= args.hello_interval <= 10:
            raise ConfigError("--hello-interval", "", f"must be in 0.05..10 s, got {args.hello_interval}")
        if args.duration is not None and not args.duration > 0:
            raise ConfigError("--duration", "", f"must be > 0 s, got {args.duration}")
    except ConfigError as exc:
        print(f"testbed: bad scenario: {exc}", file=sys.stderr)
        return 2
    bar = None if args.quiet else ProgressBar(sys.stderr)
    opts = RunOptions(duration_s=args.duration, state_dir=state_dir, progress=bar,
                      hello_interval_s=args.hello_interval, daemon=args.daemon)
    out = Path(args.out)
    restore = install_signal_teardown()
    run = TestbedRun(loaded, seed=args.seed, options=opts)
    try:
        run.start()
        run.run_mission()
        metrics = run.finish()
        _write_report(run, metrics, out, not args.no_plots and plots_available("testbed"))
    except KeyboardInterrupt:
        print("testbed: interrupted, tearing down", file=sys.stderr)
        _keep_logs(run, out)
        return 130
    except (TestbedError, OSError) as exc:
        print(f"testbed: run failed: {exc}", file=sys.stderr)
        _keep_logs(run, out)
        return 1
    finally:
        problems = run.close()
        restore()
        if problems:
            print(f"testbed: teardown problems: {problems}", file=sys.stderr)
    print(summary_table(metrics))
    for c in metrics["crashes"]:
        print(f"CRASH: {c}")
    print(f"report: {out}/ (metrics.json, trace.npz, telemetry.npz, plots, loss/, logs/)")
    return 0 if not metrics["crashes"] else 1


def _write_report(run: TestbedRun, metrics: dict[str, Any], out: Path, plots: bool) -> None:
    """The run's report into ``out``. Whatever it trips on (an exception of any kind),
    the mission's data outlives it, kept beside ``out``: TestbedError saying where."""
    try:
        run.write_report(metrics, out, plots=plots)
    except Exception as exc:
        kept = run.keep_data(out.with_name(out.name + ".failed-logs"), metrics)
        raise TestbedError(f"report failed ({type(exc).__name__}: {exc}); the run's metrics, logs, "
                           f"recordings and database are in {kept} (manetd report {kept}/recordings "
                           f"--loss-db {kept}/loss.sqlite --out DIR rebuilds the recorded part)") from exc


def _keep_logs(run: object, out: Path) -> None:
    from manetd.testbed.run import TestbedRun

    if isinstance(run, TestbedRun):
        try:
            dest = run.copy_logs(out.with_name(out.name + ".failed-logs"))
            print(f"testbed: logs in {dest}", file=sys.stderr)
        except OSError:
            pass


if __name__ == "__main__":
    sys.exit(main())
