"""babeld in each testbed namespace: one instance per node, announcing its own /32."""

from __future__ import annotations

import shutil
from pathlib import Path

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


def babeld_command(mesh: Mesh, node: str, run_dir: Path, hello_s: float,
                   smoothing_s: float = 0.0) -> list[str]:
    """The babeld command line for ``node``: own /32 only, wireless link costs, the
    local interface on :func:`babeld_socket`, hellos every ``hello_s`` (s), metric
    smoothing with half-life ``smoothing_s`` (s, the scenario's
    ``routing.smoothing_half_life_s``).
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
