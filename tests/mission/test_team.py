"""Five Brains in a toy world (ideal radio, distance-cost routing): the agent walks
60 m away and the relays spread out, keeping every hop of its route under r_max."""

from __future__ import annotations

import math

import pytest

from manetd.mission.brain import Brain
from manetd.mission.params import BrainParams
from manetd.mission.role import Role

from .mission_world import ToyTeam


def walk(policy: str) -> tuple[ToyTeam, float, list[float]]:
    params = BrainParams(off_path_policy=policy)  # type: ignore[arg-type]
    start = {"base": (0.0, 0.0), "r1": (1.0, 1.0), "r2": (1.0, -1.0), "r3": (-1.0, 0.5),
             "agent": (2.0, 0.0)}
    kinds = {"base": "base", "agent": "agent", "r1": "robot", "r2": "robot", "r3": "robot"}
    brains = {n: Brain(n, k, "base", "agent", params,  # type: ignore[arg-type]
                       waypoints=[(62.0, 0.0)] if k == "agent" else ())
              for n, k in kinds.items()}
    team = ToyTeam(brains, dict(start), r_max_m=params.r_max_m, dt_s=0.1)
    worst_hop = 0.0
    spread: list[float] = []
    while team.positions["agent"][0] < 61.5 and team.now_s < 400.0:
        out = team.tick()
        assert out["agent"].role is Role.AGENT, f"agent lost its route at {team.now_s} s"
        views = team.route_views()
        node = "agent"
        hops = 0
        while node != "base":
            nxt = views[node].first_hop("base")
            assert nxt is not None, f"{node} has no route to the base at {team.now_s} s"
            (ax, ay), (bx, by) = team.positions[node], team.positions[nxt]
            worst_hop = max(worst_hop, math.hypot(ax - bx, ay - by))
            node = nxt
            hops += 1
            assert hops < 10
        spread.append(max(math.hypot(*team.positions[r]) for r in ("r1", "r2", "r3")))
    return team, worst_hop, spread


@pytest.mark.parametrize("policy", ["between_first_hops", "base_first_node"])
def test_relays_spread_out_and_keep_every_hop_under_r_max(policy: str) -> None:
    team, worst_hop, spread = walk(policy)
    assert team.positions["agent"][0] >= 61.5  # it got there (60 m from its start)
    assert worst_hop < team.r_max_m
    out = team.last
    on_path = sorted(n for n in ("r1", "r2", "r3") if out[n].on_path)
    assert on_path == ["r1", "r2", "r3"]
    # the relays are strung out along the way, roughly evenly
    xs = sorted(team.positions[r][0] for r in ("r1", "r2", "r3"))
    gaps = [b - a for a, b in zip([0.0, *xs], [*xs, team.positions["agent"][0]], strict=True)]
    mean = sum(gaps) / len(gaps)
    assert all(abs(g - mean) < 0.25 * mean for g in gaps), gaps
    assert spread[-1] > 40.0
