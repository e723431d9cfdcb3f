"""The pose each simulated node believes it has, as the scenario's
``odometry.pose_source`` says: the true pose, dead reckoning
(:class:`~manetd.sim.odometry.Odometry`) or, with ``ekf``, the line-feature EKF of
:class:`~manetd.sim.localization.NodeLocalizer` (corrected by every laser scan before
the scan is mapped, predicted every tick from the noisy wheel speeds after the world
moved), which also keeps dead reckoning beside it and the error figures of both.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from itertools import starmap

import numpy as np

from manetd.geometry import FloatArray, Pose
from manetd.loc.params import LocParams
from manetd.sim.localization import NodeLocalizer
from manetd.sim.odometry import Odometry
from manetd.sim.scenario import LoadedScenario, Scenario
from manetd.sim.world import World


def make_odometry(scn: Scenario, poses: Mapping[str, Pose],
                  rng: np.random.Generator) -> list[Odometry] | None:
    """Dead reckoning from the noisy wheel speeds for every node (``pose_source:
    odometry``), else None; ``rng`` draws the wheel noise."""
    if scn.odometry.pose_source != "odometry":
        return None
    d = scn.body.drive
    o = scn.odometry
    return [Odometry(p, d.wheel_radius_m, d.axle_m, o.wheel_noise, rng,
                     o.sigma_dist_1m_m, o.sigma_scale, o.sigma_wheel_mismatch)
            for p in poses.values()]


def make_localizers(loaded: LoadedScenario, seed: int, poses: Mapping[str, Pose],
                    nodes: Collection[int]) -> dict[int, NodeLocalizer]:
    """The line-feature EKF (and dead reckoning beside it) of every node in ``nodes``
    (indices into ``poses``; ``pose_source: ekf``, else none), each with its own noise
    stream of ``seed``."""
    scn = loaded.scenario
    if scn.odometry.pose_source != "ekf":
        return {}
    d = scn.body.drive
    o = scn.odometry
    params = loaded.loc_params if loaded.loc_params is not None else LocParams()
    loc_rngs = np.random.SeedSequence([seed, 8]).spawn(len(poses))
    return {i: NodeLocalizer(loaded.world_map, p, params, d.wheel_radius_m, d.axle_m,
                             o.wheel_noise, np.random.default_rng(loc_rngs[i]),
                             o.sigma_dist_1m_m, o.sigma_scale, o.sigma_wheel_mismatch)
            for i, p in enumerate(poses.values()) if i in nodes}


class PoseSources:
    """Every node's believed pose in a run of ``loaded`` with ``seed``: the EKF for
    the ``scanners`` (indices of the world's nodes) with ``pose_source: ekf``;
    ``rng`` draws the wheel noise of ``pose_source: odometry``."""

    def __init__(self, loaded: LoadedScenario, seed: int, world: World,
                 scanners: Collection[int], rng: np.random.Generator) -> None:
        scn = loaded.scenario
        poses = scn.start_poses()
        self.world = world
        self.odometry = make_odometry(scn, poses, rng)
        """Each node's dead reckoning (``pose_source: odometry``), else None."""
        self.localizers = make_localizers(loaded, seed, poses, scanners)
        """EKF and dead reckoning of each mobile sensing node (``pose_source: ekf``)."""
        self._trace_period_s = scn.trace_period_s
        self._next_track_s = 0.0

    def poses(self) -> list[Pose]:
        """The pose every node believes it has, in roster order."""
        if self.odometry is not None:
            poses = [odo.pose for odo in self.odometry]
        else:
            poses = list(starmap(Pose, self.world.state.tolist()))
        for i, loc in self.localizers.items():
            poses[i] = loc.pose
        return poses

    def take_scans(self, nodes: Sequence[int], scans: FloatArray, angles_rad: FloatArray) -> None:
        """Each EKF of ``nodes`` corrects itself by its node's scan (``scans[k]``: the
        ranges of ``nodes[k]``, m)."""
        for k, i in enumerate(nodes):
            loc = self.localizers.get(i)
            if loc is not None:
                loc.scan(scans[k], angles_rad)

    def moved(self, nodes: Sequence[int], dt: float) -> None:
        """Dead reckoning of ``nodes`` follows the wheels of the ``dt`` (s) the world moved."""
        if self.odometry is not None:
            for i in nodes:
                left, right = self.world.wheels[i].tolist()
                self.odometry[i].update(left, right, dt)

    def track(self, tick: int, dt: float) -> None:
        """At the end of tick ``tick`` (of ``dt``, s) each EKF predicts from the wheels
        and samples its error against the true pose (kept every trace period)."""
        if not self.localizers:
            return
        world = self.world
        keep = tick * dt + dt + 1e-9 >= self._next_track_s
        if keep:
            self._next_track_s = (tick + 1) * dt + self._trace_period_s
        for i, loc in self.localizers.items():
            left, right = world.wheels[i].tolist()
            loc.odometry(left, right, dt)
            x, y, th = world.state[i].tolist()
            loc.sample((tick + 1) * dt, Pose(x, y, th), keep)
