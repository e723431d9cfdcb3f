"""Metrics of a trace, and trace rows from the daemons' own words.

The simulator measures its metrics every tick from its world; a run of real
daemons (the testbed, ``manetd report`` of the nodes' recordings) has what the
daemons said (``manetd status`` answers, or the ``/state`` records of their
recordings, which use the status's keys) sampled on a time grid, i.e. a
:class:`manetd.sim.trace.Trace`. Here is the one computation of both halves:

- :func:`status_row`: one trace tick's roles, path flags and first hops from each
  node's latest status-like dict, and :func:`hops_to` the hop counts along them;
- :func:`trace_metrics`: the ``metrics.json`` keys a trace determines (the agent's
  distance from the base, connected and route fractions, heading chatter, back at
  start);
- :class:`Tally` and :func:`joined`: the simulator's running figures, and the one
  breadth-first "connected" of every figure (live and from a trace).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from manetd.mission.role import Role
from manetd.sim.trace import heading_reversals_per_min, unpack_links

IntArray = npt.NDArray[np.int64]

BACK_AT_START_M = 1.0
"""An agent this close (m) to its start at the end of a run is ``agent_back_at_start``
(every driver's metrics)."""


def joined(neighbours: Sequence[Sequence[int]], a: int, b: int) -> bool:
    """Whether nodes ``a`` and ``b`` are joined by links over any number of hops
    (breadth-first; ``neighbours[i]``: the nodes ``i`` has a link to). The one
    "connected" of every driver: the simulator's per tick, a trace's, the testbed's."""
    if a == b:
        return True
    seen = {a}
    frontier = [a]
    while frontier:
        nxt = []
        for i in frontier:
            for j in neighbours[i]:
                if j not in seen:
                    if j == b:
                        return True
                    seen.add(j)
                    nxt.append(j)
        frontier = nxt
    return False


def connected(link: npt.NDArray[np.bool_], a: int, b: int) -> bool:
    """Whether nodes ``a`` and ``b`` are joined by the links of matrix ``link``
    (N, N; :func:`joined`)."""
    return joined([np.flatnonzero(row).tolist() for row in link], a, b)


@dataclass
class Tally:
    """Running figures of a mission measured live, one :meth:`add` per sample (the
    simulator's every tick; a trace's come from :func:`trace_metrics`)."""

    ticks: int = 0
    connected_ticks: int = 0
    route_ticks: int = 0
    max_agent_distance_m: float = 0.0
    min_clearance_m: float = math.inf

    def add(self, agent_distance_m: float, connected: bool, route: bool,
            min_clearance_m: float | None) -> None:
        """One sample: the agent's distance from the base (m), whether links join
        them, whether the agent has a route to the base, the smallest clearance of
        the moving bodies (m; None: none moves)."""
        self.ticks += 1
        self.max_agent_distance_m = max(self.max_agent_distance_m, agent_distance_m)
        if connected:
            self.connected_ticks += 1
        if route:
            self.route_ticks += 1
        if min_clearance_m is not None:
            self.min_clearance_m = min(self.min_clearance_m, min_clearance_m)

    @property
    def connected_fraction(self) -> float:
        """Share of the samples whose links joined agent and base (0 without any)."""
        return self.connected_ticks / self.ticks if self.ticks else 0.0

    @property
    def route_fraction(self) -> float:
        """Share of the samples the agent had a route to the base (0 without any)."""
        return self.route_ticks / self.ticks if self.ticks else 0.0


def hops_to(hop: IntArray, dest: int) -> IntArray:
    """Hop count from every node to ``dest`` following each node's first hop
    (``hop[i]``: index, -1 without a route); -1 where the chain does not get there."""
    n = hop.size
    out = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        j, k = i, 0
        while j != dest and hop[j] >= 0 and k < n:
            j, k = int(hop[j]), k + 1
        if j == dest and i != dest:
            out[i] = k
    return out


def status_row(states: Sequence[Mapping[str, Any] | None], index: Mapping[str, int], base_i: int
               ) -> tuple[list[int], list[bool], IntArray, IntArray, IntArray]:
    """Roles (:class:`Role` values, -1 unknown), on-path flags, first-hop indices
    towards base and agent (-1: none) and hop counts to the base of every node, from
    each node's latest status-like dict (``role``, ``on_path``, ``path.hop_to_base``,
    ``path.hop_to_agent``; None: nothing fresh of it)."""
    n = len(states)
    roles, on_path = [], []
    hb = np.full(n, -1, dtype=np.int64)
    ha = np.full(n, -1, dtype=np.int64)
    for i, st in enumerate(states):
        st = st or {}
        name = str(st.get("role") or "").upper()
        roles.append(int(Role[name]) if name in Role.__members__ else -1)
        on_path.append(bool(st.get("on_path", False)))
        path = st.get("path") or {}
        hb[i] = index.get(str(path.get("hop_to_base")), -1)
        ha[i] = index.get(str(path.get("hop_to_agent")), -1)
    return roles, on_path, hb, ha, hops_to(hb, base_i)


def trace_metrics(tr: Mapping[str, npt.NDArray[Any]], base_i: int, agent_i: int,
                  agent_start: tuple[float, float] | None = None) -> dict[str, Any]:
    """The ``metrics.json`` keys of a trace's arrays (:meth:`Trace.arrays`):
    ``max_agent_distance_m`` (m), ``connected_fraction`` (ticks whose links join agent
    and base), ``route_fraction`` (ticks the agent has a route to the base),
    ``heading_reversals_max_per_min`` (worst moving node); with ``agent_start`` (m)
    also ``agent_final_distance_to_start_m`` and ``agent_back_at_start``
    (:data:`BACK_AT_START_M`)."""
    t = np.asarray(tr["t_s"], dtype=np.float64)
    pose = np.asarray(tr["pose"], dtype=np.float64)
    n = len(tr["ids"])
    ticks = t.size
    out: dict[str, Any] = {}
    if ticks:
        d = np.hypot(*(pose[:, agent_i, :2] - pose[:, base_i, :2]).T)
        out["max_agent_distance_m"] = float(np.nanmax(d)) if np.isfinite(d).any() else None
    else:
        out["max_agent_distance_m"] = None
    joined = sum(connected(unpack_links(tr["links"][k], n), agent_i, base_i) for k in range(ticks))
    out["connected_fraction"] = joined / ticks if ticks else 0.0
    out["route_fraction"] = float(np.mean(tr["hop_to_base"][:, agent_i] >= 0)) if ticks else 0.0
    mobile = [i for i, k in enumerate(tr["kinds"]) if str(k) != "base"]
    chatter = heading_reversals_per_min(t, pose[:, mobile, 2]) if mobile else np.zeros(0)
    out["heading_reversals_max_per_min"] = float(chatter.max()) if chatter.size else 0.0
    if agent_start is not None and ticks:
        back = float(np.hypot(pose[-1, agent_i, 0] - agent_start[0], pose[-1, agent_i, 1] - agent_start[1]))
        out["agent_final_distance_to_start_m"] = back
        out["agent_back_at_start"] = back <= BACK_AT_START_M
    return out
