"""The parts a robot's :class:`~manetd.daemon.core.Daemon` joins (:class:`Parts`), each
reached through a small protocol: the wheels (odometry and wheel commands, m/s), the
laser (:class:`LaserScan`: m, rad, s), the routing view, the message link to one-hop
neighbours and its link figures, the localizer and the recorders. The real ones:
:mod:`manetd.daemon.wiring`; in-test fakes implement the same protocols.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from manetd.geometry import FloatArray, Obstacle, Pose
from manetd.mission.contract import Decider
from manetd.mission.linkquality import LinkObservation
from manetd.mission.messages import Message, NodeId
from manetd.mission.routeview import RouteView


@dataclass(frozen=True, slots=True)
class LaserScan:
    """One scan: beam ranges (m) and angles (rad, sensor frame); ``stamp_s`` loop time (s)."""

    ranges_m: FloatArray
    angles_rad: FloatArray
    stamp_s: float


class Part(Protocol):
    """What every part provides: ``open`` (ports/sockets ready), ``run`` (background
    work until cancelled; may return at once) and an idempotent ``close``."""

    async def open(self) -> None: ...

    async def run(self) -> None: ...

    async def close(self) -> None: ...

    def snapshot(self) -> Mapping[str, Any]: ...


class Wheels(Part, Protocol):
    """The robot's base: odometry pose and wheel speed commands (m/s)."""

    def pose(self) -> Pose: ...

    def travel_m(self) -> tuple[float, float]:
        """Signed travel (m) of the left and right wheel since ``open``, of the same
        reading as the last :meth:`pose` (what the EKF predicts from)."""
        ...

    async def command(self, left_mps: float, right_mps: float) -> None: ...

    async def stop(self) -> None:
        """Zero wheel speed on the wire (also when a command is in flight)."""
        ...

    def healthy(self) -> bool:
        """True while commands reach the wheels."""
        ...

    def remember(self, belief: Pose) -> None:
        """The pose the Brain was given this tick, computed from the last :meth:`pose`:
        kept (with the encoder reading it came from) for a daemon that restarts."""
        ...

    def resumed(self) -> tuple[Pose, tuple[float, float]] | None:
        """After ``open``: the belief a previous daemon left and the wheels took up
        (:meth:`pose` continues from its odometry), with the :meth:`travel_m` it
        belongs to; None without one."""
        ...


class Laser(Part, Protocol):
    def latest(self) -> LaserScan | None: ...


class Routes(Part, Protocol):
    def view(self) -> RouteView: ...


class LinkFigures(Part, Protocol):
    """What the routing daemon and the radio say of each neighbour's link
    (``manetd.net.linkreader.LinkReader``)."""

    def view(self) -> Mapping[NodeId, LinkObservation]: ...


class Link(Part, Protocol):
    """Messages to and from nodes (beacons, path, help)."""

    def drain(self) -> list[Message]:
        """Messages accepted since the last call, oldest first."""
        ...

    def send(self, dest: NodeId | None, msg: Message, routes: RouteView) -> None:
        """To ``dest``, or to every one-hop neighbour of ``routes`` when None. Never blocks."""
        ...

    def rejected(self) -> Mapping[str, int]:
        """Rejected datagrams by reason."""
        ...


class Localizer(Protocol):
    """Pose estimate from wheel travel and laser scans (``manetd.loc.wheelekf``)."""

    def update(self, travel_m: tuple[float, float], scan: LaserScan | None) -> Pose:
        """The pose (m, rad) given the wheels' travel so far (m, left and right,
        :meth:`Wheels.travel_m`) and a fresh scan (or None)."""
        ...

    def resume(self, belief: Pose, travel_m: tuple[float, float]) -> None:
        """Start again from ``belief``, the estimate of a previous daemon when the
        wheels had travelled ``travel_m`` (the travel from there on is predicted)."""
        ...

    def snapshot(self) -> Mapping[str, Any]: ...


class TickRecorder(Part, Protocol):
    """Records the daemon's state after every tick; never raises, never blocks."""

    def sample(self, daemon: Any, now_s: float) -> None: ...


ObstacleFn = Callable[[LaserScan, Pose], Sequence[Obstacle]]


@dataclass
class Parts:
    """The parts one daemon joins. ``wheels``/``laser`` are None on a node without
    them (the base). ``obstacles`` turns a scan into world-frame obstacles;
    ``localizer`` (optional) corrects the odometry pose with the scans; ``links``
    (optional) polls the routing daemon's and the radio's link figures; ``recorder``
    (optional, :class:`manetd.daemon.recorder.Recorder`) records every tick; ``view``
    (optional, :class:`manetd.daemon.view_sender.TeamStateSender`) tells the base."""

    decider: Decider
    routes: Routes
    link: Link
    wheels: Wheels | None = None
    laser: Laser | None = None
    obstacles: ObstacleFn | None = None
    localizer: Localizer | None = None
    links: LinkFigures | None = None
    recorder: TickRecorder | None = None
    view: TickRecorder | None = None
