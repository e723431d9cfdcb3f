"""The real parts of a :class:`manetd.daemon.core.Daemon`, built from a :class:`DaemonConfig`.

- the decision core: :class:`manetd.mission.brain.Brain` itself (the daemon's
  ``Decider`` is the Brain's contract, :mod:`manetd.mission.contract`);
- :class:`~manetd.daemon.devices.KheperaWheels` and :class:`~manetd.daemon.devices.UrgLaser`
  (:mod:`manetd.daemon.devices`): the wheels and the laser over the hw drivers;
- :class:`StaticRoutes`: a fixed routing view (``mesh.routing.source: static``);
- :func:`link_figures`: a :class:`manetd.net.linkreader.LinkReader` of the routing
  daemon's and the radio's link figures (``mesh.link_quality``), the Brain's ``link_obs``;
- routes from :class:`manetd.net.netlink.NetlinkRouteSource`, messages through
  :class:`manetd.net.link.UdpLink` (:func:`message_link`: beacons by broadcast on the
  mesh interface or unicast to each one-hop neighbour's roster address,
  ``beacons.delivery``; path and help messages to the node the Brain names).

:func:`build_parts` joins them, the devices through the backend table
(:mod:`manetd.daemon.backends`: :func:`khepera_wheels`, :func:`urg_laser`). Devices
are named by pyserial URL, so a fake device on a pseudo-terminal
(``manetd.hw.fake_khepera``, ``manetd.hw.fake_urg``) is used exactly as a real port.
"""

from __future__ import annotations

import dataclasses
import ipaddress
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from manetd.daemon.backends import NO_DEVICE, load_laser, load_wheels
from manetd.daemon.config import DaemonConfig
from manetd.daemon.devices import KheperaWheels, UrgLaser
from manetd.daemon.parts import LaserScan, ObstacleFn, Parts
from manetd.geometry import FloatArray, Obstacle, Pose
from manetd.loc.params import LocParams
from manetd.loc.wheelekf import WheelEkf
from manetd.mission.brain import Brain
from manetd.mission.messages import NodeId
from manetd.mission.routeview import RouteView
from manetd.net.linkreader import LinkReader

if TYPE_CHECKING:
    from manetd.net.link import UdpLink


class StaticRoutes:
    """A routing view that never changes (bench, tests, a wired bring-up)."""

    def __init__(self, next_hop: Mapping[str, str]) -> None:
        self._view = RouteView(dict(next_hop))

    async def open(self) -> None:
        return None

    async def run(self) -> None:
        return None

    async def close(self) -> None:
        return None

    def view(self) -> RouteView:
        return self._view

    def snapshot(self) -> Mapping[str, Any]:
        return {"source": "static", "destinations": len(self._view.next_hop)}


class EkfLocalizer:
    """Odometry corrected by laser lines on a known map: the wheels' travel and the
    fresh scans into :class:`manetd.loc.wheelekf.WheelEkf`, as the simulator feeds it.

    Each tick the wheel travel since the last tick is the prediction (on the robot's
    axle ``axle_m``, m); each new scan an update. A scan the filter refuses is
    counted and leaves the estimate to odometry.
    """

    def __init__(self, map_path: str, initial: Pose, params: LocParams, axle_m: float) -> None:
        from manetd.worldmap import load_map

        self.filter = WheelEkf(load_map(map_path), initial, params, axle_m)
        self.ekf = self.filter.ekf
        self._last_stamp_s: float | None = None

    def resume(self, belief: Pose, travel_m: tuple[float, float]) -> None:
        """Start again from ``belief``, the estimate when the wheels had travelled
        ``travel_m`` (a previous daemon's, :mod:`manetd.hw.posestate`): the next
        update predicts the travel from there on. The covariance restarts from the
        params' initial one."""
        self.filter.resume(belief, travel_m)

    def update(self, travel_m: tuple[float, float], scan: LaserScan | None) -> Pose:
        self.filter.travel(travel_m)
        if scan is not None and scan.stamp_s != self._last_stamp_s:
            self._last_stamp_s = scan.stamp_s
            self.filter.scan(scan.ranges_m, scan.angles_rad)
        return self.filter.pose

    def covariance(self) -> FloatArray:
        """The EKF's covariance of (x_m, y_m, theta_rad) (m^2, m rad, rad^2)."""
        return self.ekf.covariance

    def snapshot(self) -> Mapping[str, Any]:
        return {"mode": "ekf", "updates": self.filter.updates, "refused_scans": self.filter.refused,
                "health": self.ekf.health().as_dict()}


def khepera_wheels(cfg: DaemonConfig) -> KheperaWheels:
    """Backend ``khepera3`` (:mod:`manetd.daemon.backends`): ``hardware.base``."""
    base, ip = cfg.hardware.base, cfg.initial_pose
    return KheperaWheels(base.url, base.khepera, Pose(ip.x_m, ip.y_m, ip.theta_rad),
                         stale_s=max(0.25, 5.0 / cfg.control.rate_hz), node=cfg.node.id,
                         state_file=base.state_file)


def urg_laser(cfg: DaemonConfig) -> UrgLaser:
    """Backend ``urg`` (:mod:`manetd.daemon.backends`): ``hardware.laser``."""
    laser = cfg.hardware.laser
    return UrgLaser(laser.url, dataclasses.replace(laser.urg, interval=laser.scan_interval))


def brain(cfg: DaemonConfig) -> Brain:
    """This node's :class:`manetd.mission.brain.Brain` from ``cfg`` (id, kind, team,
    ``brain:`` parameters, waypoints, the walls of the known ``map``)."""
    from manetd.worldmap import load_map

    walls = tuple(tuple(w) for w in load_map(cfg.map).walls.tolist()) if cfg.map else ()
    return Brain(cfg.node.id, cfg.node.kind, cfg.team.base, cfg.team.agent, cfg.brain,
                 waypoints=cfg.waypoints, walls=walls)


def message_link(cfg: DaemonConfig, key: bytes) -> UdpLink:
    """The signed message link of ``cfg`` (``beacons``, ``mesh.interface``) with team key
    ``key``: beacons by unicast or broadcast (``beacons.delivery``); opens nothing."""
    from manetd.net.beacons import BeaconCodec
    from manetd.net.beacons_verify import BeaconVerifier
    from manetd.net.link import UdpLink
    from manetd.net.routes import roster_by_address

    b, roster = cfg.beacons, cfg.team.roster
    codec = BeaconCodec(key, cfg.node.id, max_datagram_bytes=b.max_datagram_bytes)
    verifier = BeaconVerifier(key, roster, self_id=cfg.node.id, source_addresses=roster_by_address(roster),
                              rate_hz=b.max_rate_per_source_hz, burst=b.max_rate_per_source_hz,
                              max_datagram_bytes=b.max_datagram_bytes)
    own = str(ipaddress.ip_address(cfg.own_address))  # as the kernel writes a datagram's source
    return UdpLink(codec, verifier, roster, b.port, cfg.beacon_bind, inbox_max=b.inbox_max,
                   interface=cfg.mesh.interface, broadcast=own if b.delivery == "broadcast" else None)


def build_parts(cfg: DaemonConfig) -> Parts:
    """The parts ``cfg`` names. Reads the team key (:class:`TeamKeyError` if unusable);
    opens nothing (the daemon opens the parts in order)."""
    from manetd.net.beacons import load_team_key
    from manetd.net.routes import RouteFilter, roster_by_address

    key = load_team_key(cfg.beacons.key_file)
    by_address = roster_by_address(cfg.team.roster)
    link = message_link(cfg, key)

    routing = cfg.mesh.routing
    routes: Any
    if routing.source == "static":
        routes = StaticRoutes(routing.static_routes)
    else:
        from manetd.net.netlink import NetlinkRouteSource

        routes = NetlinkRouteSource(by_address, RouteFilter(routing.table, routing.protocol),
                                    self_id=cfg.node.id)

    ip = cfg.initial_pose
    hw = cfg.hardware
    wheels = None if hw.base.backend == NO_DEVICE else load_wheels(hw.base.backend)(cfg)
    laser = None if hw.laser.backend == NO_DEVICE else load_laser(hw.laser.backend)(cfg)
    obstacles = None if laser is None else laser_obstacles(cfg)

    localizer = None
    if cfg.localization.mode == "ekf":
        localizer = EkfLocalizer(cfg.localization.map, Pose(ip.x_m, ip.y_m, ip.theta_rad),
                                 cfg.localization.ekf, cfg.drive.axle_m)
    recorder = None
    if cfg.recording.enabled:
        from manetd.daemon.recorder import Recorder

        recorder = Recorder(cfg)
    view = None
    if cfg.view.enabled and cfg.node.kind != "base":
        from manetd.daemon.view_sender import TeamStateSender

        view = TeamStateSender(cfg, key)
    return Parts(decider=brain(cfg), routes=routes, link=link, wheels=wheels, laser=laser,
                 obstacles=obstacles, localizer=localizer, links=link_figures(cfg, by_address),
                 recorder=recorder, view=view)


def laser_obstacles(cfg: DaemonConfig) -> ObstacleFn:
    """Obstacles (world frame, m) of a laser scan at a pose: what the recent scans saw,
    for the sector behind the laser too (as the simulator), ``hardware.laser`` mount and
    range, ``control.obstacle_range_m`` and ``control.max_obstacles``."""
    from manetd.hw.obstacle_memory import ObstacleMemory

    hw = cfg.hardware
    m = hw.laser.mount
    mount = Pose(m.x_m, m.y_m, m.theta_rad)
    max_range = min(hw.laser.max_range_m, cfg.control.obstacle_range_m)
    max_obstacles = cfg.control.max_obstacles

    # what the recent scans saw, for the sector behind the laser (as the simulator)
    memory = ObstacleMemory(1, max_range, mount=mount)

    def obstacles(scan: LaserScan, pose: Pose) -> Sequence[Obstacle]:
        ranges = np.asarray(scan.ranges_m, dtype=np.float64).reshape(1, -1)
        return memory.obstacles((0,), ranges, scan.angles_rad, [pose], scan.stamp_s,
                                max_obstacles=max_obstacles)[0]

    return obstacles


def link_figures(cfg: DaemonConfig, by_address: Mapping[str, NodeId]) -> LinkReader | None:
    """The reader of the routing daemon's and the radio's link figures that
    ``mesh.link_quality`` names, or None when it names none."""
    lq = cfg.mesh.link_quality
    source = "none" if lq.source == "none" or cfg.mesh.routing.source == "static" else cfg.mesh.routing.daemon
    interface = cfg.mesh.interface if lq.signal else None
    if source == "none" and interface is None:
        return None
    endpoint = lq.olsrd_jsoninfo if source == "olsrd" else lq.babeld_local
    return LinkReader(source, by_address, endpoint=endpoint, interface=interface,
                      poll_s=lq.poll_interval_s, timeout_s=lq.timeout_s, stale_s=lq.stale_s)
