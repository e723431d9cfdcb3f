"""The agent: waypoints out and back, path messages, halt on route loss, turn back
after the reconnect timeout, resume on reconnection."""

from __future__ import annotations

import math

import pytest

from manetd.geometry import Pose
from manetd.mission.brain import Brain, BrainInputs, BrainOutputs
from manetd.mission.messages import Beacon, PathMsg
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

CONNECTED = RouteView({"r1": "r1", "base": "r1"})
CUT = RouteView({})


def beacon(sender: str, t: float, x: float, y: float) -> Beacon:
    return Beacon(sender, t, x, y, 0.0, 0.0, 0.0, Role.ON_PATH, True, "base", "agent", "base", "agent")


def run(brain: Brain, t0: float, t1: float, pose: Pose, routes: RouteView,
        dt: float = 0.1) -> list[tuple[float, BrainOutputs]]:
    outs = []
    for k in range(round((t1 - t0) / dt)):
        t = round(t0 + k * dt, 9)
        inbox = (beacon("r1", t, -5.0, 1.0),) if routes is CONNECTED else ()
        outs.append((t, brain.step(t, BrainInputs(pose, routes, inbox))))
    return outs


def towards(o: BrainOutputs, frm: tuple[float, float], to: tuple[float, float]) -> bool:
    want = math.atan2(to[1] - frm[1], to[0] - frm[0])
    return (math.hypot(o.vx_mps, o.vy_mps) > 0.1
            and abs(math.remainder(math.atan2(o.vy_mps, o.vx_mps) - want, 2 * math.pi)) < 1e-6)


def test_halts_on_route_loss_then_turns_back_after_the_timeout_then_resumes() -> None:
    brain = Brain("agent", "agent", "base", "agent", BrainParams(agent_reconnect_timeout_s=5.0),
                  waypoints=[(10.0, 0.0)])
    pose = Pose(2.0, 0.0, 0.0)
    outs = run(brain, 0.0, 1.0, pose, CONNECTED)
    last = outs[-1][1]
    assert last.role is Role.AGENT and last.on_path and last.predecessor == "r1"
    assert towards(last, (2.0, 0.0), (10.0, 0.0))
    paths = [og for _, o in outs for og in o.outbox if isinstance(og.msg, PathMsg)]
    assert len(paths) == 10 and {og.dest for og in paths} == {"r1"}
    assert [og.msg.seq for og in paths] == list(range(1, 11))  # type: ignore[union-attr]

    halted = run(brain, 1.0, 5.9, pose, CUT)
    for _, o in halted:
        assert o.role is Role.AGENT_HALTED and (o.vx_mps, o.vy_mps) == (0.0, 0.0)
        assert not any(isinstance(og.msg, PathMsg) for og in o.outbox)
    beacons = [og.msg for _, o in halted for og in o.outbox if isinstance(og.msg, Beacon)]
    assert len(beacons) == len(halted)  # still announcing its position every 0.1 s
    assert all((b.x_m, b.y_m, b.role) == (2.0, 0.0, Role.AGENT_HALTED) for b in beacons)

    back = run(brain, 6.0, 6.5, pose, CUT)
    for _, o in back:
        assert o.role is Role.AGENT_RETURNING
        assert o.target == (-5.0, 1.0)  # the predecessor's last known position
        assert towards(o, (2.0, 0.0), (-5.0, 1.0))

    again = run(brain, 6.5, 6.7, pose, CONNECTED)[-1][1]
    assert again.role is Role.AGENT and towards(again, (2.0, 0.0), (10.0, 0.0))


def test_waypoints_in_order_then_back_by_the_same_ones_to_the_start() -> None:
    wps = [(4.0, 0.0), (4.0, 3.0), (0.0, 3.0)]
    brain = Brain("agent", "agent", "base", "agent", BrainParams(v_max_mps=1.0), waypoints=wps)
    x, y = 0.0, 0.0
    targets: list[tuple[float, float]] = []
    for k in range(2000):
        t = k * 0.1
        o = brain.step(t, BrainInputs(Pose(x, y, 0.0), CONNECTED, (beacon("r1", t, -1.0, -1.0),)))
        if o.target is not None and (not targets or targets[-1] != o.target):
            targets.append(o.target)
        x += o.vx_mps * 0.1
        y += o.vy_mps * 0.1
    assert targets == [(4.0, 0.0), (4.0, 3.0), (0.0, 3.0), (4.0, 3.0), (4.0, 0.0), (0.0, 0.0)]
    assert (x, y) == pytest.approx((0.0, 0.0), abs=0.3)
    assert brain.route.done
