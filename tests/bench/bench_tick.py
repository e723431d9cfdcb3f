"""One full control tick of an on-path robot: ``Brain.step`` (5 neighbours in the
table, a few laser obstacles, its path message and the neighbours' beacons in the
inbox, each with its counter and a link report on 5 nodes, this one among them) then
``point_velocity_to_wheels``; reference in the same run: the same NSB
stack (the tick's tasks and active avoidance tasks) solved with ``nsb_reference``
(numpy pinv). Targets: tick <= reference / 5 and <= 40 us median; the link-quality
rules (``link_awareness: quality``, the default) cost at most 10 us a tick more than
the paper's distance rules on the same inputs."""

from __future__ import annotations

import dataclasses
import itertools
import os
from collections.abc import Callable

from tables import Table, median_time_s

from manetd.control.nsb import nsb_reference
from manetd.control.unicycle import DriveGeometry, point_velocity_to_wheels
from manetd.geometry import Obstacle, Pose
from manetd.mission.brain import Brain, BrainInputs
from manetd.mission.messages import BEACON_SEQ_MODULUS, Beacon, Message, PathMsg
from manetd.mission.params import BrainParams
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView

REPEAT = 3000
WARMUP = 300
DT_S = 0.1

POSE = Pose(10.0, 0.3, 0.2)
NEIGHBOURS = {  # name -> (x, y, role): predecessor r0, successor r2, three off-path robots
    "r0": (0.0, 0.0, Role.ON_PATH), "r2": (20.0, 1.0, Role.ON_PATH),
    "r3": (10.6, 0.6, Role.OFF_PATH), "r4": (8.0, -3.0, Role.OFF_PATH), "r5": (12.0, 4.0, Role.OFF_PATH),
}
ROUTES = RouteView({"base": "r0", "r0": "r0", "agent": "r2", "r2": "r2", "r3": "r3", "r4": "r4", "r5": "r5"})
OBSTACLES = (Obstacle(9.0, 0.0, 11.0, 0.0), Obstacle(9.0, 2.0, 11.0, 2.0),
             Obstacle(11.5, -1.0, 11.5, 3.0), Obstacle.point(10.2, 0.9))
GEOM = DriveGeometry()


def beacons(t: float, seq: int = 0) -> tuple[Message, ...]:
    """The neighbours' beacons: counter ``seq`` (modulo its range), each reporting on
    this node and the other neighbours it hears."""
    out: list[Message] = []
    for n, (x, y, role) in NEIGHBOURS.items():
        ids = ("r1", *[m for m in NEIGHBOURS if m != n])
        out.append(Beacon(n, t, x, y, 0.0, 0.0, 0.0, role, role is Role.ON_PATH, None, None, None, None,
                          seq % BEACON_SEQ_MODULUS, ids, (90, 80, 100, 70, 95)[:len(ids)]))
    return tuple(out)


def make_tick(with_inbox: bool, params: BrainParams | None = None) -> tuple[Brain, Callable[[], object]]:
    """A robot on the path with 5 neighbours in its table, and its tick function.

    ``with_inbox``: ticks 0.1 s apart, each with the 5 neighbours' beacons and the
    path message in the inbox and its own beacon and forwarded path message out (a
    10 Hz control loop). Otherwise: ticks 0.1 ms apart with an empty inbox, so the
    table and the path membership stay fresh through the run (Brain.step alone).
    """
    brain = Brain("r1", "robot", "base", "agent", params or BrainParams())
    clock = itertools.count(5)
    n = REPEAT + WARMUP + 2 * 5000 + 10
    inboxes = [(*beacons(0.0, k), PathMsg("r2", "agent", k + 1, 0.0, ("agent", "r2"))) for k in range(n)]
    for k in range(5):  # fill the table and join the path
        brain.step(k * 1e-4, BrainInputs(POSE, ROUTES, inboxes[k], OBSTACLES))
    quiet: tuple[Message, ...] = ()
    dt = DT_S if with_inbox else 1e-4

    def tick() -> tuple[float, float]:
        k = next(clock)
        o = brain.step(k * dt, BrainInputs(POSE, ROUTES, inboxes[k] if with_inbox else quiet, OBSTACLES))
        return point_velocity_to_wheels(o.vx_mps, o.vy_mps, POSE.theta_rad, GEOM)

    return brain, tick


def run() -> list[Table]:
    table = Table("control tick: Brain.step (on path, 5 neighbours, 4 obstacles) + wheels")
    brain, tick = make_tick(with_inbox=True)
    t_tick = median_time_s(tick, REPEAT, WARMUP)
    snap = brain.snapshot()
    assert snap["role"] == "on_path", snap["role"]
    links = [(n["rx"], n["tx"]) for n in snap["neighbours"]]  # type: ignore[attr-defined]
    assert len(links) == 5 and all(rx == 1.0 and tx is not None for rx, tx in links), links
    quiet_brain, quiet_tick = make_tick(with_inbox=False)
    t_quiet = median_time_s(quiet_tick, REPEAT, WARMUP)
    assert quiet_brain.snapshot()["role"] == "on_path"
    stack = list(brain.last_stack)  # the tick's own tasks: avoidance on top, then the on-path pair

    def reference() -> object:
        v = nsb_reference(stack)
        return point_velocity_to_wheels(float(v[0]), float(v[1]), POSE.theta_rad, GEOM)

    t_ref = median_time_s(reference, REPEAT, WARMUP)
    _, distance_tick = make_tick(True, dataclasses.replace(BrainParams(), link_awareness="distance"))
    t_distance = median_time_s(distance_tick, REPEAT, WARMUP)
    t_tick2 = median_time_s(tick, REPEAT, WARMUP)  # again, beside the distance run
    extra = t_tick2 - t_distance
    table.add("active avoidance tasks", snap["avoidance_active"], "", "", None, "d")  # type: ignore[arg-type]
    table.add("tick, inbox of 5 beacons + path message", t_tick * 1e6, "us", "<= 40 us", t_tick <= 40e-6)
    table.add("tick, table filled, empty inbox", t_quiet * 1e6, "us", "<= 40 us", t_quiet <= 40e-6)
    table.add(f"reference: nsb_reference on the same {len(stack)} tasks + wheels", t_ref * 1e6, "us")
    table.add("tick, distance rules (link_awareness: distance)", t_distance * 1e6, "us")
    table.add("link-quality rules' cost: tick - distance tick", extra * 1e6, "us", "<= 10 us", extra <= 10e-6)
    table.add("tick / reference", t_tick / t_ref, "", "<= 0.2", t_tick / t_ref <= 0.2)
    table.add("tick, empty inbox / reference", t_quiet / t_ref, "", "<= 0.2", t_quiet / t_ref <= 0.2)
    table.add("load average (1 min) during the run", os.getloadavg()[0], "", "", None, ".2f")
    return [table]
