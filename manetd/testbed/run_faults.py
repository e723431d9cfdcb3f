"""The faults of a testbed run (:class:`RunFaults`, the scenario's or the run
options' list, :mod:`manetd.sim.faults`): which node each hits when it is due
(:func:`manetd.sim.faults.fault_target` over the daemons' status), what it does to
the processes and links, and how well a killed daemon's successor takes up its
robot's pose (:class:`RestartWatch`: once it answers, the error of its first pose
against the truth, ``restart_pose_error_m`` and ``restart_heading_error_deg``, and
whether it ``resumed`` its state, in the fault's record).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from manetd.geometry import Pose, wrap_angle
from manetd.sim.faults import Fault, FaultSchedule, Wait, fault_target
from manetd.testbed.netns import TestbedError
from manetd.testbed.status_poller import StatusPoller
from manetd.testbed.world import TestbedWorld

if TYPE_CHECKING:
    from manetd.testbed.run import TestbedRun

RESTART_TRUTH_WINDOW_S = 0.2
"""How far back (s) a restarted daemon's first pose is compared with the truth: four
control ticks at 20 Hz (its pose is its last tick's, the answer a little later)."""


class RestartWatch:
    """Killed daemons whose successor's first status is awaited, and their robots'
    true poses over the last :data:`RESTART_TRUTH_WINDOW_S`."""

    def __init__(self) -> None:
        self._waiting: dict[str, tuple[dict[str, Any], int | None]] = {}
        """node -> (fault record, the killed daemon's pid)."""
        self._truths: dict[str, list[tuple[float, Pose]]] = {}
        """node -> (monotonic s, true pose) over the window."""

    def expect(self, node: str, record: dict[str, Any], old_pid: int | None) -> None:
        """``node``'s daemon (pid ``old_pid``) was killed by the fault of ``record``."""
        self._waiting[node] = (record, old_pid)

    def waiting(self) -> list[str]:
        """The nodes whose new daemon has not answered with a pose yet."""
        return list(self._waiting)

    def check(self, node: str, world: TestbedWorld, poller: StatusPoller, socket: Path) -> None:
        """Once ``node``'s new daemon answers (status ``socket``): how far its pose is
        from the truth then, in the fault's record. Its pose is its last tick's: the
        errors are the least against the truth over the :data:`RESTART_TRUTH_WINDOW_S`
        before the answer (a robot turning at full rate turns ~10 degrees in a tick's lag)."""
        rec, old_pid = self._waiting[node]
        truths = self._truths.setdefault(node, [])
        with world.lock:
            truths.append((time.monotonic(), world.world.pose(node)))
        while truths[0][0] < truths[-1][0] - RESTART_TRUTH_WINDOW_S:
            truths.pop(0)
        st = poller.latest(node, max_age_s=0.3)
        if st is None or st.get("pid") == old_pid:
            return
        # the new daemon answers: ask it once more, now, so that its pose (at most a
        # tick or two old) is compared with the truth of the same moments
        st = poller.poll_one(node, socket)
        with world.lock:
            truths.append((time.monotonic(), world.world.pose(node)))
        if st is None or not st.get("pose"):
            return
        del self._waiting[node]
        del self._truths[node]
        p = st["pose"]
        recent = [t for at, t in truths if at >= truths[-1][0] - RESTART_TRUTH_WINDOW_S]
        rec["restart_pose_error_m"] = round(min(math.hypot(p["x_m"] - t.x_m, p["y_m"] - t.y_m)
                                                for t in recent), 4)
        rec["restart_heading_error_deg"] = round(
            min(abs(math.degrees(wrap_angle(p["theta_rad"] - t.theta_rad))) for t in recent), 2)
        resume = ((st.get("parts") or {}).get("wheels") or {}).get("resume") or {}
        rec["resumed"] = bool(resume.get("resumed"))
        rec["resume_reason"] = resume.get("reason")


class RunFaults:
    """The faults still to come in ``run`` (``faults``, in time order) and the
    restarts awaited."""

    def __init__(self, run: TestbedRun, faults: Sequence[Fault]) -> None:
        self.run = run
        self.schedule = FaultSchedule(faults)
        self.restarts = RestartWatch()
        """Killed daemons whose successor's first pose is awaited."""

    def apply_due(self, mission_s: float) -> None:
        """Apply the faults due at ``mission_s`` (s)."""
        for f, node in self.schedule.due(mission_s, self._target):
            self._apply(f, node)

    def check_restarts(self) -> None:
        """Whether the killed daemons' successors answer yet (:class:`RestartWatch`)."""
        run = self.run
        for node in self.restarts.waiting():
            assert run.world is not None and run.poller is not None
            self.restarts.check(node, run.world, run.poller, run.sockets[node])

    def on_path_robot(self) -> str | None:
        """A support robot whose daemon says it is on the path now, if any."""
        run = self.run
        assert run.poller is not None
        for r in (r.id for r in run.scn.robots):
            if (run.poller.latest(r, max_age_s=3.0) or {}).get("on_path"):
                return r
        return None

    def _target(self, f: Fault) -> str | Wait | None:
        """The node ``f`` hits now (:func:`manetd.sim.faults.fault_target`)."""
        run = self.run
        robots = [r.id for r in run.scn.robots]

        def agent_hop() -> str | None:
            assert run.poller is not None
            hop = ((run.poller.latest(run.agent, max_age_s=3.0) or {}).get("path") or {}).get(
                "hop_to_base")
            return None if hop is None else str(hop)

        try:
            return fault_target(f, run.mission_s, robots, self.on_path_robot, agent_hop)
        except ValueError as exc:
            raise TestbedError(str(exc)) from exc

    def _apply(self, f: Fault, node: str | None) -> None:
        """Apply ``f`` to ``node`` (None: the whole mesh)."""
        run = self.run
        now = run.mission_s
        rec: dict[str, Any] = {"at_s": round(now, 2), "action": f.action, "node": node}
        if node is not None and run.poller is not None:
            rec["node_on_path"] = bool((run.poller.latest(node, max_age_s=3.0) or {}).get("on_path"))
        if f.action == "restart_routing":
            assert node is not None
            run.routing[node].restart()
        elif f.action == "kill_manetd":
            assert node is not None
            self.restarts.expect(node, rec, run.manetd[node].pid)
            run.manetd[node].kill()
            relay = node
            run.later(now + f.restart_after_s, lambda: run.restart_manetd(relay))
        elif f.action == "mesh_loss":
            run.extra_loss = f.loss
            rec["loss"] = f.loss
            run.apply_links()
            assert run.emu is not None
            in_range = [run.emu.loss_percent(a, b) for (a, b), v in run.delivery.items() if v > 0]
            rec["min_loss_percent_in_range"] = min(in_range) if in_range else None
        elif f.action == "mesh_loss_clear":
            run.extra_loss = 0.0
            run.apply_links()
        run.acc.faults_done.append(rec)
