"""The simulator feeds each Brain the routing model's link figures (``link_obs``) as
the daemon feeds olsrd's jsoninfo: LQ and NLQ of the node's own link entries, ETX =
1 / (LQ x NLQ), read once a second; none with hop-count routing. The Brains' own
beacon-counter estimates of the same links agree with the routing model's hellos."""

from __future__ import annotations

import math

import pytest

from manetd.mission.brain import Brain
from manetd.sim.runner import LINK_POLL_S, Simulation
from manetd.sim.scenario import load_scenario, with_overrides

from .conftest import SCENARIOS


def run(name: str, seconds: float) -> Simulation:
    """``seconds`` of ``name``; its last tick (a whole number of LINK_POLL_S) polls."""
    sim = Simulation(with_overrides(load_scenario(SCENARIOS / name), duration_s=seconds), seed=2)
    while sim.now_s < seconds - 1e-9:
        sim.step()
    return sim


def test_etx_routing_gives_every_brain_its_link_entries() -> None:
    sim = run("corridor_realistic.yaml", 25.0)
    for i, nid in enumerate(sim.ids):
        brain = sim.controllers[i]
        assert isinstance(brain, Brain)
        obs = brain.link_obs
        entries = sim.routing.link_quality(nid)
        assert obs and set(obs) == set(entries), nid  # polled at this very tick
        for n, o in obs.items():
            assert o.lq is not None and o.nlq is not None and o.etx is not None
            assert 0.0 <= o.lq <= 1.0 and 0.0 <= o.nlq <= 1.0
            assert o.etx == (1.0 / (o.lq * o.nlq) if o.lq * o.nlq > 0 else math.inf)
            # the beacons that Brain heard from the same neighbour say much the same
            rx = brain.links.rx_ratio(n, sim.now_s)
            if rx is not None and o.lq > 0.9:
                assert rx > 0.5, (nid, n, rx, o)
    assert LINK_POLL_S == 1.0


def test_hop_count_routing_has_no_link_figures() -> None:
    sim = run("corridor.yaml", 5.0)
    assert all(not c.link_obs for c in sim.controllers if isinstance(c, Brain))
    assert all(c.links.rx_ratio(n, sim.now_s) is not None  # the beacon counters work all the same
               for c in sim.controllers if isinstance(c, Brain) for n in c.table.nodes())


def test_the_brains_measure_the_lossy_radio_in_both_directions() -> None:
    sim = run("corridor_realistic.yaml", 25.0)
    seen = 0
    for brain in sim.controllers:
        assert isinstance(brain, Brain)
        for n in brain.table.nodes():
            est = brain.links.estimate(n, sim.now_s)
            assert est is not None
            if est.quality is not None:
                seen += 1
                assert est.rx is not None and est.tx is not None
                assert est.quality == pytest.approx(est.rx * est.tx)
    assert seen >= len(sim.ids)
