"""Radio-driven links between testbed namespaces: nftables on the hub's bridge.

Every frame crossing the bridge from node a's port to node b's port is dropped with
a probability that follows the radio model's broadcast delivery ratio ``q(a, b)``, as
the simulator's traffic (:mod:`manetd.sim.traffic`) treats frames:

- **one try** (drop ``1 - q``): link-layer broadcast and multicast frames (the
  daemons' beacons with ``beacons.delivery: broadcast``, olsrd's broadcasts, babeld's
  multicast hellos and updates, ARP requests) and the daemons' datagrams to the beacon
  port (beacons with ``delivery: unicast``, ``manetd/net/link.py``). The simulator's
  beacons are broadcasts, read by the Brain's link quality as olsrd and babeld read
  their hellos. Path and help messages share that port and get one try here where the
  simulator retries them (they are repeated every control tick).
- **MAC-retried** (drop ``(1 - q)^(1 + mac_retries)``,
  :func:`manetd.sim.radio.unicast_delivery`): every other unicast frame, above all
  the telemetry hop by hop, as a Wi-Fi MAC retries unicast and the simulator models.

Loss is quantised to 1 % steps (:data:`STEPS`): one chain per step (``numgen random
mod 100 < k drop``) and two verdict maps from ``iifname . oifname`` to the pair's
chain, one per kind of frame; every ordered pair of nodes is in both maps (``accept``
at 0 %, ``drop`` with no link), so a frame takes one map lookup. One transaction
replaces both maps at each update that changed a step, so a frame never sees half a
change. Flooded frames (a broadcast beacon) are filtered per output port, since the
bridge runs the forward hook once per copy: each receiver loses its own pair's share
(``tests/testbed/test_broadcast_beacons.py`` counts it). Ports of no node (an
outsider) are not filtered.
"""

from __future__ import annotations

import subprocess
from collections.abc import Mapping, Sequence

from manetd.daemon.config_sections import DEFAULT_BEACON_PORT
from manetd.sim.radio import unicast_delivery
from manetd.testbed.netns import Mesh, TestbedError, ns_cmd

TABLE = "manet_links"
STEPS = 100
"""Loss quantisation: loss in 0, 1, ..., 100 %."""
KINDS = ("one_try", "retried")
"""The two verdict maps: frames sent once, unicast frames the MAC retries."""

Pair = tuple[str, str]


def loss_step(pdr: float) -> int:
    """Loss in steps (0..:data:`STEPS`) for packet delivery ratio ``pdr`` (0..1)."""
    pdr = 0.0 if pdr != pdr else min(1.0, max(0.0, pdr))  # NaN -> no link
    return round((1.0 - pdr) * STEPS)


def loss_steps(nodes: Sequence[str], q: Mapping[Pair, float],
               mac_retries: int) -> dict[str, dict[Pair, int]]:
    """Per kind of frame (:data:`KINDS`) and ordered pair of ``nodes``, the loss step
    for broadcast delivery ratios ``q`` (pairs missing from ``q``: no link)."""
    out: dict[str, dict[Pair, int]] = {k: {} for k in KINDS}
    for a in nodes:
        for b in nodes:
            if a != b:
                qab = q.get((a, b), 0.0)
                out["one_try"][(a, b)] = loss_step(qab)
                out["retried"][(a, b)] = loss_step(float(unicast_delivery(qab, mac_retries)))
    return out


def ruleset(beacon_port: int = DEFAULT_BEACON_PORT) -> str:
    """The static part: table, one chain per loss step, the two maps and the rules
    that pick a frame's map."""
    lines = [f"table bridge {TABLE} {{"]
    for kind in KINDS:
        lines.append(f"  map {kind} {{ type ifname . ifname : verdict; }}")
    for k in range(1, STEPS):
        lines.append(f"  chain loss{k} {{ numgen random mod {STEPS} < {k} drop; }}")
    lines.append("  chain links {")
    lines.append("    type filter hook forward priority 0; policy accept;")
    lines.append("    ether daddr & 01:00:00:00:00:00 == 01:00:00:00:00:00 "
                 "iifname . oifname vmap @one_try")
    lines.append(f"    udp dport {beacon_port} iifname . oifname vmap @one_try")
    lines.append("    iifname . oifname vmap @retried")
    lines.append("  }")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _verdict(step: int) -> str:
    return "accept" if step <= 0 else "drop" if step >= STEPS else f"goto loss{step}"


class LinkEmulator:
    """Applies per-pair delivery ratios to the mesh's bridge; unicast frames other
    than beacons are retried ``mac_retries`` times (0: every frame has one try)."""

    def __init__(self, mesh: Mesh, mac_retries: int = 0,
                 beacon_port: int = DEFAULT_BEACON_PORT) -> None:
        self.mesh = mesh
        self.mac_retries = mac_retries
        self.updates = 0
        self._last: dict[str, dict[Pair, int]] = {}
        self._nft(ruleset(beacon_port))

    def _nft(self, script: str) -> None:
        res = subprocess.run(ns_cmd(self.mesh.hub, ["nft", "-f", "-"]), input=script,
                             capture_output=True, text=True, timeout=10, check=False)
        if res.returncode != 0:
            raise TestbedError(f"nft in {self.mesh.hub}: {res.stderr.strip()}")

    def apply(self, pdr: Mapping[Pair, float]) -> bool:
        """Set the broadcast delivery ratio of every ordered node pair (missing pairs:
        no link); unicast frames get the MAC-retried ratio of it.

        Returns whether anything changed (no nft call when nothing did).
        """
        steps = loss_steps(self.mesh.nodes, pdr, self.mac_retries)
        if steps == self._last:
            return False
        script = []
        for kind, table in steps.items():
            script.append(f"flush map bridge {TABLE} {kind}")
            elems = ", ".join(f'"{self.mesh.port(a)}" . "{self.mesh.port(b)}" : {_verdict(k)}'
                              for (a, b), k in table.items())
            if elems:
                script.append(f"add element bridge {TABLE} {kind} {{ {elems} }}")
        self._nft("\n".join(script) + "\n")
        self._last = steps
        self.updates += 1
        return True

    def loss_percent(self, a: str, b: str, kind: str = "one_try") -> int:
        """Loss (%) currently applied from ``a`` to ``b`` to frames of ``kind``
        (:data:`KINDS`)."""
        return self._last.get(kind, {}).get((a, b), STEPS) * (100 // STEPS)
