"""The parts a simulated run is built from, for a scenario and a seed: its random
streams (:func:`seed_streams`; the testbed draws its laser and radio from the same
ones), the radio model (:func:`make_radio`) and the default decision core, one
:class:`~manetd.mission.brain.Brain` per node (:func:`brain_factory`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from manetd.geometry import FloatArray
from manetd.mission.brain import Brain
from manetd.mission.contract import Decider
from manetd.sim.radio import DiskRadio, LogDistanceRadio, RadioModel, ShadowingRadio
from manetd.sim.scenario import RadioSpec

ControllerFactory = Callable[[str, str, str, str, Any, Sequence[tuple[float, float]]], Decider]
"""``(node_id, kind, base_id, agent_id, params, waypoints) -> controller``."""


LASER_STREAM = 3
"""Index of the laser's noise stream in :func:`seed_streams`."""
RADIO_STREAM = 5
"""Index of the radio's shadowing stream in :func:`seed_streams`."""


def seed_streams(seed: int) -> list[np.random.Generator]:
    """A run's random streams for ``seed``: bus, routing, telemetry, laser
    (:data:`LASER_STREAM`), odometry, radio (:data:`RADIO_STREAM`); the testbed draws
    its laser and radio from the same ones, so a seed gives both the same shadowing.
    Spawn keys are positional: adding a stream leaves the others' draws unchanged."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(6)]


def make_radio(spec: RadioSpec, walls: FloatArray, rng: np.random.Generator) -> RadioModel:
    """The radio model a scenario asks for; ``rng`` draws its shadowing (if any)."""
    if spec.model == "disk":
        return DiskRadio(spec.r_max_m, spec.loss_probability, spec.mac_retries, spec.min_quality)
    if spec.model == "shadowing":
        return ShadowingRadio(spec.r_max_m, walls, rng, spec.path_loss_exponent,
                              spec.wall_loss_db, spec.sigma_db, spec.d_corr_m, spec.fading_m,
                              spec.mac_retries, spec.min_quality)
    return LogDistanceRadio(spec.r_max_m, walls, spec.path_loss_exponent, spec.wall_loss_db,
                            spec.fade_db, spec.mac_retries, spec.min_quality)


def brain_factory(walls: FloatArray) -> ControllerFactory:
    """The default decision core: a :class:`~manetd.mission.brain.Brain` per node that
    knows the map's ``walls`` (N, 4; m)."""
    known_walls = tuple(tuple(w) for w in walls.tolist())  # the map every node knows

    def brain(node_id: str, kind: str, base_id: str, agent_id: str, params: Any,
              waypoints: Sequence[tuple[float, float]]) -> Decider:
        if kind not in ("base", "agent", "robot"):
            raise ValueError(f"unknown node kind {kind!r}")
        return Brain(node_id, kind, base_id, agent_id, params, waypoints,  # type: ignore[arg-type]
                     known_walls)

    return brain
