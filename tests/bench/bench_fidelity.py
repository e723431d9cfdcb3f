"""Simulator against testbed: the route switch time after a cut on the three-node line
(base - relay - agent, all in range; the direct link cut by nftables), median over 10
cuts, for the simulator's routing model and for the real daemon with the same timers:

- olsrd with the robots' ``configs/olsrd.conf`` as it is (the model takes the file's
  timers and metric, as a scenario's ``routing.daemon_config`` does), and babeld with
  ``configs/babeld.conf``'s hello interval (the model's timers from the file,
  :func:`manetd.sim.babelconf.model_fields`), each cut 40 s after the direct route
  came back (etx_ff's 32 s window and babeld's 16-hello register full again: a cut
  soon after a repair finds the link still marked by the last cut and switches sooner);
- olsrd and babeld with ``testbed_three``'s fast timers (0.2 s hellos, 0.6 s neighbour
  hold), which the testbed templates into olsrd's configuration and babeld's hello
  interval.

Target: the medians within 1 s of each other. The testbed rows need root, olsrd and
babeld (``tools/install-sysdeps``); ``BENCH_FIDELITY_CUTS`` changes the 10 cuts. The
olsrd.conf and babeld.conf rows take about 10 minutes each.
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
    t = Table(f"fidelity: route switch after a cut, three nodes, median of {cuts} cuts (sim / testbed)")
    cases: list[tuple[str, DaemonName, RoutingTimers, float]] = [
        ("olsrd, configs/olsrd.conf (hello 1 s, hold 6 s, etx; 40 s rest)", "olsrd", shipped, 40.0),
        ("babeld, configs/babeld.conf (hello 1 s; 40 s rest)", "babeld", babeld, 40.0),
        ("olsrd, testbed_three (hello 0.2 s, hold 0.6 s)", "olsrd", three, 0.0),
        ("babeld, testbed_three (hello 0.2 s)", "babeld", three, 0.0),
    ]
    for name, daemon, timers, rest_s in cases:
        sim = statistics.median(model_switch_times(timers, cuts, rest_s=rest_s))
        real = _testbed(daemon, timers, cuts, rest_s)
        if isinstance(real, str):
            t.add(name, f"sim {sim:.2f} s, testbed {real}")
            continue
        t.add(name, f"sim {sim:.2f} / testbed {real:.2f}", "s", f"within {TARGET_S:g} s",
              abs(sim - real) <= TARGET_S)
    return [t]


def _testbed(daemon: DaemonName, timers: RoutingTimers, cuts: int, rest_s: float) -> float | str:
    """The testbed's median (s), or why it was skipped."""
    if os.geteuid() != 0:
        return "skipped (needs root)"
    from manetd.testbed.switchtime import testbed_switch_times

    work = Path(tempfile.mkdtemp(prefix="bench-fid-"))
    try:
        return statistics.median(testbed_switch_times(daemon, timers, cuts, work, rest_s=rest_s))
    except TestbedError as exc:
        return f"skipped ({exc})"
    finally:
        shutil.rmtree(work, ignore_errors=True)
