"""Testbed fixtures: root, babeld and olsrd required; under CI=true these tests must run.

``make_run`` (``make_module_run`` for a module-scoped fixture whose one run several
tests assert on) builds :class:`~manetd.testbed.run.TestbedRun` objects from the
shipped scenarios and, after the test (the module), also when it fails, tears them
down and asserts that nothing of theirs is left: no namespace, no process (olsrd, babeld, manetd,
telemetry, logger) by pid, no run record, no mesh link in the host namespace.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from manetd.testbed.netns import TestbedError, existing_namespaces
from manetd.testbed.olsr import olsrd_path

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
    try:
        olsrd_path()
    except TestbedError:
        missing.append("olsrd")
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


def recorded_prefixes(root: Path) -> set[str]:
    """Prefixes of the runs whose records were written under ``root``."""
    return {p.stem for p in root.rglob("*.json") if p.parent.name == "state" or p.parent == root}


@contextmanager
def leak_checked(root: Path) -> Iterator[Path]:
    """``root`` as a run directory; fails if a namespace of its runs is left behind.

    Only these runs are looked at (their record files under ``root``, and every run
    :func:`run_maker` made there): other areas' tests, or another testbed run on the
    same machine, may make namespaces of their own at the same time.
    """
    require_root_and_babeld()
    links_before = host_mesh_links()
    root.joinpath(".prefixes").mkdir()
    yield root
    seen = recorded_prefixes(root) | {p.name for p in root.joinpath(".prefixes").iterdir()}
    leaked = {ns for ns in existing_namespaces() if ns.split("-")[0] in seen}
    assert not leaked, f"namespaces left behind: {sorted(leaked)}"
    assert host_mesh_links() <= links_before, "mesh links left in the host namespace"


@pytest.fixture
def testbed_env(tmp_path: Path) -> Iterator[Path]:
    """A run directory for one test (:func:`leak_checked`)."""
    with leak_checked(tmp_path) as root:
        yield root


def assert_nothing_left(run: Any) -> None:
    """No namespace, process or record of ``run`` remains."""
    from manetd.testbed.teardown import leftover_pids

    if run.mesh is not None:
        left = [ns for ns in existing_namespaces() if ns.startswith(run.mesh.prefix + "-")]
        assert not left, f"namespaces left: {left}"
        assert not run.mesh.record.path.exists(), "run record left"
    pids = run.all_pids
    assert not leftover_pids(pids), f"processes left: {leftover_pids(pids)}"
    assert not run.work.exists(), f"work directory left: {run.work}"


@contextmanager
def run_maker(env: Path) -> Iterator[Callable[..., Any]]:
    """``make(scenario_name, **RunOptions fields)`` -> an unstarted TestbedRun with its
    records under ``env``; on leaving (also after a failure) every run made is torn
    down and checked: no namespace, process or record of it is left."""
    from manetd.sim.scenario import load_scenario
    from manetd.testbed.run import TestbedRun
    from manetd.testbed.run_options import RunOptions

    runs: list[TestbedRun] = []

    def make(name: str, **options: Any) -> TestbedRun:
        loaded = load_scenario(SCENARIOS / f"{name}.yaml")
        run = TestbedRun(loaded, options=RunOptions(state_dir=env / "state", **options))
        runs.append(run)
        original_start = run.start

        def start() -> None:  # note the run's prefix for the leak check, even if start fails
            try:
                original_start()
            finally:
                if run.mesh is not None:
                    env.joinpath(".prefixes", run.mesh.prefix).touch()

        run.start = start  # type: ignore[method-assign]
        return run

    problems: list[str] = []
    try:
        yield make
    finally:
        for run in runs:
            problems += run.close()
    for run in runs:
        assert_nothing_left(run)
    assert not problems, problems


@pytest.fixture
def make_run(testbed_env: Path) -> Iterator[Callable[..., Any]]:
    """``make_run(scenario_name, **RunOptions fields)`` -> an unstarted TestbedRun (:func:`run_maker`)."""
    with run_maker(testbed_env) as make:
        yield make


@pytest.fixture(scope="module")
def make_module_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., Any]]:
    """:func:`make_run` for a module-scoped fixture: one run whose figures several tests
    assert; torn down and checked after the module's last test."""
    with leak_checked(tmp_path_factory.mktemp("testbed")) as env, run_maker(env) as make:
        yield make
