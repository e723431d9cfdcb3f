"""Testbed fixtures: root and babeld required; under CI=true these tests must run.

``make_run`` builds :class:`~manetd.testbed.run.TestbedRun` objects from the shipped
scenarios and, after the test (also when it fails), tears them down and asserts
that nothing of theirs is left: no namespace, no process (babeld, manetd,
telemetry, logger) by pid, no run record, no mesh link in the host namespace.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from manetd.testbed.netns import existing_namespaces

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "configs" / "scenarios"


def require_root_and_babeld() -> None:
    """Skip (outside CI) or fail (CI=true) when the testbed cannot run here."""
    missing = []
    if os.geteuid() != 0:
        missing.append("root")
    for tool in ("babeld", "nft", "ip"):
        if shutil.which(tool) is None:
            missing.append(tool)
    if missing:
        reason = f"testbed needs {', '.join(missing)} (make test installs the tools as root)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"under CI=true the testbed tests must run: {reason}")
        pytest.skip(reason)


def host_mesh_links() -> set[str]:
    """Names of links in the host namespace that look like the testbed's."""
    import subprocess

    out = subprocess.run(["ip", "-json", "link", "show"], capture_output=True, text=True,
                         check=False).stdout
    names = {str(e.get("ifname", "")) for e in json.loads(out or "[]")}
    return {n for n in names if n == "mesh0" or n == "br0" or (n[:1] == "v" and n[1:].isdigit())}


def testbed_namespaces() -> set[str]:
    """Namespaces named as the testbed names them (``mt<6 hex>-...``); other areas'
    tests may make namespaces of their own at the same time."""
    return {ns for ns in existing_namespaces() if re.fullmatch(r"mt[0-9a-f]{6}-.+", ns)}


@pytest.fixture
def testbed_env(tmp_path: Path) -> Iterator[Path]:
    """A run directory; fails the test if it leaves a namespace behind."""
    require_root_and_babeld()
    before = testbed_namespaces()
    links_before = host_mesh_links()
    yield tmp_path
    leaked = testbed_namespaces() - before
    assert not leaked, f"namespaces left behind: {sorted(leaked)}"
    assert host_mesh_links() <= links_before, "mesh links left in the host namespace"


def assert_nothing_left(run: Any) -> None:
    """No namespace, process or record of ``run`` remains."""
    from manetd.testbed.run import leftover_pids

    if run.mesh is not None:
        left = [ns for ns in existing_namespaces() if ns.startswith(run.mesh.prefix + "-")]
        assert not left, f"namespaces left: {left}"
        assert not run.mesh.record.path.exists(), "run record left"
    pids = run.all_pids
    assert not leftover_pids(pids), f"processes left: {leftover_pids(pids)}"
    assert not run.work.exists(), f"work directory left: {run.work}"


@pytest.fixture
def make_run(testbed_env: Path) -> Iterator[Callable[..., Any]]:
    """``make_run(scenario_name, **RunOptions fields)`` -> an unstarted TestbedRun."""
    from manetd.sim.scenario import load_scenario
    from manetd.testbed.run import RunOptions, TestbedRun

    runs: list[TestbedRun] = []

    def make(name: str, **options: Any) -> TestbedRun:
        loaded = load_scenario(SCENARIOS / f"{name}.yaml")
        run = TestbedRun(loaded, options=RunOptions(state_dir=testbed_env / "state", **options))
        runs.append(run)
        return run

    yield make
    problems = []
    for run in runs:
        problems += run.close()
    for run in runs:
        assert_nothing_left(run)
    assert not problems, problems
