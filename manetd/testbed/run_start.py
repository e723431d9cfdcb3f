"""Bringing a testbed run up (:func:`start_run`), in this order: the mesh
(:class:`~manetd.testbed.netns.Mesh`, recorded before each creation), the world and
the link emulator with the radio model's delivery ratios, the routing daemon in
every namespace (until the agent and every robot have a route to the base:
:func:`wait_routes`), ``manet-lossd`` in the base's namespace, ``manetd run`` in
every node's namespace (base, robots, then the agent, each with its configuration
from :func:`write_daemon_config`; ``manetd view`` beside the base's; until every
status socket answers) and ``manet-telemetry`` in the agent's. Mission time 0 is
when the telemetry starts.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from manetd.geometry import Pose
from manetd.sim.babelconf import with_smoothing
from manetd.testbed.configgen import daemon_config, write_config, write_team_key
from manetd.testbed.linkemu import LinkEmulator
from manetd.testbed.netns import Mesh, TestbedError
from manetd.testbed.routingd import RoutingDaemons
from manetd.testbed.status_poller import StatusPoller
from manetd.testbed.world import TestbedWorld

if TYPE_CHECKING:
    from manetd.testbed.run import TestbedRun

TELEMETRY_PORT = 5005
"""The base's logger listens here in its namespace."""


def start_run(run: TestbedRun) -> None:
    """Bring ``run`` up (see the module docstring); on failure the caller's
    :meth:`~manetd.testbed.run.TestbedRun.close` tears down what exists."""
    scn = run.scn
    run.mesh = Mesh.create(run.ids, state_dir=run.opt.state_dir, prefix=run.opt.prefix)
    run.world = TestbedWorld(run.loaded, run.work / "dev", seed=run.seed)
    run.emu = LinkEmulator(run.mesh, mac_retries=scn.radio.mac_retries)
    run.apply_links()
    timers = with_smoothing(scn.routing, scn.radio)  # as the model's
    run.routingd = RoutingDaemons(run.daemon, run.mesh, run.work, run.logs, timers,
                                  run.opt.hello_interval_s, run.opt.olsrd_conf)
    run.routing_binary = run.routingd.binary  # missing: the error names it and how to build it
    for n in run.ids:
        run.routing[n] = run.process(f"{run.daemon}-{n}", n, run.routingd.command(n))
        run.routing[n].start()
    wait_routes(run)
    telemetry_key = write_team_key(run.work / "telemetry.key")  # the agent's and the base's
    run.lossd = run.process("lossd", run.base, [
        sys.executable, "-m", "manetd.telemetry.lossd", "--db", str(run.db),
        "--listen", run.mesh.address(run.base), "--port", str(TELEMETRY_PORT),
        "--quiet", "--clock-synced", "yes", "--key-file", str(telemetry_key)])
    run.lossd.start()
    run.team_key = write_team_key(run.work / "team.key")
    (run.work / "status").mkdir()
    _start_daemons(run)
    run.telemetry = run.process("telemetry", run.agent, [
        sys.executable, "-m", "manetd.telemetry.sender",
        f"{run.mesh.address(run.base)}:{TELEMETRY_PORT}",
        "--rate", f"{scn.traffic.telemetry_rate_hz:g}", "--status-socket", str(run.sockets[run.agent]),
        "--quiet", "--clock-synced", "yes", "--key-file", str(telemetry_key)])
    run.telemetry.start()
    run.t0 = time.monotonic()


def _start_daemons(run: TestbedRun) -> None:
    """``manetd run`` in every node's namespace (base, robots, then the agent) and
    ``manetd view`` beside the base's, then the status poller until every daemon
    answers (TestbedError naming the silent ones and a log)."""
    assert run.world is not None
    poses = run.loaded.scenario.start_poses()
    for n in run.ids:  # base, robots, then the agent
        path = write_daemon_config(run, n, poses[n])
        run.manetd[n] = run.process(f"manetd-{n}", n, [
            sys.executable, "-m", "manetd.cli", "run", "--config", str(path)])
        if n in run.world.khepera:  # as the unit's ExecStopPost=: wheels stop however it ends
            run.manetd[n].stop_post = [sys.executable, "-m", "manetd.cli", "stop-wheels",
                                       "--config", str(path)]
        run.manetd[n].start()
        if n == run.base:
            run.view = run.process("view", n, [sys.executable, "-m", "manetd.cli", "view",
                                               "--config", str(path)])
            run.view.start()
    run.poller = poller = StatusPoller(run.sockets, 1.0 / run.opt.status_hz)
    poller.start()
    ok = run.run_until(lambda: all(poller.latest(n) is not None for n in run.ids),
                       run.opt.startup_timeout_s)
    if not ok:
        missing = [n for n in run.ids if poller.latest(n) is None]
        raise TestbedError(f"manetd status never answered for {missing} within "
                           f"{run.opt.startup_timeout_s:g} s; logs in {run.logs}: "
                           + run.manetd[missing[0]].log_tail(1500))


def write_daemon_config(run: TestbedRun, node: str, pose: Pose) -> Path:
    """Write ``node``'s ``manetd run`` configuration, odometry starting at ``pose``,
    its pose state file in the run's ``state/`` folder."""
    assert run.mesh is not None and run.world is not None and run.team_key is not None
    roster = {n: run.mesh.address(n) for n in run.ids}
    mobile = node in run.world.urg
    state = run.work / "state"
    state.mkdir(exist_ok=True)
    cfg = daemon_config(run.loaded, node, roster, run.team_key, run.sockets[node],
                        run.world.urg_port(node) if mobile else None,
                        run.world.khepera_port(node) if mobile else None,
                        (pose.x_m, pose.y_m, pose.theta_rad),
                        state_file=state / f"{node}.json",
                        recording_dir=run.work / "recordings" / node,
                        mesh_routing=None if run.routingd is None else run.routingd.mesh_section(node))
    return write_config(run.work / f"manetd-{node}.yaml", cfg)


def wait_routes(run: TestbedRun) -> None:
    """Until every node has a route to the base; TestbedError naming the daemon's
    binary, how to get it and its log when one exits at start or none comes."""
    assert run.mesh is not None and run.routingd is not None
    base_addr = run.mesh.address(run.base)
    t_end = time.monotonic() + run.opt.warmup_timeout_s
    nodes = [n for n in run.ids if n != run.base]
    while time.monotonic() < t_end:
        run.routingd.check_running(run.routing)
        if all(base_addr in run.mesh_routes(n) for n in nodes):
            return
        time.sleep(0.2)
    raise TestbedError(f"{run.daemon}: no route to the base after {run.opt.warmup_timeout_s:g} s "
                       f"(logs in {run.logs})")
