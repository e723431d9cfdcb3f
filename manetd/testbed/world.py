"""The testbed's world: true poses and physics (the simulator's :class:`World`), each
mobile node's fake URG and fake Khepera III on pseudo-terminals, and the radio
model's per-pair delivery ratios for the link emulator.

Runs in real time in the orchestrator's process: :meth:`TestbedWorld.step` is called
at a fixed rate by the orchestrator; the fakes answer the daemons on their own
threads and read or command the world under :attr:`TestbedWorld.lock`.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from manetd.geometry import FloatArray
from manetd.hw.fake_khepera import FakeKhepera, KheperaHooks
from manetd.hw.fake_urg import FakeUrg, ScanSource
from manetd.mission.messages import NodeId
from manetd.sim.build import LASER_STREAM, RADIO_STREAM, make_radio, seed_streams
from manetd.sim.laser import LaserModel
from manetd.sim.radio import RadioModel, pair_delivery
from manetd.sim.scenario import LoadedScenario
from manetd.sim.world import World


class TestbedWorld:
    """World + fakes of one testbed run. :meth:`close` is idempotent."""

    def __init__(self, loaded: LoadedScenario, dev_dir: Path, seed: int = 1) -> None:
        scn = loaded.scenario
        self.loaded = loaded
        rngs = seed_streams(seed)  # the simulator's streams: the same shadowing for a seed
        walls = loaded.world_map.walls
        self.world = World(walls, scn.start_poses(), scn.mobile_ids, scn.body,
                           LaserModel(noise_m=scn.laser.noise_m, rng=rngs[LASER_STREAM]))
        self.radio: RadioModel = make_radio(scn.radio, walls, rngs[RADIO_STREAM])
        self.lock = threading.Lock()
        self.robots = [n for n in self.world.ids if n != scn.base.id]
        """Nodes that carry a laser and wheels (support robots and agent)."""
        n = len(self.world.ids)
        self._travel_m = np.zeros((n, 2))
        self.urg: dict[NodeId, FakeUrg] = {}
        self.khepera: dict[NodeId, FakeKhepera] = {}
        try:
            for node in self.robots:
                d = dev_dir / node
                d.mkdir(parents=True, exist_ok=True)
                self.urg[node] = FakeUrg(self._scan_source(node), name="urg0", link_dir=str(d))
                self.khepera[node] = FakeKhepera(hooks=self._hooks(node), name="khepera0",
                                                 link_dir=str(d),
                                                 pose=self.world.pose(node))
        except BaseException:
            self.close()
            raise

    def _scan_source(self, node: NodeId) -> ScanSource:
        def scan() -> FloatArray:
            with self.lock:
                return self.world.scan(node)
        return scan

    def _hooks(self, node: NodeId) -> KheperaHooks:
        i = self.world.index[node]
        r = self.world.body.drive.wheel_radius_m

        def on_speeds(left_mps: float, right_mps: float, _t: float) -> None:
            with self.lock:
                self.world.set_wheels(node, left_mps / r, right_mps / r)

        def wheel_travel(_t: float) -> tuple[float, float]:
            with self.lock:
                left, right = self._travel_m[i].tolist()
            return left, right

        return KheperaHooks(on_speeds=on_speeds, wheel_travel=wheel_travel)

    def step(self, dt_s: float) -> None:
        """Advance physics by ``dt_s`` (s); wheel travel (the encoders) follows the
        commanded wheel speeds, slipping included."""
        with self.lock:
            w = self.world
            moving = w.mobile[:, None]
            self._travel_m += np.where(moving, w.wheels * w.body.drive.wheel_radius_m * dt_s, 0.0)
            w.step(dt_s)

    def delivery(self) -> dict[tuple[NodeId, NodeId], float]:
        """Per ordered pair, the frame delivery ratio the radio model gives now."""
        with self.lock:
            xy = self.world.xy.copy()
        q = self.radio.quality(xy)
        return pair_delivery(self.world.ids, q, self.loaded.scenario.radio.min_quality)

    def urg_port(self, node: NodeId) -> str:
        return self.urg[node].port

    def khepera_port(self, node: NodeId) -> str:
        return self.khepera[node].port

    def close(self) -> None:
        for dev in [*self.urg.values(), *self.khepera.values()]:
            dev.close()
        self.urg.clear()
        self.khepera.clear()
