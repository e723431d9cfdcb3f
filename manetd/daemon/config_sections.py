"""The sections of a robot's configuration (:class:`manetd.daemon.config.DaemonConfig`,
which lists what each holds): one frozen dataclass per YAML section, SI units in
each key's name, each checking its own values.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field
from typing import Literal

from manetd.control.guard import BlindGuard
from manetd.daemon.backends import NO_DEVICE, check_backend
from manetd.daemon.status import DEFAULT_STATUS_SOCKET
from manetd.hw.khepera_config import KheperaConfig
from manetd.hw.obstacles import OBSTACLE_RANGE_M
from manetd.hw.urg_config import UrgConfig
from manetd.hw.wheelstop import DEFAULT_BASE_URL
from manetd.loc.params import LocParams
from manetd.yamlconf import ConfigError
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


BeaconDelivery = Literal["unicast", "broadcast"]
BROADCAST_BIND = "0.0.0.0"
"""What a beacon socket that hears broadcasts binds: a socket bound to a unicast
address gets no broadcast (Linux)."""


@dataclass(frozen=True)
class BeaconSection:
    """UDP messaging with one-hop neighbours (beacons, path and help messages).

    ``delivery``: how beacons go out. ``unicast``: one datagram to each one-hop
    neighbour of the routing table, at its roster address (a radio's MAC retries each).
    ``broadcast``: one IPv4 limited broadcast (255.255.255.255) on ``mesh.interface``,
    sent once and heard by every node in radio range, routed to or not, as olsrd's and
    babeld's hellos and the simulator's beacons are; the socket then binds
    ``0.0.0.0`` on ``port`` (on the interface), and the node's own broadcasts, which
    come back to it, are dropped (counted as ``own_echoes``). Path and help messages
    and the freshness exchange stay unicast either way.
    """

    port: int = field(default=DEFAULT_BEACON_PORT, metadata={"ge": 1, "le": 65535})
    key_file: str = "/etc/manetd/team.key"
    bind_address: str = ""
    """Local address to bind (empty: this node's roster address; ``0.0.0.0`` with
    ``delivery: broadcast``)."""
    delivery: BeaconDelivery = "unicast"
    max_datagram_bytes: int = field(default=512, metadata={"ge": 64, "le": 65507})
    max_rate_per_source_hz: float = field(
        default=100.0, metadata={"gt": 0.0, "unit": "Hz", "doc": "datagrams/s accepted from one source"})
    inbox_max: int = field(default=256, metadata={"gt": 0, "doc": "messages kept between two ticks"})

    def validate(self) -> None:
        if self.bind_address:
            try:
                bound = ipaddress.ip_address(self.bind_address)
            except ValueError as exc:
                raise ConfigError("", "bind_address", f"{quote(self.bind_address)} is not an IP address",
                                  "leave it empty to bind the roster address") from exc
            if self.delivery == "broadcast" and bound.version == 4 and str(bound) != BROADCAST_BIND:
                raise ConfigError("", "bind_address", f"{quote(self.bind_address)} with delivery: "
                                  "broadcast: a socket bound to a unicast address hears no broadcast",
                                  f"leave it empty (broadcast binds {BROADCAST_BIND}) or set "
                                  "delivery: unicast")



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
