"""The table of a seed sweep (:mod:`manetd.sim.sweep`): its columns (:data:`FIGURES`,
read from each seed's ``metrics.json``), their targets (:data:`TARGETS`, the README's
link-quality targets), the median, minimum and maximum of every figure, and the
markdown of ``sweep.md``.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from manetd.sim.sweep import SeedResult

# --------------------------------------------------------------------- aggregates


@dataclass(frozen=True)
class Target:
    """A figure's target: ``value OP bound`` (``>=`` or ``<=``)."""

    op: str
    bound: float
    text: str = ""
    """How the table shows it (default ``OP BOUND``)."""

    def met(self, value: float) -> bool:
        return value >= self.bound if self.op == ">=" else value <= self.bound

    def __str__(self) -> str:
        return self.text or f"{self.op} {self.bound:g}"


@dataclass(frozen=True)
class Figure:
    """A column of the table: how to read it from ``metrics.json``."""

    key: str
    label: str
    fmt: str
    read: Callable[[Mapping[str, Any]], Any]
    target: Target | None = None


FIGURES = (
    Figure("reach_m", "reach (m)", ".1f", lambda m: m["max_agent_distance_m"], Target(">=", 95.0)),
    Figure("loss_pct", "loss (%)", ".2f", lambda m: 100.0 * m["loss_ratio"], Target("<=", 1.5)),
    Figure("outage_s", "longest outage (s)", ".1f", lambda m: m["longest_outage_s"], Target("<=", 5.0)),
    Figure("back", "back at start", "", lambda m: bool(m["agent_back_at_start"]),
           Target(">=", 1.0, "yes")),
    Figure("outbound_end", "outbound_end", "", lambda m: m.get("outbound_end")),
    Figure("collisions", "collisions", "d", lambda m: m["collisions"], Target("<=", 0.0)),
    Figure("clearance_m", "min clearance (m)", ".3f", lambda m: m["min_clearance_m"], Target(">=", 0.05)),
    Figure("realtime_x", "realtime (x)", ".0f", lambda m: m["realtime_factor"]),
)
"""The table's columns; the targets are the README's (section "Control by link
quality and the known map"): reach >= 95 m, loss <= 1.5 %, longest outage <= 5 s,
back at start, no collision, clearance >= 0.05 m."""

TARGETS = {f.key: f.target for f in FIGURES if f.target is not None}


def rows(results: Sequence[SeedResult]) -> list[dict[str, Any]]:
    """One row of figures per successful seed, in seed order."""
    return [{"seed": r.seed, **{f.key: f.read(r.metrics) for f in FIGURES}}
            for r in sorted(results, key=lambda r: r.seed) if not r.error]


def aggregate(table: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per figure: median, min, max (numbers; booleans count as 0/1), the target and
    how many seeds met it; ``outbound_end`` as a count of each value."""
    out: dict[str, dict[str, Any]] = {}
    for f in FIGURES:
        vals = [r[f.key] for r in table if r[f.key] is not None]
        if f.key == "outbound_end":
            out[f.key] = {"counts": {v: vals.count(v) for v in sorted(set(map(str, vals)))}}
            continue
        nums = [float(v) for v in vals]
        agg: dict[str, Any] = {"median": statistics.median(nums) if nums else None,
                               "min": min(nums, default=None), "max": max(nums, default=None)}
        if f.target is not None:
            agg["target"] = str(f.target)
            agg["met"] = sum(f.target.met(v) for v in nums)
        out[f.key] = agg
    out["all_targets"] = {"met": sum(all(t.met(float(r[k])) for k, t in TARGETS.items()
                                         if r[k] is not None) for r in table)}
    return out


def _cell(f: Figure, v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return format(v, f.fmt) if f.fmt and isinstance(v, int | float) else str(v)


def markdown(title: str, table: Sequence[Mapping[str, Any]], agg: Mapping[str, Mapping[str, Any]],
             failed: Sequence[SeedResult] = ()) -> str:
    """The sweep's table: a row per seed, then median / min / max / target / met."""
    n = len(table)
    head = "| " + " | ".join([f"{title} seed", *(f.label for f in FIGURES)]) + " |"
    lines = [head, "|" + "---|" * (len(FIGURES) + 1)]
    for r in table:
        lines.append("| " + " | ".join([str(r["seed"]), *(_cell(f, r[f.key]) for f in FIGURES)]) + " |")
    for stat in ("median", "min", "max"):
        cells = []
        for f in FIGURES:
            a = agg[f.key]
            if f.key == "back":
                cells.append(f"{a['met']}/{n}" if stat == "median" else "")
            elif f.key == "outbound_end":
                cells.append(", ".join(f"{k} {v}" for k, v in a["counts"].items()) if stat == "median"
                             else "")
            else:
                v = a[stat]
                cells.append(_cell(f, int(v) if f.fmt == "d" and v is not None else v))
        lines.append("| " + " | ".join([stat, *cells]) + " |")
    lines.append("| target | " + " | ".join(str(f.target or "") for f in FIGURES) + " |")
    lines.append("| met | " + " | ".join(f"{agg[f.key]['met']}/{n}" if f.target else ""
                                         for f in FIGURES) + " |")
    lines.append("")
    lines.append(f"seeds meeting every target: {agg['all_targets']['met']}/{n}")
    if failed:
        lines.append("failed: " + "; ".join(f"seed {r.seed}: {r.error}" for r in failed))
    return "\n".join(lines)
