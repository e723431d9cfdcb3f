"""Beacons by broadcast (``beacons.delivery: broadcast``) on the testbed's mesh, through
the daemon's own message link (:mod:`manetd.testing.beacon_node` in each namespace)
and the link emulator:

- each receiver hears a sender's broadcast beacons at its own pair's delivery ratio
  (the bridge drops each flooded copy per output port), routing neighbour or not,
  while a directed message reaches only the node it names;
- the daemons hear whom the simulator's ``MessageBus`` delivers to, at the same
  ratios, for the radio model of ``corridor_walls`` (a pair behind the corner's wall
  included), with no route at all.

Five namespaces, about 30 s (root)."""

from __future__ import annotations

import json
import subprocess
import sys
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from manetd.mission.brain import Outgoing
from manetd.sim.build import make_radio
from manetd.sim.radio import pair_delivery
from manetd.sim.scenario import load_scenario
from manetd.sim.traffic import MessageBus
from manetd.testbed.configgen import write_team_key
from manetd.testbed.linkemu import LinkEmulator
from manetd.testbed.netns import MESH_IF, Mesh, existing_namespaces
from manetd.testing.beacon_node import beacon

from .conftest import SCENARIOS, require_root_and_babeld

pytestmark = pytest.mark.netns

NODES = ("a", "b", "c", "d", "e")
Pair = tuple[str, str]


class Bench:
    """The mesh, its link emulator and one ``manetd run`` configuration per node
    (broadcast beacons)."""

    def __init__(self, mesh: Mesh, work: Path) -> None:
        self.mesh = mesh
        self.emu = LinkEmulator(mesh, mac_retries=3)
        key = write_team_key(work / "team.key")
        roster = {n: mesh.address(n) for n in NODES}
        self.configs: dict[str, Path] = {}
        for n in NODES:
            kind = "base" if n == NODES[0] else "agent" if n == NODES[-1] else "robot"
            cfg = {"node": {"id": n, "kind": kind},
                   "team": {"base": NODES[0], "agent": NODES[-1], "roster": roster},
                   "mesh": {"interface": MESH_IF},
                   "beacons": {"key_file": str(key), "delivery": "broadcast",
                               "max_rate_per_source_hz": 1000.0},
                   "hardware": {"laser": {"backend": "none"},
                                "base": {"backend": "none"} if kind == "base" else
                                {"backend": "khepera3", "url": "/dev/null"}},
                   "recording": {"enabled": False}}
            self.configs[n] = work / f"{n}.yaml"
            self.configs[n].write_text(yaml.safe_dump(cfg))

    def round(self, q: Mapping[Pair, float], beacons: Mapping[str, int], period_s: float,
              neighbours: Mapping[str, Sequence[str]] | None = None,
              path_to: Mapping[str, str] | None = None) -> dict[str, dict[str, Any]]:
        """Every node's link up; warm-up on lossless links (every pair takes every
        session); then delivery ratios ``q`` (missing pairs: no link) while each node
        sends its ``beacons`` (one every ``period_s``) and path messages to
        ``path_to``; each node's report (:mod:`manetd.testing.beacon_node`)."""
        procs: dict[str, subprocess.Popen[str]] = {}
        longest = max(beacons.values())
        try:
            for n in NODES:
                linger_s = (longest - beacons.get(n, 0)) * period_s + 1.0  # until every sender is done
                cmd = [sys.executable, "-m", "manetd.testing.beacon_node", "--config", str(self.configs[n]),
                       "--neighbours", ",".join((neighbours or {}).get(n, ())),
                       "--beacons", str(beacons.get(n, 0)), "--period-s", str(period_s),
                       "--path-to", (path_to or {}).get(n, ""), "--linger-s", str(linger_s)]
                procs[n] = subprocess.Popen(["ip", "netns", "exec", self.mesh.ns(n), *cmd], text=True,
                                            stdin=subprocess.PIPE, stdout=subprocess.PIPE)
                self.mesh.add_pid(procs[n].pid)
            self.emu.apply({(x, y): 1.0 for x in NODES for y in NODES if x != y})
            self._step(procs, "ready")
            self._step(procs, "warm", before=lambda: self.emu.apply(q))
            out = {}
            for n, p in procs.items():
                got, _ = p.communicate(timeout=60)
                assert p.returncode == 0, (n, got)
                out[n] = json.loads(got.strip().splitlines()[-1])
            return out
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()

    @staticmethod
    def _step(procs: Mapping[str, subprocess.Popen[str]], says: str,
              before: Callable[[], object] | None = None) -> None:
        """Wait for every node to say ``says``, call ``before``, then let them all go on."""
        for n, p in procs.items():
            assert p.stdout is not None
            line = p.stdout.readline().strip()
            assert line == says, (n, line)
        if before is not None:
            before()
        for p in procs.values():
            assert p.stdin is not None
            p.stdin.write("go\n")
            p.stdin.flush()


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Bench]:
    require_root_and_babeld()
    work = tmp_path_factory.mktemp("bcast")
    mesh = Mesh.create(list(NODES), state_dir=work / "state", prefix=f"mbc{uuid.uuid4().hex[:4]}")
    try:
        yield Bench(mesh, work)
    finally:
        assert not mesh.close()
        assert not any(ns.startswith(mesh.prefix + "-") for ns in existing_namespaces())


def binomial_ok(k: int, n: int, p: float, z: float = 4.5) -> bool:
    """Whether ``k`` successes of ``n`` are within ``z`` standard deviations of ``n p``."""
    return abs(k - n * p) <= z * (n * p * (1.0 - p)) ** 0.5 + 0.5


def ratios(report: Mapping[str, Any], sent: Mapping[str, int]) -> dict[str, float]:
    """Share of each sender's beacons this node accepted (each number once)."""
    return {s: len(set(report["heard"].get(s, ()))) / n for s, n in sent.items() if n}


def test_each_receiver_hears_broadcast_beacons_at_its_own_pairs_ratio(bench: Bench) -> None:
    # a's routing table lists only b: c and d hear its beacons all the same, each at
    # its own ratio; e has no link to a; the path messages a sends b reach b alone
    n = 1000
    q = {(x, y): 1.0 for x in NODES for y in NODES if x != y and "e" not in (x, y)}
    q.update({("a", "b"): 0.9, ("a", "c"): 0.6, ("a", "d"): 0.3})
    q[("e", "b")] = q[("b", "e")] = 1.0
    got = bench.round(q, {"a": n}, period_s=0.004, neighbours={"a": ["b"]}, path_to={"a": "b"})
    heard = {r: len(set(got[r]["heard"].get("a", ()))) for r in NODES if r != "a"}
    print(json.dumps({"heard_of_1000": heard, **{r: got[r]["link"] for r in NODES}}))
    for r in ("b", "c", "d"):
        assert binomial_ok(heard[r], n, q[("a", r)]), (r, heard[r], q[("a", r)])
    assert heard["e"] == 0
    # addressed to b alone; the emulator gives frames to the beacon port one try (its
    # docstring), so at b's 0.9 each of the 5 arrives with 0.9 (none with 1e-5)
    paths = {r: got[r]["paths"] for r in NODES if r != "a"}
    assert {r for r, p in paths.items() if p} == {"b"} and set(paths["b"]) == {"a"}, paths
    assert 1 <= paths["b"]["a"] <= 5, paths
    link = got["a"]["link"]
    # one datagram per beacon, whoever hears it; its own came back and were dropped unread
    warmup = link["own_echoes"] - n
    assert 10 <= warmup <= 40 and link["sent"] - 5 >= n + warmup  # + path messages, challenge answers
    assert not set(link["rejected"]) - {"unknown_session"}, link["rejected"]
    assert link["dropped"] == {} and link["send_errors"] == 0


def test_the_daemons_hear_whom_the_simulators_bus_delivers_to(bench: Bench) -> None:
    # corridor_walls' radio (log-distance, 6 dB a wall): base to r1 in the straight
    # part, r2 at 24 m from r1 (a weak link), r3 and the agent past the corner, where
    # the inner wall cuts r2 from the agent at 19.5 m. No routing daemon: under
    # unicast beacons no node would hear any.
    loaded = load_scenario(SCENARIOS / "corridor_walls.yaml")
    spec = loaded.scenario.radio
    radio = make_radio(spec, loaded.world_map.walls, np.random.default_rng(1))
    xy = np.array([[0.0, -1.5], [20.0, -1.5], [44.0, -1.5], [56.0, 4.5], [62.0, 6.0]])
    qm = radio.quality(xy)
    q = pair_delivery(NODES, qm, spec.min_quality)
    assert 0.1 < q[("b", "c")] < 0.5 and ("c", "e") not in q  # the weak link, the wall
    n = 300
    bus = MessageBus(NODES, np.random.default_rng(7), spec.min_quality, spec.mac_retries)
    bus.begin_tick(qm)
    sim = {r: dict.fromkeys(NODES, 0) for r in NODES}
    for k in range(n):
        for i, s in enumerate(NODES):
            bus.send(i, [Outgoing(None, beacon(s, k))])
        bus.deliver()
        for j, r in enumerate(NODES):
            for msg in bus.take(j):
                sim[r][msg.sender] += 1
    got = bench.round(q, dict.fromkeys(NODES, n), period_s=0.01)
    daemon = {r: {s: len(set(got[r]["heard"].get(s, ()))) for s in NODES} for r in NODES}
    print(json.dumps({"q": {f"{a}>{b}": round(v, 3) for (a, b), v in q.items()}, "sim": sim,
                      "daemon": daemon}))
    hears_sim = {(s, r) for r in NODES for s in NODES if sim[r][s] > 0}
    hears_daemon = {(s, r) for r in NODES for s in NODES if daemon[r][s] > 0}
    assert hears_daemon == hears_sim == set(q)
    for (s, r), qq in q.items():  # the same ratio, both within binomial bounds of the model's
        step = bench.emu.loss_percent(s, r) / 100.0  # the emulator's 1 % steps
        assert binomial_ok(daemon[r][s], n, 1.0 - step), (s, r, daemon[r][s], qq)
        assert binomial_ok(sim[r][s], n, qq), (s, r, sim[r][s], qq)
