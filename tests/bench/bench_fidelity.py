"""Simulator against testbed: the route switch time after a cut on the three-node line
(base - relay - agent, all in range; the direct link cut by nftables), median over 10
cuts (and their range), for the simulator's routing model and for the real daemon with
the same timers:

- olsrd with the robots' ``configs/olsrd.conf`` as it is (the model takes the file's
  timers and metric, as a scenario's ``routing.daemon_config`` does), and babeld with
  ``configs/babeld.conf``'s hello interval (the model's timers from the file,
  :func:`manetd.sim.babelconf.model_fields`), each cut 40 s after the direct route
  came back (etx_ff's 32 s window and babeld's 16-hello register full again: a cut
  soon after a repair finds the link still marked by the last cut and switches sooner);
- the same with no rest (a cut soon after the repair: etx_ff's quick start and
  babeld's 16-hello register still hold the last cut);
- olsrd and babeld with ``testbed_three``'s fast timers (0.2 s hellos, 0.6 s neighbour
  hold), which the testbed templates into olsrd's configuration and babeld's hello
  interval (the model for babeld: babeld's costs with that hello interval).

Target: the medians within 1 s of each other. The testbed rows need root, olsrd and
babeld (``tools/install-sysdeps``); ``BENCH_FIDELITY_CUTS`` changes the 10 cuts,
``BENCH_FIDELITY_ROWS`` (comma-separated words, e.g. ``babeld.conf``) runs only the rows
whose names hold one. The 40 s rest rows take about 10 minutes each, the others 1-3.
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
from pathlib import Path

from tables import Table

from manetd.sim import babelconf
from manetd.sim.olsrconf import model_fields
from manetd.sim.routing_timers import RoutingTimers
from manetd.sim.scenario import load_scenario
from manetd.sim.switchtime import model_switch_times
from manetd.testbed.netns import TestbedError
from manetd.testbed.olsr import SHIPPED_CONF
from manetd.testbed.routingd import DaemonName

ROOT = Path(__file__).resolve().parents[2]
TARGET_S = 1.0


def run() -> list[Table]:
    cuts = int(os.environ.get("BENCH_FIDELITY_CUTS", "10"))
    three = load_scenario(ROOT / "configs" / "scenarios" / "testbed_three.yaml").scenario.routing
    shipped = RoutingTimers(**model_fields(SHIPPED_CONF.read_text()))
    babeld = RoutingTimers(**babelconf.model_fields((ROOT / "configs" / "babeld.conf").read_text()))
    babeld_three = RoutingTimers(**babelconf.model_fields(
        f"default type wireless hello-interval {three.hello_interval_s}\n"))
    t = Table(f"fidelity: route switch after a cut, three nodes, median of {cuts} cuts (sim / testbed)")
    cases: list[tuple[str, DaemonName, RoutingTimers, float]] = [
        ("olsrd, configs/olsrd.conf (hello 1 s, hold 6 s, etx; 40 s rest)", "olsrd", shipped, 40.0),
        ("olsrd, configs/olsrd.conf (no rest)", "olsrd", shipped, 0.0),
        ("babeld, configs/babeld.conf (hello 1 s; 40 s rest)", "babeld", babeld, 40.0),
        ("babeld, configs/babeld.conf (no rest)", "babeld", babeld, 0.0),
        ("olsrd, testbed_three (hello 0.2 s, hold 0.6 s)", "olsrd", three, 0.0),
        ("babeld, testbed_three (hello 0.2 s)", "babeld", babeld_three, 0.0),
    ]
    only = [w for w in os.environ.get("BENCH_FIDELITY_ROWS", "").split(",") if w]
    for name, daemon, timers, rest_s in cases:
        if only and not any(w in name for w in only):
            continue
        sims = model_switch_times(timers, cuts, rest_s=rest_s)
        sim = statistics.median(sims)
        reals = _testbed(daemon, timers, cuts, rest_s)
        if isinstance(reals, str):
            t.add(name, f"sim {sim:.2f} s {_span(sims)}, testbed {reals}")
            continue
        real = statistics.median(reals)
        t.add(name, f"sim {sim:.2f} {_span(sims)} / testbed {real:.2f} {_span(reals)}", "s",
              f"within {TARGET_S:g} s", abs(sim - real) <= TARGET_S)
    return [t]


def _span(times: list[float]) -> str:
    return f"({min(times):.2f}-{max(times):.2f})"


def _testbed(daemon: DaemonName, timers: RoutingTimers, cuts: int, rest_s: float) -> list[float] | str:
    """The testbed's switch times (s), or why it was skipped."""
    if os.geteuid() != 0:
        return "skipped (needs root)"
    from manetd.testbed.switchtime import testbed_switch_times

    work = Path(tempfile.mkdtemp(prefix="bench-fid-"))
    try:
        return testbed_switch_times(daemon, timers, cuts, work, rest_s=rest_s)
    except TestbedError as exc:
        return f"skipped ({exc})"
    finally:
        shutil.rmtree(work, ignore_errors=True)
