"""The nodes' recordings as one mission: a :class:`~manetd.sim.trace.Trace` and
the simulator's ``metrics.json`` and plots (``manetd report``).

Every node's ``/state`` records (:mod:`manetd.recording.schemas`), from all its
files (rotation, restarts), are put in wall-clock order and sampled on a common
grid of ``period_s``: at each grid time a node is what its latest record said, if
that is at most ``stale_s`` old (else its role is unknown, -1, it has no route and
no neighbours, and its pose is the last one known). Two nodes are linked when each
lists the other as a one-hop neighbour of its routing view. From the trace come
the metrics a trace determines (:func:`manetd.sim.tracemetrics.trace_metrics`),
but for the agent's reach (:func:`farthest_m`: from every state record of the
agent, not only those the grid samples, as the testbed takes it from every physics
step and the simulator from every tick),
from the base logger's database the telemetry loss
(:func:`manetd.telemetry.missionloss.mission_loss`), and the report directory is
the simulator's (:func:`manetd.sim.report.write_report_dir`). What no recording
holds (collisions, clearances: they need the true world) is null.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manetd.geometry import FloatArray
from manetd.recording.reader import Recording
from manetd.recording.schemas import LINKS, STATE
from manetd.sim.plots import LinkRanges
from manetd.sim.trace import Trace
from manetd.sim.tracemetrics import status_row, trace_metrics


class ReportError(Exception):
    """The recordings cannot make a report (message says why)."""


@dataclass
class NodeRecord:
    """One node's records from all its files, in wall-clock order."""

    node: str
    kind: str
    t_ns: list[int] = field(default_factory=list)
    states: list[Mapping[str, Any]] = field(default_factory=list)
    help_requests: dict[str, int] = field(default_factory=dict)
    """Per session (daemon run): the last count of help requests sent."""
    outbound_end: str | None = None


@dataclass
class Mission:
    """The recordings joined: nodes in trace order (base, robots, agent)."""

    ids: tuple[str, ...]
    kinds: tuple[str, ...]
    base: str
    agent: str
    nodes: dict[str, NodeRecord]


def join(recordings: Sequence[Recording]) -> Mission:
    """The nodes' records of ``recordings`` (any order, several files per node).
    :class:`ReportError` when they are of different teams or none has a state."""
    nodes: dict[str, NodeRecord] = {}
    teams = {(r.meta.get("base", ""), r.meta.get("agent", "")) for r in recordings}
    if len(teams) != 1:
        raise ReportError(f"the recordings are of different teams (base, agent): {sorted(teams)}")
    base, agent = teams.pop()
    roster: list[str] = []
    pending: dict[str, list[tuple[int, Mapping[str, Any]]]] = {}
    links: dict[str, list[tuple[int, str, Mapping[str, Any]]]] = {}
    for r in recordings:
        node = r.node
        nodes.setdefault(node, NodeRecord(node, r.meta.get("kind", "robot")))
        pending.setdefault(node, []).extend(r.topic(STATE))
        session = r.meta.get("session", str(r.path))
        links.setdefault(node, []).extend((t, session, m) for t, m in r.topic(LINKS))
        try:
            for name in json.loads(r.meta.get("roster", "[]")):
                if isinstance(name, str) and name not in roster:
                    roster.append(name)
        except ValueError:
            pass
    for node, items in pending.items():
        items.sort(key=lambda x: x[0])
        nodes[node].t_ns = [t for t, _ in items]
        nodes[node].states = [m for _, m in items]
        for _, session, m in sorted(links[node], key=lambda x: x[0]):
            nodes[node].help_requests[session] = int(m.get("help_requests_sent") or 0)
            if m.get("outbound_end") is not None:
                nodes[node].outbound_end = str(m["outbound_end"])
    nodes = {n: r for n, r in nodes.items() if r.t_ns}
    if not nodes:
        raise ReportError("no recording holds a state record")
    order = [n for n in roster if n in nodes] + sorted(n for n in nodes if n not in roster)
    ids = [n for n in order if n == base] + [n for n in order if n not in (base, agent)] + \
        [n for n in order if n == agent]
    return Mission(tuple(ids), tuple(nodes[n].kind for n in ids), base, agent, nodes)


def build_trace(m: Mission, period_s: float = 0.1, stale_s: float = 1.0) -> tuple[Trace, int]:
    """The trace of ``m`` on a grid of ``period_s`` (s) from the first state record of
    any node to the last; returns it and the grid's start (ns since the epoch)."""
    if not (period_s > 0.0 and math.isfinite(period_s)):
        raise ReportError(f"period {period_s} s: must be positive")
    t0 = min(m.nodes[n].t_ns[0] for n in m.ids)
    t1 = max(m.nodes[n].t_ns[-1] for n in m.ids)
    step = round(period_s * 1e9)
    grid = t0 + step * np.arange((t1 - t0) // step + 1, dtype=np.int64)
    stale_ns = round(stale_s * 1e9)
    index = {n: i for i, n in enumerate(m.ids)}
    n = len(m.ids)
    latest = []
    fresh = []
    for node in m.ids:
        t = np.asarray(m.nodes[node].t_ns, dtype=np.int64)
        k = np.searchsorted(t, grid, side="right") - 1
        fresh.append((k >= 0) & (grid - t[np.maximum(k, 0)] <= stale_ns))
        latest.append(np.maximum(k, 0))
    trace = Trace(m.ids, m.kinds)
    base_i = index.get(m.base, -1)
    state = np.zeros((n, 3))
    for g in range(grid.size):
        rows: list[Mapping[str, Any] | None] = []
        for i, node in enumerate(m.ids):
            last = m.nodes[node].states[int(latest[i][g])]
            p = last.get("pose") or {}
            state[i] = (_num(p.get("x_m")), _num(p.get("y_m")), _num(p.get("theta_rad")))
            rows.append(last if fresh[i][g] else None)
        link = np.zeros((n, n), dtype=bool)
        for i, st in enumerate(rows):
            for other in (st or {}).get("neighbours") or ():
                j = index.get(str(other))
                if j is not None:
                    link[i, j] = True
        link &= link.T
        roles, on_path, hb, ha, hops = status_row(rows, index, base_i)
        trace.record((int(grid[g]) - t0) / 1e9, state, roles, on_path, link, hb, ha, hops)
    return trace, t0


def _num(v: Any) -> float:
    return float(v) if type(v) in (int, float) else math.nan


def farthest_m(m: Mission) -> float | None:
    """The agent's farthest distance from the base (m) over every state record of the
    agent, the base where its latest record then put it (its first before any); None
    without a finite pose. The grid of :func:`build_trace` would miss the far end of
    a turn that lies between two of its samples (0.1 s, 3 cm at 0.3 m/s)."""
    def xy(states: Sequence[Mapping[str, Any]]) -> FloatArray:
        poses = [s.get("pose") or {} for s in states]
        return np.array([(_num(p.get("x_m")), _num(p.get("y_m"))) for p in poses]).reshape(-1, 2)

    agent, base = m.nodes[m.agent], m.nodes[m.base]
    k = np.searchsorted(np.asarray(base.t_ns, dtype=np.int64), np.asarray(agent.t_ns, dtype=np.int64),
                        side="right") - 1
    d = np.hypot(*(xy(agent.states) - xy(base.states)[np.maximum(k, 0)]).T)
    return float(np.nanmax(d)) if np.isfinite(d).any() else None


def mission_metrics(m: Mission, trace: Trace, name: str) -> dict[str, Any]:
    """``metrics.json`` of a recorded mission (the simulator's keys first; telemetry
    keys are added by the caller from the loss database)."""
    tr = trace.arrays()
    index = {n: i for i, n in enumerate(m.ids)}
    if m.base not in index or m.agent not in index:
        missing = [x for x in (m.base, m.agent) if x not in index]
        raise ReportError(f"no recording of {', '.join(missing)}: the agent's distance from the "
                          "base needs both (give their files too)")
    agent_first = m.nodes[m.agent].states[0].get("pose") or {}
    start = (_num(agent_first.get("x_m")), _num(agent_first.get("y_m")))
    tm = trace_metrics(tr, index[m.base], index[m.agent], start)
    span = float(tr["t_s"][-1]) if len(trace) else 0.0
    return {
        "scenario": name, "seed": None,
        "max_agent_distance_m": farthest_m(m),
        "packets_sent": None, "packets_lost": None, "loss_ratio": None, "longest_outage_s": None,
        "connected_fraction": tm["connected_fraction"],
        "collisions": None, "min_clearance_m": None,
        "help_requests": sum(sum(r.help_requests.values()) for r in m.nodes.values()),
        "sim_time_s": span, "wall_time_s": span, "realtime_factor": 1.0,
        # beyond the contract
        "recorded": True,
        "agent_final_distance_to_start_m": tm.get("agent_final_distance_to_start_m"),
        "agent_back_at_start": tm.get("agent_back_at_start"),
        "outbound_end": m.nodes[m.agent].outbound_end,
        "heading_reversals_max_per_min": tm["heading_reversals_max_per_min"],
        "route_fraction": tm["route_fraction"],
    }


def link_ranges(recordings: Sequence[Recording]) -> LinkRanges | None:
    """The ``r_max`` and hold lengths (m) the plots draw: the agent's recording's (a
    recording from before they were kept, or with values not finite and positive:
    none, and the plots go without)."""
    for r in sorted(recordings, key=lambda x: x.meta.get("kind") != "agent"):
        try:
            r_max, hold = float(r.meta["r_max_m"]), float(r.meta.get("hold_m", "nan"))
        except (KeyError, ValueError):
            continue
        if math.isfinite(r_max) and r_max > 0:
            return LinkRanges(r_max, hold if math.isfinite(hold) and hold > 0 else None)
    return None


def write_mission_report(recordings: Sequence[Recording], out: Path, loss_db: Path | None = None,
                         walls: FloatArray | None = None, name: str = "recorded mission",
                         period_s: float = 0.1, plots: bool = True) -> dict[str, Any]:
    """Write the report directory of ``recordings`` (and ``loss_db``) into ``out``;
    returns its metrics. ``walls`` (M, 4) for the plots (none: no map drawn)."""
    from manetd.sim.report import write_report_dir
    from manetd.telemetry.missionloss import MissionLoss, mission_loss

    m = join(recordings)
    trace, t0_ns = build_trace(m, period_s)
    metrics = mission_metrics(m, trace, name)
    metrics["recordings"] = [{"file": str(r.path), "node": r.node, "complete": r.complete,
                              "damage": r.damage, "bad_messages": r.bad_messages,
                              "messages": sum(len(v) for v in r.messages.values())}
                             for r in recordings]
    loss_dir = out.parent / f".{out.name}.loss"
    try:
        loss = MissionLoss(None, np.zeros(max(1, math.ceil(metrics["sim_time_s"])), dtype=np.int64))
        if loss_db is not None:
            if not loss_db.is_file():
                raise ReportError(f"{loss_db}: no such loss database")
            base = trace.arrays()["pose"][:1, 0, :2]  # the base is the trace's first node
            loss = mission_loss(loss_db, loss_dir, metrics["sim_time_s"],
                                (float(base[0, 0]), float(base[0, 1])) if base.size else (0.0, 0.0))
            metrics.update(loss.metrics())
            metrics["logger"] = loss.summary
        lost = loss.lost_per_s
        if loss.send_start_ns is not None and loss.send_start_ns > t0_ns:  # on the trace's time axis
            pad = np.zeros((loss.send_start_ns - t0_ns) // 1_000_000_000, dtype=np.int64)
            lost = np.concatenate([pad, lost])

        def extra(d: Path) -> None:
            if loss_dir.is_dir():
                loss_dir.rename(d / "loss")

        write_report_dir(out, metrics, trace, loss.telemetry,
                         walls if walls is not None else np.zeros((0, 4)), lost, name,
                         plots=plots, extra=extra, ranges=link_ranges(recordings))
    finally:
        if loss_dir.is_dir():
            shutil.rmtree(loss_dir, ignore_errors=True)
    return metrics
