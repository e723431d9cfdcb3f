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
    UDP ``port``, ``key_file`` (the team key), datagram and rate limits. Beacons go
    by unicast to each one-hop neighbour's roster address at ``port``.
``control``
    the control loop's ``rate_hz``, what to do without a fresh laser scan.
``drive``
    :class:`manetd.control.unicycle.DriveGeometry` (wheel radius, axle, look-ahead,
    wheel speed limit).
``hardware``
    the ``laser`` and the ``base`` (wheels): backend names (``urg``, ``khepera3``,
    or ``none``: the table of :mod:`manetd.daemon.backends`), pyserial URLs (a
    device, or the pty of a fake device), and the drivers' own settings (:class:`manetd.hw.urg.UrgConfig`,
    :class:`manetd.hw.khepera_config.KheperaConfig`).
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
from typing import Literal

from manetd.control.guard import BlindGuard
from manetd.control.unicycle import DriveGeometry
from manetd.daemon.backends import NO_DEVICE, check_backend
from manetd.daemon.status import DEFAULT_STATUS_SOCKET
from manetd.hw.khepera_config import KheperaConfig
from manetd.hw.obstacles import OBSTACLE_RANGE_M, obstacle_range_problem
from manetd.hw.urg import UrgConfig
from manetd.hw.wheelstop import DEFAULT_BASE_URL
from manetd.loc.params import LocParams
from manetd.mission.params import BrainParams
from manetd.recording.section import RecordingSection
from manetd.yamlconf import ConfigError, load_file
from manetd.yamlstrict import quote

NodeKind = Literal["base", "agent", "robot"]

DEFAULT_STATE_FILE = "/run/manetd/pose-state.json"
"""The pose kept across daemon restarts (the unit's RuntimeDirectory, kept on restart)."""
DEFAULT_BEACON_PORT = 7070
DEFAULT_VIEW_PORT = 7072


@dataclass(frozen=True)
class NodeSection:
    """This node: ``id`` (a roster name) and ``kind``."""

    id: str
    kind: NodeKind = "robot"


@dataclass(frozen=True)
class TeamSection:
    """The team: ids of the base and the agent, and ``roster`` id -> mesh address."""

    base: str
    agent: str
    roster: dict[str, str]

    def validate(self) -> None:
        if not self.roster:
            raise ConfigError("", "roster", "is empty", "list every node as 'id: address'")
        seen: dict[str, str] = {}
        for node, addr in self.roster.items():
            if not node:
                raise ConfigError("", "roster", "a node id is empty", "give every node a name")
            try:
                canonical = str(ipaddress.ip_address(addr))
            except ValueError as exc:
                raise ConfigError("", f"roster.{node}", f"{quote(addr)} is not an IPv4 or IPv6 address",
                                  "write the node's mesh address, e.g. 10.42.0.11") from exc
            if canonical in seen:
                raise ConfigError("", f"roster.{node}",
                                  f"address {quote(addr)} is also the address of {quote(seen[canonical])}",
                                  "give every node its own address")
            seen[canonical] = node
        for key in ("base", "agent"):
            value = getattr(self, key)
            if value not in self.roster:
                raise ConfigError("", key, f"{quote(value)} is not in the roster",
                                  f"add '{value}: ADDRESS' to team.roster or fix team.{key}")
        if self.base == self.agent:
            raise ConfigError("", "agent", "is the same node as the base", "name two different nodes")


@dataclass(frozen=True)
class RoutingSection:
    """Which kernel routes make the routing view.

    ``source``: ``netlink`` (the kernel table, on robots) or ``static``
    (``static_routes``: destination id -> first-hop id, for bench and tests).
    ``daemon``: the mesh routing daemon the unit is ordered after.
    """

    source: Literal["netlink", "static"] = "netlink"
    daemon: Literal["olsrd", "babeld"] = "olsrd"
    table: int = field(default=254, metadata={"ge": 1, "le": 2**32 - 1, "doc": "kernel table"})
    protocol: int = field(default=100, metadata={"ge": 0, "le": 255,
                                                 "doc": "rtm_protocol (olsrd RtProto; babeld 42)"})
    static_routes: dict[str, str] = field(default_factory=dict)

    def validate(self) -> None:
        if self.source == "static" and not self.static_routes:
            raise ConfigError("", "static_routes", "is empty with source: static",
                              "list 'destination: first_hop' pairs or use source: netlink")
        if self.daemon == "babeld" and self.protocol != 42 and self.source == "netlink":
            raise ConfigError("", "protocol", f"babeld installs routes with protocol 42, got {self.protocol}",
                              "set protocol: 42")
        if self.daemon == "olsrd" and self.protocol in (2, 3) and self.source == "netlink":
            raise ConfigError("", "protocol",
                              f"protocol {self.protocol} is the kernel's/boot's: other routes share it",
                              "set RtProto in olsrd.conf to a number of its own (e.g. 100) and use it here")


@dataclass(frozen=True)
class LinkQualitySection:
    """Where the routing daemon's and the radio's figures of each link come from
    (:class:`manetd.net.linkreader.LinkReader`; the Brain's ``link_obs``).

    ``source``: ``routing`` (the daemon of ``routing.daemon``) or ``none``.
    ``olsrd_jsoninfo``: jsoninfo's ``HOST:PORT`` (``configs/olsrd.conf``);
    ``babeld_local``: babeld's local interface, ``HOST:PORT`` (``local-port``, on
    ``[::1]``) or a socket path (``local-path``). ``signal``: also read the radio's
    signal level per station (nl80211) on ``mesh.interface`` (off by itself on an
    interface that is not wireless).
    """

    source: Literal["routing", "none"] = "routing"
    olsrd_jsoninfo: str = "127.0.0.1:9090"
    babeld_local: str = "[::1]:33123"
    signal: bool = True
    poll_interval_s: float = field(default=1.0, metadata={"gt": 0.0, "le": 60.0, "unit": "s",
                                                          "doc": "period of the polls"})
    timeout_s: float = field(default=0.5, metadata={"gt": 0.0, "le": 10.0, "unit": "s",
                                                    "doc": "limit on one exchange with a daemon"})
    stale_s: float = field(default=3.0, metadata={"gt": 0.0, "le": 600.0, "unit": "s",
                                                  "doc": "the last good figures are kept this long"})

    def validate(self) -> None:
        from manetd.net.linkreader import split_endpoint

        for key in ("olsrd_jsoninfo", "babeld_local"):
            try:
                split_endpoint(getattr(self, key))
            except ValueError as exc:
                raise ConfigError("", key, str(exc),
                                  "write HOST:PORT, [V6ADDR]:PORT or /path/to.sock") from None


@dataclass(frozen=True)
class MeshSection:
    """Mesh interface name, the routing filter and the link figures' sources."""

    interface: str = "wlan0"
    routing: RoutingSection = field(default_factory=RoutingSection)
    link_quality: LinkQualitySection = field(default_factory=LinkQualitySection)


@dataclass(frozen=True)
class BeaconSection:
    """UDP messaging with one-hop neighbours (beacons, path and help messages)."""

    port: int = field(default=DEFAULT_BEACON_PORT, metadata={"ge": 1, "le": 65535})
    key_file: str = "/etc/manetd/team.key"
    bind_address: str = ""
    """Local address to bind (empty: this node's roster address)."""
    max_datagram_bytes: int = field(default=512, metadata={"ge": 64, "le": 65507})
    max_rate_per_source_hz: float = field(
        default=100.0, metadata={"gt": 0.0, "unit": "Hz", "doc": "datagrams/s accepted from one source"})
    inbox_max: int = field(default=256, metadata={"gt": 0, "doc": "messages kept between two ticks"})

    def validate(self) -> None:
        if self.bind_address:
            try:
                ipaddress.ip_address(self.bind_address)
            except ValueError as exc:
                raise ConfigError("", "bind_address", f"{quote(self.bind_address)} is not an IP address",
                                  "leave it empty to bind the roster address") from exc


@dataclass(frozen=True)
class ControlSection(BlindGuard):
    """The fixed-rate control loop.

    ``rate_hz``: control rate (Hz). Without a laser scan newer than
    ``laser_stale_s`` (s) the robot does not drive blind: ``blind: stop`` halts it,
    ``blind: creep`` caps its point speed at ``creep_speed_mps`` (m/s)
    (:class:`manetd.control.guard.BlindGuard`, as the simulator's).
    ``finish_wait_s``: see :class:`manetd.daemon.ticker.Ticker` (``finish_s``).
    ``max_obstacles`` and ``obstacle_range_m`` (m): the Brain gets at most that many
    obstacles, from laser returns closer than that
    (:func:`manetd.hw.obstacles.scan_to_obstacles`); the range must cover
    ``brain.wall_threshold_m``.
    """

    rate_hz: float = field(default=20.0, metadata={"gt": 0.0, "le": 200.0, "unit": "Hz"})
    max_obstacles: int = field(default=16, metadata={"gt": 0})
    obstacle_range_m: float = field(default=OBSTACLE_RANGE_M, metadata={"gt": 0.0, "le": 30.0, "unit": "m"})
    finish_wait_s: float = field(
        default=0.0015, metadata={"ge": 0.0, "le": 0.01, "unit": "s",
                                  "doc": "last stretch before a tick slept precisely (0: off)"})
    gil_switch_interval_s: float = field(
        default=0.0005, metadata={"gt": 0.0, "le": 0.1, "unit": "s",
                                  "doc": "sys.setswitchinterval: how soon a thread yields the GIL"})
    stats_window: int = field(default=1024, metadata={"ge": 2, "le": 1 << 20,
                                                      "doc": "ticks the period error statistics cover"})


@dataclass(frozen=True)
class PoseSection:
    """A pose (m, m, rad)."""

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0


@dataclass(frozen=True)
class LaserSection:
    """The laser: ``backend`` (``urg`` or ``none``), pyserial ``url`` (device path,
    pty, ``socket://``), scan ``rate_hz`` (the URG-04LX scans at 10 Hz; a lower rate
    skips scans), sensor ``mount`` on the robot (m, rad) and driver settings ``urg``."""

    backend: str = "urg"
    url: str = "/dev/urg"
    rate_hz: float = field(default=10.0, metadata={"gt": 0.0, "le": 10.0, "unit": "Hz"})
    max_range_m: float = field(default=5.6, metadata={"gt": 0.0, "le": 30.0, "unit": "m"})
    mount: PoseSection = field(default_factory=PoseSection)
    urg: UrgConfig = field(default_factory=UrgConfig)

    def validate(self) -> None:
        check_backend("laser", self.backend)
        if self.backend != NO_DEVICE and not self.url:
            raise ConfigError("", "url", "is empty", "name the laser's port, e.g. /dev/urg")

    @property
    def scan_interval(self) -> int:
        """SCIP MD ``interval``: scans skipped between two sent (10 Hz sensor)."""
        return max(0, min(9, round(10.0 / self.rate_hz) - 1))


@dataclass(frozen=True)
class BaseSection:
    """The wheels: ``backend`` (``khepera3`` or ``none``), pyserial ``url``, driver
    settings ``khepera`` (units, geometry for odometry, motor watchdog) and
    ``state_file``: where the daemon keeps its pose across restarts
    (:mod:`manetd.hw.posestate`; empty: not kept, every start is at ``initial_pose``)."""

    backend: str = "khepera3"
    url: str = DEFAULT_BASE_URL
    khepera: KheperaConfig = field(default_factory=KheperaConfig)
    state_file: str = DEFAULT_STATE_FILE

    def validate(self) -> None:
        check_backend("base", self.backend)
        if self.backend != NO_DEVICE and not self.url:
            raise ConfigError("", "url", "is empty", "name the robot's serial port")


@dataclass(frozen=True)
class HardwareSection:
    laser: LaserSection = field(default_factory=LaserSection)
    base: BaseSection = field(default_factory=BaseSection)


@dataclass(frozen=True)
class LocalizationSection:
    """Pose source: ``odometry`` (wheel encoders) or ``ekf``: odometry corrected by the
    laser's line features on the walls of ``map`` (a :mod:`manetd.worldmap` file),
    :class:`manetd.loc.ekf.LineEkf` with the settings ``ekf``."""

    mode: Literal["odometry", "ekf"] = "odometry"
    map: str = ""
    ekf: LocParams = field(default_factory=LocParams)

    def validate(self) -> None:
        if self.mode == "ekf" and not self.map:
            raise ConfigError("", "map", "is empty with mode: ekf", "name a map file or use mode: odometry")


@dataclass(frozen=True)
class StatusSection:
    """The Unix status socket (``manetd status``)."""

    socket: str = DEFAULT_STATUS_SOCKET
    request_timeout_s: float = field(default=1.0, metadata={"gt": 0.0, "unit": "s"})
    max_clients: int = field(default=8, metadata={"gt": 0})


@dataclass(frozen=True)
class ViewSection:
    """The live team view (:mod:`manetd.view`).

    Every node but the base sends, when ``enabled``, its state every ``period_s``
    (s) to the base's roster address at UDP ``port``; ``manetd view`` on the base
    listens there and serves the page on ``http`` (``HOST:PORT``)."""

    enabled: bool = True
    port: int = field(default=DEFAULT_VIEW_PORT, metadata={"ge": 1, "le": 65535})
    period_s: float = field(default=0.5, metadata={"ge": 0.05, "le": 60.0, "unit": "s",
                                                   "doc": "period of the state datagrams"})
    http: str = "127.0.0.1:8080"

    def validate(self) -> None:
        from manetd.net.linkreader import split_endpoint

        try:
            endpoint = split_endpoint(self.http)
        except ValueError:
            endpoint = ""
        if isinstance(endpoint, str):
            raise ConfigError("", "http", f"{quote(self.http)} is not HOST:PORT",
                              "write HOST:PORT, e.g. 0.0.0.0:8080")


@dataclass(frozen=True)
class TelemetrySection:
    """The telemetry key file of this host (empty: none here)."""

    key_file: str = ""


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
