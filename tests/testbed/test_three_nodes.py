"""Three nodes in a line, base - robot - agent, every process real: when the direct
base-agent link is cut, babeld routes via the robot within 8 s and the robot's
``manetd status`` puts it on the path between the base and the agent."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest

from manetd.status import query_status

pytestmark = pytest.mark.netns


def test_cut_link_routes_via_robot_and_robot_is_on_path(make_run: Callable[..., Any]) -> None:
    run = make_run("testbed_three", stop_when_finished=False)
    run.start()
    base, robot = run.mesh.address("base"), run.mesh.address("robot")
    # all three in range: the agent reaches the base directly, the robot is not needed
    assert run.run_until(lambda: run.babel_routes("agent").get(base) == base, 20.0)
    t_cut = time.monotonic()
    run.block("base", "agent")
    assert run.emu.loss_percent("base", "agent") == 100
    assert run.emu.loss_percent("agent", "robot") == 0

    def robot_on_path() -> bool:
        st = run.poller.latest("robot", max_age_s=1.0) or {}
        return bool(st.get("on_path")) and st.get("predecessor") == "base" \
            and st.get("successor") == "agent"

    assert run.run_until(lambda: run.babel_routes("agent").get(base) == robot, 8.0), \
        f"no route via the robot 8 s after the cut: {run.babel_routes('agent')}"
    t_route = time.monotonic() - t_cut
    assert run.run_until(robot_on_path, max(0.1, 8.0 - (time.monotonic() - t_cut))), \
        f"robot's status after the cut: {run.poller.latest('robot')}"
    t_path = time.monotonic() - t_cut
    # the status socket itself (not only the poller's copy) says so
    st = query_status(run.poller.sockets["robot"])
    assert st["on_path"] and st["path"]["hop_to_base"] == "base" \
        and st["path"]["hop_to_agent"] == "agent"
    print(f"route via the robot after {t_route:.1f} s, robot on the path after {t_path:.1f} s")
    metrics = run.finish()
    assert not metrics["crashes"], metrics["crashes"]
    assert all(e["returncode"] == 0 for exits in metrics["process_exits"].values() for e in exits)
