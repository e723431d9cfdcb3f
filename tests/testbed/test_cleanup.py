"""Teardown of interrupted runs: Ctrl-C on ``tools/testbed`` and ``--cleanup`` leave
no namespace and no process of the run (found from the run record, not by name)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from manetd.testbed.babel import babeld_command
from manetd.testbed.netns import Mesh, existing_namespaces
from manetd.testbed.procs import ManagedProcess
from manetd.testbed.teardown import leftover_pids

pytestmark = pytest.mark.netns
ROOT = Path(__file__).resolve().parents[2]
TOOL = [sys.executable, str(ROOT / "tools" / "testbed")]


def _read_record(state: Path) -> dict[str, list[object]]:
    recs = list(state.glob("*.json"))
    if not recs:
        return {"namespaces": [], "pids": []}
    try:
        data: dict[str, list[object]] = json.loads(recs[0].read_text())
        return data
    except ValueError:  # being replaced right now
        return {"namespaces": [], "pids": []}


def test_cleanup_removes_what_an_interrupted_run_left(testbed_env: Path) -> None:
    state = testbed_env / "state"
    mesh = Mesh.create(["base", "agent"], state_dir=state)
    procs = []
    try:
        for n in mesh.nodes:
            p = ManagedProcess(f"babeld-{n}", babeld_command(mesh, n, testbed_env, 0.5),
                               testbed_env / f"{n}.log", mesh.record, ns=mesh.ns(n))
            p.start()
            procs.append(p)
        pids = [p.pid for p in procs]
        # the run "dies" here: nothing of it is stopped by this process
        res = subprocess.run([*TOOL, "--cleanup", "--state-dir", str(state)], capture_output=True,
                             text=True, timeout=60, check=False)
        assert res.returncode == 0, res.stderr
        assert "removed 3 namespace(s)" in res.stdout
        for p in procs:  # reap our children the cleanup killed
            assert p.proc is not None
            p.proc.wait(timeout=10)
        assert not leftover_pids([x for x in pids if x is not None])
        assert not any(ns.startswith(mesh.prefix) for ns in existing_namespaces())
        assert not list(state.glob("*.json"))
    finally:
        for p in procs:
            p.stop()
        mesh.close()


INTERACTIVE = [sys.executable, "-c", "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
               "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])"]
"""Runs the rest of the command with SIGINT at its default, as an interactive shell
starts it. Where this test runs with SIGINT ignored (the suite started as a background
job, ``make test &``, ignores it), the tool would inherit that, and Python then leaves
SIGINT ignored: Ctrl-C could not reach it."""


def _tear_down_what_the_tool_left(tool: subprocess.Popen[str], state: Path) -> None:
    """Kill ``tool`` if it still runs and, when it was killed or its run record is still
    in ``state`` (it did not tear down itself), stop the run's recorded processes and
    delete its namespaces (``--cleanup``, from the record), so that what it left cannot
    load the machine for the tests after this one. Raises when something is left."""
    if tool.poll() is None:
        tool.kill()
        tool.wait()
    elif not list(state.glob("*.json")):
        return  # it tore its run down itself (what it says is asserted by the caller)
    res = subprocess.run([*TOOL, "--cleanup", "--state-dir", str(state)], capture_output=True, text=True,
                         timeout=120, check=False)
    assert res.returncode == 0 and not list(state.glob("*.json")), f"--cleanup failed: {res.stderr}"


def test_ctrl_c_tears_the_run_down(testbed_env: Path) -> None:
    state = testbed_env / "state"
    out = testbed_env / "report"
    # the short mission lasts ~110 s: the run is still going when Ctrl-C comes
    scenario = ROOT / "configs" / "scenarios" / "testbed_short.yaml"
    tool = subprocess.Popen([*INTERACTIVE, *TOOL[1:], str(scenario),
                             "--out", str(out), "--state-dir", str(state), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rec = _read_record(state)
    try:
        # 4 babeld, the logger, 4 daemons and the telemetry recorded: the run is fully up
        deadline = time.monotonic() + 60
        while len(rec["pids"]) < 10 and time.monotonic() < deadline and tool.poll() is None:
            time.sleep(0.2)  # another process writes the record: nothing to await
            rec = _read_record(state)
        assert len(rec["pids"]) >= 10, f"run never came up: {rec}, {tool.poll()}"
        tool.send_signal(signal.SIGINT)
        _, err = tool.communicate(timeout=60)
    finally:
        _tear_down_what_the_tool_left(tool, state)
    assert tool.returncode == 130, err
    assert "interrupted, tearing down" in err
    present = existing_namespaces()
    assert not [ns for ns in rec["namespaces"] if ns in present]
    assert not leftover_pids([int(str(p)) for p in rec["pids"]])
    assert not out.exists()  # no half report
    assert (testbed_env / "report.failed-logs" / "manetd-agent.log").exists()
