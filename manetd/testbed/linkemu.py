"""Distance-driven links between testbed namespaces: nftables on the hub's bridge.

Every frame crossing the bridge from node a's port to node b's port is dropped with
probability ``1 - pdr(a, b)``. Delivery ratios are quantised to steps of 10 %; each
step is an nftables set of ``iifname . oifname`` pairs with a ``numgen random`` rule,
and one transaction replaces all sets at each update, so a frame never sees half a
change. Flooded frames (ARP, babeld's multicast hellos) are filtered per output
port, since the bridge runs the forward hook once per copy.
"""

from __future__ import annotations

import subprocess
from collections.abc import Mapping

from manetd.testbed.netns import Mesh, TestbedError, ns_cmd

TABLE = "manet_links"
STEPS = 10
"""Loss quantisation: loss in 0, 10, ..., 100 %."""


def _loss_step(pdr: float) -> int:
    """Loss in tenths (0..10) for packet delivery ratio ``pdr`` (0..1)."""
    pdr = 0.0 if pdr != pdr else min(1.0, max(0.0, pdr))  # NaN -> no link
    return round((1.0 - pdr) * STEPS)


def ruleset(mesh: Mesh) -> str:
    """The static part: table, one set per loss step, one rule per set."""
    lines = [f"table bridge {TABLE} {{"]
    for k in range(1, STEPS + 1):
        lines.append(f"  set loss{k} {{ type ifname . ifname; }}")
    lines.append("  chain links {")
    lines.append("    type filter hook forward priority 0; policy accept;")
    lines.append(f"    iifname . oifname @loss{STEPS} drop")
    for k in range(1, STEPS):
        lines.append(f"    iifname . oifname @loss{k} numgen random mod {STEPS} < {k} drop")
    lines.append("  }")
    lines.append("}")
    return "\n".join(lines) + "\n"


class LinkEmulator:
    """Applies per-pair delivery ratios to the mesh's bridge."""

    def __init__(self, mesh: Mesh) -> None:
        self.mesh = mesh
        self.updates = 0
        self._last: dict[tuple[str, str], int] = {}
        self._nft(ruleset(mesh))

    def _nft(self, script: str) -> None:
        res = subprocess.run(ns_cmd(self.mesh.hub, ["nft", "-f", "-"]), input=script,
                             capture_output=True, text=True, timeout=10, check=False)
        if res.returncode != 0:
            raise TestbedError(f"nft in {self.mesh.hub}: {res.stderr.strip()}")

    def apply(self, pdr: Mapping[tuple[str, str], float]) -> bool:
        """Set the delivery ratio of every ordered node pair (missing pairs: no link).

        Returns whether anything changed (no nft call when nothing did).
        """
        steps: dict[tuple[str, str], int] = {}
        for a in self.mesh.nodes:
            for b in self.mesh.nodes:
                if a != b:
                    steps[(a, b)] = _loss_step(pdr.get((a, b), 0.0))
        if steps == self._last:
            return False
        script = [f"flush set bridge {TABLE} loss{k}" for k in range(1, STEPS + 1)]
        for (a, b), k in steps.items():
            if k > 0:
                pa, pb = self.mesh.port(a), self.mesh.port(b)
                script.append(f'add element bridge {TABLE} loss{k} {{ "{pa}" . "{pb}" }}')
        self._nft("\n".join(script) + "\n")
        self._last = steps
        self.updates += 1
        return True

    def loss_percent(self, a: str, b: str) -> int:
        """Loss (%) currently applied from ``a`` to ``b``."""
        return self._last.get((a, b), STEPS) * (100 // STEPS)
