"""babeld in each testbed namespace: one instance per node, announcing its own /32."""

from __future__ import annotations

import shutil
from pathlib import Path

from manetd.sim.scenario import RadioSpec
from manetd.testbed.netns import MESH_IF, Mesh, TestbedError

BABEL_PROTO = 42
"""Kernel route protocol number babeld writes (``proto babel``)."""


def babeld_path() -> str:
    """Path of the babeld binary; a clear error when it is not installed."""
    path = shutil.which("babeld")
    if path is None:
        raise TestbedError("babeld is not installed (tools/install-sysdeps installs it)")
    return path


def babeld_socket(run_dir: Path, node: str) -> Path:
    """The Unix socket of ``node``'s babeld local interface (``local-path``): its link
    costs, which that node's manetd reads like a robot's (``mesh.link_quality``)."""
    return run_dir / f"babeld-{node}.sock"


BABELD_SMOOTHING_S = 4.0
"""babeld's own ``smoothing-half-life`` (s), its default."""


def babeld_smoothing_s(radio: RadioSpec) -> float:
    """The ``smoothing-half-life`` (s) for the links of a scenario's ``radio``.

    Hard edges (the disk radio without frame loss: a link delivers every frame or
    none): 0, no metric smoothing, so a route whose link stopped carrying hellos
    is replaced as soon as its cost rises (about 1 s with 0.2 s hellos instead of 2 s;
    measured in ``tests/testbed``); there is no flapping edge to damp. Links with a
    transitional region (the log-distance and shadowing radios, a lossy disk): babeld's
    default, since every hello's fading moves the costs of near-equal routes and
    without smoothing babeld switches between them at each one (``corridor_realistic``
    with 0: the agent's first hop changed 40 times in its first 320 s, 8 times in the
    simulator's olsrd model, which has etx_ff's hysteresis).
    """
    hard_edges = radio.model == "disk" and radio.loss_probability == 0.0
    return 0.0 if hard_edges else BABELD_SMOOTHING_S


def babeld_command(mesh: Mesh, node: str, run_dir: Path, hello_s: float,
                   smoothing_s: float = 0.0) -> list[str]:
    """The babeld command line for ``node``: own /32 only, wireless link costs, the
    local interface on :func:`babeld_socket`, hellos every ``hello_s`` (s), metric
    smoothing with half-life ``smoothing_s`` (s, :func:`babeld_smoothing_s`).
    """
    addr = mesh.address(node)
    base = run_dir / f"babeld-{node}"
    return [
        babeld_path(),
        "-I", f"{base}.pid", "-S", f"{base}.state", "-L", f"{base}.log",
        "-C", f"default type wireless hello-interval {hello_s:g}",
        "-C", f"smoothing-half-life {smoothing_s:g}",
        "-C", f"local-path {babeld_socket(run_dir, node)}",
        "-C", f"redistribute local ip {addr}/32 allow",
        "-C", "redistribute local deny",
        "-C", "redistribute deny",
        MESH_IF,
    ]
