#!/usr/bin/env python3
"""Run scenarios over several seeds and print one markdown table (the README's
multi-seed tables come from here).

    python tools/sweep.py configs/scenarios/corridor_walls.yaml --seeds 1-6 \\
        [--brain link_awareness=distance] [--jobs 2]

Each row is one seed: reach (m), telemetry loss, longest outage (s), whether the agent
ended back at its start, why its outbound leg ended, collisions and the minimum
clearance (m); then the median, minimum and maximum of each figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from manetd.sim.runner import Simulation  # noqa: E402
from manetd.sim.scenario import brain_params, load_scenario  # noqa: E402
from manetd.yamlconf import ConfigError  # noqa: E402

COLUMNS = ("reach_m", "loss_pct", "outage_s", "back", "outbound_end", "collisions", "clearance_m")


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def parse_value(text: str) -> Any:
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def run_one(job: tuple[str, int, dict[str, Any]]) -> dict[str, Any]:
    path, seed, brain = job
    loaded = load_scenario(path)
    if brain:
        scn = dataclasses.replace(loaded.scenario, brain={**loaded.scenario.brain, **brain})
        loaded = dataclasses.replace(loaded, scenario=scn, brain_params=brain_params(scn, path))
    m = Simulation(loaded, seed=seed).run()
    return {"seed": seed, "reach_m": m["max_agent_distance_m"], "loss_pct": 100.0 * m["loss_ratio"],
            "outage_s": m["longest_outage_s"], "back": m["agent_back_at_start"],
            "outbound_end": m.get("outbound_end"), "collisions": m["collisions"],
            "clearance_m": m["min_clearance_m"]}


def table(name: str, rows: list[dict[str, Any]]) -> str:
    lines = [f"| {name} seed | reach (m) | loss (%) | longest outage (s) | back at start | outbound_end "
             "| collisions | min clearance (m) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['seed']} | {r['reach_m']:.1f} | {r['loss_pct']:.2f} | {r['outage_s']:.1f} | "
                     f"{'yes' if r['back'] else 'no'} | {r['outbound_end']} | {r['collisions']} | "
                     f"{r['clearance_m']:.3f} |")
    nums = ("reach_m", "loss_pct", "outage_s", "collisions", "clearance_m")
    for label, fn in (("median", statistics.median), ("min", min), ("max", max)):
        vals = {k: fn([r[k] for r in rows]) for k in nums}
        back = sum(bool(r["back"]) for r in rows)
        lines.append(f"| {label} | {vals['reach_m']:.1f} | {vals['loss_pct']:.2f} | {vals['outage_s']:.1f} | "
                     f"{back}/{len(rows)} | | {vals['collisions']:g} | {vals['clearance_m']:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="+")
    ap.add_argument("--seeds", default="1-6", help="e.g. 1-6 or 1,3,5 (default 1-6)")
    ap.add_argument("--brain", action="append", default=[], metavar="KEY=VALUE",
                    help="a BrainParams override for every run (repeatable)")
    ap.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        brain = {k: parse_value(v) for k, _, v in (b.partition("=") for b in args.brain)}
        for path in args.scenarios:
            load_scenario(path)
    except (ValueError, ConfigError) as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return 2
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for path in args.scenarios:
            rows = list(pool.map(run_one, [(path, s, brain) for s in seeds]))
            label = Path(path).stem + (" " + " ".join(args.brain) if args.brain else "")
            print(table(label, rows), flush=True)
            print(flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
