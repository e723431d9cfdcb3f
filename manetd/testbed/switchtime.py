"""Route switch time after a cut with the real routing daemon (olsrd or babeld) in
three namespaces base, relay, agent on the testbed's bridge: the procedure of
:func:`manetd.sim.switchtime.switch_times` on the wall clock, the cut made by the
link emulator (nftables), the route read from the agent's kernel table. Every
process and namespace goes at the end, also on failure (the mesh's run record).
"""

from __future__ import annotations

import random
import time
from pathlib import Path

from manetd.sim.routing_timers import RoutingTimers
from manetd.sim.switchtime import NODES, switch_times
from manetd.testbed.linkemu import LinkEmulator
from manetd.testbed.netns import Mesh
from manetd.testbed.procs import ManagedProcess
from manetd.testbed.routingd import DaemonName, RoutingDaemons


def testbed_switch_times(daemon: DaemonName, timers: RoutingTimers, cuts: int, work: Path,
                         seed: int = 1, olsrd_conf: Path | None = None, rest_s: float = 0.0) -> list[float]:
    """``cuts`` switch times (s) of ``daemon`` run with ``timers`` (olsrd: templated
    into ``olsrd_conf``, default the shipped one; babeld: its hello interval), each
    cut ``rest_s`` plus up to a hello interval after the direct route is back (as
    :func:`manetd.sim.switchtime.model_switch_times`); ``work``: configurations, logs
    and the run record."""
    work.mkdir(parents=True, exist_ok=True)
    mesh = Mesh.create(list(NODES), state_dir=work)
    try:
        emu = LinkEmulator(mesh)
        full = {(a, b): 1.0 for a in NODES for b in NODES if a != b}
        emu.apply(full)
        rd = RoutingDaemons(daemon, mesh, work, work, timers, olsrd_conf=olsrd_conf)
        procs = {n: ManagedProcess(f"{daemon}-{n}", rd.command(n), work / f"{daemon}-{n}.log",
                                   mesh.record, ns=mesh.ns(n)) for n in NODES}
        for p in procs.values():
            p.start()
        base, relay = mesh.address("base"), mesh.address("relay")
        names = {base: "base", relay: "relay"}

        def cut(on: bool) -> None:
            emu.apply({**full, ("base", "agent"): 0.0, ("agent", "base"): 0.0} if on else full)

        def advance(dt: float) -> float:
            time.sleep(dt)
            return time.monotonic()

        phase = random.Random(seed)
        def first_hop() -> str | None:
            rd.check_running(procs)
            return names.get(rd.routes("agent").get(base, ""))

        def settle(k: int) -> float:
            return rest_s + phase.uniform(0.0, timers.hello_interval_s)

        return switch_times(cut, first_hop, advance, cuts, settle=settle, limit_s=120.0)
    finally:
        mesh.close()  # stops every recorded process by pid, deletes namespaces and links
        mesh.record.path.unlink(missing_ok=True)
