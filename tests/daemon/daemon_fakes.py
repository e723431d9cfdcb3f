"""In-test fakes of the daemon's parts (manetd.daemon.core protocols), sharing one event log."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manetd.daemon.config import DaemonConfig
from manetd.daemon.parts import LaserScan, Parts
from manetd.geometry import Obstacle, Pose
from manetd.mission.contract import BrainInputs
from manetd.mission.messages import Message, NodeId
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.yamlconf import build


class EventLog(list[str]):
    """Ordered record of what the parts saw ('wheels.stop', 'link.close', ...)."""


class FakePart:
    name = "part"

    def __init__(self, log: EventLog) -> None:
        self.log = log
        self.closed = 0
        self.fail_open: Exception | None = None

    async def open(self) -> None:
        if self.fail_open is not None:
            raise self.fail_open
        self.log.append(f"{self.name}.open")

    async def run(self) -> None:
        await asyncio.Event().wait()

    async def close(self) -> None:
        self.closed += 1
        self.log.append(f"{self.name}.close")

    def snapshot(self) -> Mapping[str, Any]:
        return {"closed": self.closed}


class FakeWheels(FakePart):
    name = "wheels"

    def __init__(self, log: EventLog) -> None:
        super().__init__(log)
        self.wire: list[tuple[float, float]] = []
        self.hang = False
        self.ok = True
        self.beliefs: list[Pose] = []
        self.resumed_from: tuple[Pose, tuple[float, float]] | None = None
        self.travel = (0.3, 0.4)
        """What :meth:`travel_m` reads (m, left and right)."""

    def pose(self) -> Pose:
        return Pose(1.0, 2.0, 0.5)

    def travel_m(self) -> tuple[float, float]:
        return self.travel

    async def command(self, left_mps: float, right_mps: float) -> None:
        if self.hang:
            await asyncio.Event().wait()
        self.wire.append((left_mps, right_mps))

    async def stop(self) -> None:
        self.wire.append((0.0, 0.0))
        self.log.append("wheels.stop")

    def healthy(self) -> bool:
        return self.ok

    def remember(self, belief: Pose) -> None:
        self.beliefs.append(belief)

    def resumed(self) -> tuple[Pose, tuple[float, float]] | None:
        return self.resumed_from


class FakeLaser(FakePart):
    name = "laser"

    def __init__(self, log: EventLog) -> None:
        super().__init__(log)
        self.scan: LaserScan | None = None

    def put(self, stamp_s: float) -> None:
        self.scan = LaserScan(np.array([1.0, 1.0]), np.array([-0.1, 0.1]), stamp_s)

    def latest(self) -> LaserScan | None:
        return self.scan


class FakeRoutes(FakePart):
    name = "routes"

    def __init__(self, log: EventLog, view: RouteView) -> None:
        super().__init__(log)
        self.current = view

    def view(self) -> RouteView:
        return self.current


class FakeLink(FakePart):
    name = "link"

    def __init__(self, log: EventLog) -> None:
        super().__init__(log)
        self.inbox: list[Message] = []
        self.sent: list[tuple[NodeId | None, Message]] = []

    def drain(self) -> list[Message]:
        out, self.inbox = self.inbox, []
        return out

    def send(self, dest: NodeId | None, msg: Message, routes: RouteView) -> None:
        self.sent.append((dest, msg))

    def rejected(self) -> Mapping[str, int]:
        return {"bad_mac": 3}


@dataclass(frozen=True)
class FakeOutgoing:
    dest: NodeId | None
    msg: Message


@dataclass(frozen=True)
class FakeDecision:
    vx_mps: float
    vy_mps: float
    outbox: tuple[FakeOutgoing, ...] = ()
    role: Role = Role.ON_PATH
    on_path: bool = True
    predecessor: NodeId | None = "base"
    successor: NodeId | None = "agent"
    help_requests_sent: int = 0


@dataclass
class FakeDecider:
    """Steps at fixed velocity; records step times; can block the loop or raise."""

    vx_mps: float = 0.1
    vy_mps: float = 0.0
    times: list[float] = field(default_factory=list)
    inboxes: list[int] = field(default_factory=list)
    link_obs: list[dict[str, Any]] = field(default_factory=list)
    block_at: int = -1
    block_s: float = 0.0
    raise_from: int = -1
    want: int = 0
    reached: asyncio.Event = field(default_factory=asyncio.Event)

    def step(self, now_s: float, inputs: BrainInputs) -> FakeDecision:
        self.times.append(now_s)
        self.link_obs.append(dict(inputs.link_obs))
        self.inboxes.append(len(inputs.inbox))
        n = len(self.times)
        if self.want and n >= self.want:
            self.reached.set()
        if n == self.block_at:
            time.sleep(self.block_s)  # a hung tick: blocks the whole event loop
        if 0 <= self.raise_from <= n:
            raise RuntimeError("decider bug")
        return FakeDecision(self.vx_mps, self.vy_mps)

    def snapshot(self) -> Mapping[str, Any]:
        return {"steps": len(self.times)}

    async def wait_steps(self, n: int) -> None:
        self.want = len(self.times) + n
        self.reached.clear()
        await self.reached.wait()


@dataclass
class FakeSet:
    log: EventLog
    wheels: FakeWheels
    laser: FakeLaser
    routes: FakeRoutes
    link: FakeLink
    decider: FakeDecider

    def parts(self, with_laser: bool = True) -> Parts:
        return Parts(decider=self.decider, routes=self.routes, link=self.link, wheels=self.wheels,
                     laser=self.laser if with_laser else None,
                     obstacles=lambda scan, pose: [Obstacle.point(pose.x_m + 1.0, pose.y_m)])


def make_fakes() -> FakeSet:
    log = EventLog()
    view = RouteView({"base": "base", "agent": "base"})
    return FakeSet(log, FakeWheels(log), FakeLaser(log), FakeRoutes(log, view), FakeLink(log),
                   FakeDecider())


def config_data(tmp: Path, **over: Any) -> dict[str, Any]:
    """A robot configuration (plain data) with its sockets under ``tmp``."""
    data: dict[str, Any] = {
        "node": {"id": "r1", "kind": "robot"},
        "team": {"base": "base", "agent": "agent",
                 "roster": {"base": "127.0.0.1", "agent": "127.0.0.2", "r1": "127.0.0.3"}},
        "mesh": {"interface": "lo",
                 "routing": {"source": "static", "static_routes": {"base": "base", "agent": "base"}}},
        "control": {"rate_hz": 50.0},
        "status": {"socket": str(tmp / "status.sock"), "request_timeout_s": 0.2},
    }
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(data.get(k), dict):
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    return data


def make_config(tmp: Path, **over: Any) -> DaemonConfig:
    return build(DaemonConfig, config_data(tmp, **over), "test.yaml")
