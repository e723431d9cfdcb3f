"""The testbed's real-time budget: one world loop iteration (physics step with the
fakes' lock and encoder travel, plus the radio model's per-pair delivery ratios)
against the 20 ms period of the 50 Hz physics loop, with the simulator's bare
``World.step`` measured in the same run as reference; as root also one nftables
transaction of the link emulator (all loss sets replaced) against its 100 ms period.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from tables import Table, median_time_s

from manetd.sim.scenario import load_scenario
from manetd.testbed.world import TestbedWorld

ROOT = Path(__file__).resolve().parents[2]
PHYSICS_PERIOD_S = 1.0 / 50.0
LINKS_PERIOD_S = 1.0 / 10.0


def run() -> list[Table]:
    loaded = load_scenario(ROOT / "configs" / "scenarios" / "corridor.yaml")
    t = Table("testbed: real-time loop budget (corridor, 6 nodes)")
    tmp = Path(tempfile.mkdtemp(prefix="bench-tb-"))
    try:
        world = TestbedWorld(loaded, tmp / "dev")
        try:
            bare = median_time_s(lambda: world.world.step(PHYSICS_PERIOD_S), repeat=2000)
            step = median_time_s(lambda: world.step(PHYSICS_PERIOD_S), repeat=2000)
            deliv = median_time_s(world.delivery, repeat=2000)
        finally:
            world.close()
        t.add("sim World.step (reference)", bare * 1e6, "us")
        t.add("TestbedWorld.step", step * 1e6, "us", f"ratio {step / bare:.2f} x reference")
        t.add("TestbedWorld.delivery (all pairs)", deliv * 1e6, "us")
        loop = step + deliv
        t.add("loop iteration / 20 ms physics period", 100.0 * loop / PHYSICS_PERIOD_S, "%",
              "< 10 %", loop < 0.1 * PHYSICS_PERIOD_S, fmt=".2f")
        if os.geteuid() == 0 and shutil.which("nft"):
            t.add("nft transaction / 100 ms link period", *_nft_share(tmp, loaded.scenario.node_ids))
        else:
            t.add("nft transaction", "skipped (needs root and nft)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [t]


def _nft_share(tmp: Path, nodes: tuple[str, ...]) -> tuple[float, str, str, bool]:
    from manetd.testbed.linkemu import LinkEmulator
    from manetd.testbed.netns import Mesh

    mesh = Mesh.create(list(nodes), state_dir=tmp / "state")
    try:
        emu = LinkEmulator(mesh)
        pairs = [(a, b) for a in nodes for b in nodes if a != b]
        flip = [0]

        def change() -> None:  # alternate two loss patterns: every call is a real update
            flip[0] ^= 1
            emu.apply({p: (0.5 if (i + flip[0]) % 2 else 1.0) for i, p in enumerate(pairs)})

        dt = median_time_s(change, repeat=30, warmup=3)
    finally:
        mesh.close()
    return 100.0 * dt / LINKS_PERIOD_S, "%", f"< 50 % ({dt * 1e3:.1f} ms)", dt < 0.5 * LINKS_PERIOD_S
