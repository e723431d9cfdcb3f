"""A robot's YAML configuration as one frozen, typed object (:class:`DaemonConfig`).

Loaded with :func:`load_config` through :mod:`manetd.yamlconf`, so that every error
names the file, the key and the fix. Sections (see ``configs/robot.yaml``):

``node``
    this node's ``id`` and ``kind`` (``base``, ``agent`` or ``robot``).
``team``
    the ids of the ``base`` and the ``agent`` and the ``roster``: every node's id and
    its mesh address (IPv4 or IPv6); the routing view names nodes through it.
``mesh``
    the mesh ``interface`` and the ``routing`` filter: kernel ``table`` and route
    ``protocol`` (olsrd: its ``RtProto``; babeld: 42), or ``source: static`` with
    fixed ``static_routes`` (bench and tests); ``link_quality``: where the routing
    daemon's link figures (olsrd jsoninfo, babeld's local interface) and the radio's
    signal levels are read.
``beacons``
    UDP ``port``, ``key_file`` (the team key), datagram and rate limits, and the
    beacons' ``delivery``: ``unicast`` to each one-hop neighbour's roster address at
    ``port``, or ``broadcast`` on the mesh interface to every node in radio range.
``control``
    the control loop's ``rate_hz``, what to do without a fresh laser scan.
``drive``
    :class:`manetd.control.unicycle.DriveGeometry` (wheel radius, axle, look-ahead,
    wheel speed limit).
``hardware``
    the ``laser`` and the ``base`` (wheels): backend names (``urg``, ``khepera3``,
    or ``none``: the table of :mod:`manetd.daemon.backends`), pyserial URLs (a
    device, or the pty of a fake device), and the drivers' own settings
    (:class:`manetd.hw.urg_config.UrgConfig`, :class:`manetd.hw.khepera_config.KheperaConfig`).
``localization``
    ``odometry`` (default) or ``ekf`` on a known map.
``status``
    the Unix status socket.
``recording``
    what ``manetd run`` records of its own state (:mod:`manetd.recording`): on by
    default, MCAP files in ``dir`` (the unit's StateDirectory), rotated and bounded.
``view``
    the live team view: the state datagrams to the base, ``manetd view``'s page.
``telemetry``
    ``key_file``: the telemetry key this host's ``manet-telemetry`` (the agent) or
    ``manet-lossd`` (the base) signs or verifies with; empty on the robots, which
    hold none. ``manetd run`` does not read it; ``manetd check-config`` checks it
    as it checks the team key.
``brain``
    :class:`manetd.mission.params.BrainParams` (gains, thresholds, beacon period).
``map``
    the known map (a :mod:`manetd.worldmap` file): the Brain's link prior takes its
    walls (line of sight round corners, a wall's loss), as the simulator gives every
    Brain its scenario's map; empty (default): no map, the prior is plain distance.
``waypoints``, ``initial_pose``
    the agent's waypoints (m) and the pose (m, rad) odometry starts from.

SI units throughout; the unit is in each key's name.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field, replace
from pathlib import Path

from manetd.control.unicycle import DriveGeometry
from manetd.daemon.backends import NO_DEVICE
from manetd.daemon.config_sections import (
    BROADCAST_BIND,
    BeaconSection,
    ControlSection,
    HardwareSection,
    LocalizationSection,
    MeshSection,
    NodeSection,
    PoseSection,
    StatusSection,
    TeamSection,
    TelemetrySection,
    ViewSection,
)
from manetd.hw.obstacles import OBSTACLE_RANGE_M, obstacle_range_problem
from manetd.mission.params import BrainParams
from manetd.recording.section import RecordingSection
from manetd.yamlconf import ConfigError, load_file
from manetd.yamlstrict import quote


@dataclass(frozen=True)
class DaemonConfig:
    """Everything ``manetd run`` needs; see the module docstring for the sections."""

    node: NodeSection
    team: TeamSection
    mesh: MeshSection = field(default_factory=MeshSection)
    beacons: BeaconSection = field(default_factory=BeaconSection)
    control: ControlSection = field(default_factory=ControlSection)
    drive: DriveGeometry = field(default_factory=DriveGeometry)
    hardware: HardwareSection = field(default_factory=HardwareSection)
    localization: LocalizationSection = field(default_factory=LocalizationSection)
    status: StatusSection = field(default_factory=StatusSection)
    telemetry: TelemetrySection = field(default_factory=TelemetrySection)
    recording: RecordingSection = field(default_factory=RecordingSection)
    view: ViewSection = field(default_factory=ViewSection)
    brain: BrainParams = field(default_factory=BrainParams)
    map: str = ""
    initial_pose: PoseSection = field(default_factory=PoseSection)
    waypoints: tuple[tuple[float, float], ...] = ()

    def validate(self) -> None:
        nid, kind = self.node.id, self.node.kind
        if nid not in self.team.roster:
            raise ConfigError("", "node.id", f"{quote(nid)} is not in team.roster",
                              f"add '{nid}: ADDRESS' to team.roster")
        if kind == "base" and nid != self.team.base:
            raise ConfigError("", "node.kind", f"kind base but team.base is {quote(self.team.base)}",
                              f"set team.base: {nid} or node.kind: robot")
        if kind == "agent" and nid != self.team.agent:
            raise ConfigError("", "node.kind", f"kind agent but team.agent is {quote(self.team.agent)}",
                              f"set team.agent: {nid} or node.kind: robot")
        if kind == "robot" and nid in (self.team.base, self.team.agent):
            role = "base" if nid == self.team.base else "agent"
            raise ConfigError("", "node.kind", f"{quote(nid)} is the team's {role} but kind is robot",
                              f"set node.kind: {role}")
        if self.waypoints and kind != "agent":
            raise ConfigError("", "waypoints", f"only the agent follows waypoints (this is a {kind})",
                              "remove waypoints:")
        for dest, hop in self.mesh.routing.static_routes.items():
            for name in (dest, hop):
                if name not in self.team.roster:
                    raise ConfigError("", f"mesh.routing.static_routes.{dest}",
                                      f"{quote(name)} is not in team.roster", "use roster names")
        if self.beacons.delivery == "broadcast" and ipaddress.ip_address(self.own_address).version != 4:
            raise ConfigError("", "beacons.delivery", f"broadcast needs an IPv4 roster address, "
                              f"{nid} has {self.own_address}", "use delivery: unicast")
        if self.beacons.bind_address:
            own = ipaddress.ip_address(self.team.roster[nid])
            if ipaddress.ip_address(self.beacons.bind_address).version != own.version:
                raise ConfigError("", "beacons.bind_address", "is not the same IP version as the roster",
                                  "bind an address of the roster's family")
        problem = obstacle_range_problem(self.control.obstacle_range_m, self.brain.wall_threshold_m)
        if problem is not None:
            raise ConfigError("", "control.obstacle_range_m", problem,
                              f"set it to at least brain.wall_threshold_m (default {OBSTACLE_RANGE_M} m)")
        if self.localization.mode == "ekf" and (self.hardware.laser.backend == NO_DEVICE or not self.mobile):
            raise ConfigError("", "localization.mode", "ekf needs wheels (odometry) and a laser",
                              "use mode: odometry or configure both devices")
        if kind != "base" and self.hardware.base.backend == NO_DEVICE:
            raise ConfigError("", "hardware.base.backend", f"a {kind} needs wheels, got none",
                              "use khepera3")
        k = self.hardware.base.khepera
        if self.hardware.base.backend == "khepera3":
            if abs(k.axle_m - self.drive.axle_m) > 1e-6:
                raise ConfigError("", "hardware.base.khepera.axle_m",
                                  f"{k.axle_m} m differs from drive.axle_m {self.drive.axle_m} m",
                                  "calibrate once and write the same axle length in both")
            if abs(k.wheel_diameter_m - 2.0 * self.drive.wheel_radius_m) > 1e-6:
                raise ConfigError("", "hardware.base.khepera.wheel_diameter_m",
                                  f"{k.wheel_diameter_m} m is not 2 x drive.wheel_radius_m "
                                  f"({self.drive.wheel_radius_m} m)",
                                  "write the same wheel size in both")

    @property
    def own_address(self) -> str:
        """This node's mesh address from the roster."""
        return self.team.roster[self.node.id]

    @property
    def beacon_bind(self) -> tuple[str, int]:
        """(address, port) the beacon socket binds: ``beacons.bind_address``, else
        ``0.0.0.0`` with ``delivery: broadcast`` (a socket bound to a unicast address
        hears no broadcast), else the roster address."""
        b = self.beacons
        return (b.bind_address or (BROADCAST_BIND if b.delivery == "broadcast" else self.own_address), b.port)

    @property
    def mobile(self) -> bool:
        """True when this node has wheels to drive."""
        return self.hardware.base.backend != NO_DEVICE


def load_config(path: str | Path) -> DaemonConfig:
    """Read and validate a robot configuration; :class:`ConfigError` names file, key, fix.

    A relative ``beacons.key_file``, ``telemetry.key_file``, ``localization.map``,
    ``map`` or ``recording.dir`` is taken relative to the configuration file's folder.
    """
    cfg = load_file(DaemonConfig, path)
    here = Path(path).parent
    beacons, loc, tele = cfg.beacons, cfg.localization, cfg.telemetry
    if not Path(beacons.key_file).is_absolute():
        beacons = replace(beacons, key_file=str(here / beacons.key_file))
    if tele.key_file and not Path(tele.key_file).is_absolute():
        tele = replace(tele, key_file=str(here / tele.key_file))
    if loc.map and not Path(loc.map).is_absolute():
        loc = replace(loc, map=str(here / loc.map))
    rec = cfg.recording
    if rec.dir and not Path(rec.dir).is_absolute():
        rec = replace(rec, dir=str(here / rec.dir))
    known = cfg.map if not cfg.map or Path(cfg.map).is_absolute() else str(here / cfg.map)
    return replace(cfg, beacons=beacons, localization=loc, telemetry=tele, recording=rec, map=known)
