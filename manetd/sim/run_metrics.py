"""A simulated run's figures: the running ones each tick adds to
(:class:`Accumulators`) and the ``metrics.json`` contract made of them at the end
(:func:`run_metrics`; see README "Scenario files").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from manetd.sim.trace import heading_reversals_per_min
from manetd.sim.tracemetrics import BACK_AT_START_M, Tally

if TYPE_CHECKING:
    from manetd.sim.runner import Simulation


@dataclass
class Accumulators(Tally):
    """Running figures the metrics are made of (:class:`Tally`), each node's help
    requests and the agent's distance (m) every tick."""

    help_requests: dict[str, int] = field(default_factory=dict)
    agent_distance_m: list[float] = field(default_factory=list)


def run_metrics(sim: Simulation) -> dict[str, Any]:
    """The ``metrics.json`` contract of ``sim`` as it stands (see README "Scenario
    files")."""
    acc = sim.acc
    tel = sim.telemetry
    scn = sim.scenario
    sim_time = sim.tick * scn.tick_s
    agent = sim.world.pose(sim.ids[sim.agent_i])
    sx, sy = scn.agent.start[:2]
    back = math.hypot(agent.x_m - sx, agent.y_m - sy)
    wall = sim.wall_time_s
    return {
        "scenario": scn.name,
        "seed": sim.seed,
        "max_agent_distance_m": acc.max_agent_distance_m,
        "packets_sent": tel.sent,
        "packets_lost": tel.lost,
        "loss_ratio": tel.lost / tel.sent if tel.sent else 0.0,
        "longest_outage_s": tel.longest_outage_s(),
        "connected_fraction": acc.connected_fraction,
        "collisions": sim.world.collisions,
        "min_clearance_m": acc.min_clearance_m,
        "help_requests": sum(acc.help_requests.values()),
        "sim_time_s": sim_time,
        "wall_time_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else math.inf,
        # beyond the contract
        "agent_final_distance_to_start_m": back,
        "agent_back_at_start": back <= BACK_AT_START_M,
        "outbound_end": getattr(sim.controllers[sim.agent_i], "outbound_end", None),
        "heading_reversals_max_per_min": heading_reversals_max_per_min(sim),
        "route_fraction": acc.route_fraction,
        "packets_lost_by_reason": tel.lost_by_reason(),
        "telemetry_radio_hops": tel.radio_hops,
        "routing_table_changes": sim.routing.table_changes,
        "messages": dataclass_dict(sim.bus.counters),
        **({"faults": list(sim.faults_done)} if sim.faults_done or sim.faults.pending else {}),
        **({"localization": localization_metrics(sim)} if sim.localizers else {}),
    }


def heading_reversals_max_per_min(sim: Simulation) -> float:
    """Heading chatter of the worst moving node (:func:`~manetd.sim.trace.heading_reversals_per_min`
    of the trace's true headings, worst minute)."""
    tr = sim.trace.arrays()
    per_node = heading_reversals_per_min(np.asarray(tr["t_s"], dtype=np.float64),
                                         np.asarray(tr["pose"][:, sim.mobile_idx, 2], dtype=np.float64))
    return float(per_node.max()) if per_node.size else 0.0


def localization_metrics(sim: Simulation) -> dict[str, dict[str, Any]]:
    """Per-node EKF and dead-reckoning figures (``metrics.json`` key
    ``localization``; see :meth:`manetd.sim.localization.NodeLocalizer.figures`)."""
    return {sim.ids[i]: loc.figures() for i, loc in sim.localizers.items()}


def dataclass_dict(obj: object) -> dict[str, Any]:
    """``obj``'s public attributes by name."""
    return {k: v for k, v in vars(obj).items() if not k.startswith("_")}
