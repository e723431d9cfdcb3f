"""Scenario files: what a simulated mission is made of, loaded and validated.

A scenario (YAML, see README "Scenario files") names a map file (relative to the
scenario file), the base position, the robots' start poses, the agent's waypoints,
the radio model, the routing timers, rates, speeds, duration and seed. Loading goes
through :mod:`manetd.yamlconf` (unknown keys, types, ranges) and then
:func:`load_scenario` checks the geometry against the map (a start pose inside a
wall, a waypoint outside the map). Every error is a
:class:`~manetd.yamlconf.ConfigError` naming the file, the key and the fix.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

from manetd.control.guard import BlindGuard
from manetd.geometry import Pose
from manetd.hw.obstacles import OBSTACLE_RANGE_M, URG_MAX_RANGE_M
from manetd.loc.params import LocParams
from manetd.mission.waypoints import WaypointRoute
from manetd.sim.faults import Fault, check_fault_nodes
from manetd.sim.olsrconf import with_daemon_config
from manetd.sim.routing_timers import RoutingTimers
from manetd.sim.scenario_params import checked_brain_params, loc_params
from manetd.sim.world import BodyGeometry
from manetd.worldmap import WorldMap, load_map
from manetd.yamlconf import ConfigError, build, check_field, read_yaml
from manetd.yamlstrict import quote

MAX_TICKS = 1_000_000
"""Most ticks a run steps, warm-up included (86400 s at the default 0.1 s tick, and
the warm-up; a corridor tick takes ~2 ms of wall time)."""
MAX_ROBOTS = 2000
"""Most support robots in a scenario."""
MAX_WAYPOINTS = 10_000
"""Most waypoints of the agent."""


@dataclass(frozen=True)
class RobotSpec:
    """A support robot: its name and start pose ``[x_m, y_m, theta_rad]``."""

    id: str
    start: tuple[float, float, float]


@dataclass(frozen=True)
class AgentSpec:
    """The agent: start pose and waypoints ``[x_m, y_m]``. Its Brain is given the
    waypoints (the way out, in every driver); it visits them in order, then comes
    back to its start by the same waypoints in reverse
    (:class:`manetd.mission.waypoints.WaypointRoute`)."""

    REMOVED_KEYS: ClassVar[dict[str, str]] = {
        "return_to_start": "remove it: the agent always comes back by its waypoints; to end a "
                           "testbed run at the last waypoint write finish_at: goal"}

    start: tuple[float, float, float]
    waypoints: tuple[tuple[float, float], ...]
    id: str = "agent"
    finish_at: Literal["start", "goal"] = "start"
    """Where a testbed run counts the mission finished (:meth:`finish_points`): back at
    the start (``start``) or at the last waypoint (``goal``, a shorter run). The
    agent is driven the same either way; the simulator runs ``duration_s``."""

    def validate(self) -> None:
        if not self.waypoints:
            raise ConfigError("", "waypoints", "the agent needs at least one waypoint",
                              "list waypoints as [x_m, y_m]")
        if len(self.waypoints) > MAX_WAYPOINTS:
            raise ConfigError("", "waypoints", f"{len(self.waypoints)} waypoints, more than "
                              f"{MAX_WAYPOINTS}", "give fewer waypoints")

    def finish_points(self) -> tuple[tuple[float, float], ...]:
        """The points (m) a testbed run checks the agent off at, in order: the
        waypoints and, with ``finish_at: start``, the Brain's way back
        (:class:`~manetd.mission.waypoints.WaypointRoute`) and the start."""
        route = WaypointRoute(self.waypoints, 0.0)
        if self.finish_at == "goal":
            return route.legs[:route.n_out]
        return (*route.legs, (self.start[0], self.start[1]))


@dataclass(frozen=True)
class BaseSpec:
    """The base station: fixed at ``position`` ``[x_m, y_m]``."""

    position: tuple[float, float]
    id: str = "base"


SHADOWING_ONLY = ("sigma_db", "d_corr_m", "fading_m")
"""Radio keys only the ``shadowing`` model reads."""


@dataclass(frozen=True)
class RadioSpec:
    """Radio model (see :mod:`manetd.sim.radio`)."""

    r_max_m: float = field(metadata={"gt": 0.0, "le": 10000.0, "unit": "m"})
    model: Literal["disk", "log_distance", "shadowing"] = "disk"
    loss_probability: float = field(default=0.0, metadata={"ge": 0.0, "lt": 1.0})
    """Disk model: frame loss inside the disk."""
    path_loss_exponent: float = field(default=3.0, metadata={"ge": 1.0, "le": 8.0})
    """log_distance, shadowing: n (2 free space, 1.6-1.8 corridor line of sight, 4-6
    obstructed)."""
    wall_loss_db: float = field(default=6.0, metadata={"ge": 0.0, "le": 100.0, "unit": "dB"})
    fade_db: float = field(default=0.3, metadata={"gt": 0.0, "le": 30.0, "unit": "dB"})
    """log_distance: width of the margin -> delivery logistic."""
    sigma_db: float = field(default=3.0, metadata={"ge": 0.0, "le": 30.0, "unit": "dB"})
    """shadowing: std of the log-normal shadowing."""
    d_corr_m: float = field(default=10.0, metadata={"gt": 0.0, "le": 1000.0, "unit": "m"})
    """shadowing: decorrelation distance (Gudmundson: rho = exp(-moved / d_corr))."""
    fading_m: float = field(default=1.5, metadata={"ge": 0.5, "le": 20.0})
    """shadowing: Nakagami-m of the per-frame fading (1 Rayleigh; larger, milder)."""
    mac_retries: int = field(default=3, metadata={"ge": 0, "le": 15})
    min_quality: float = field(default=0.05, metadata={"gt": 0.0, "lt": 1.0})

    def validate(self) -> None:
        if self.model != "shadowing":
            for f in dataclasses.fields(self):
                if f.name in SHADOWING_ONLY and getattr(self, f.name) != f.default:
                    raise ConfigError("", f.name, f"only the shadowing model reads it (model "
                                      f"is {self.model!r})",
                                      f"set model: shadowing or remove {f.name}")


@dataclass(frozen=True)
class TrafficSpec:
    """Agent telemetry: rate (Hz) and hop limit."""

    telemetry_rate_hz: float = field(default=10.0, metadata={"gt": 0.0, "le": 1000.0, "unit": "Hz"})
    hop_limit: int = field(default=16, metadata={"ge": 1, "le": 255})


@dataclass(frozen=True)
class LaserSpec:
    """Simulated URG-04LX: scan period (s), range noise (m, standard deviation) and the
    reach (m) of the obstacles the Brain gets from a scan, as the daemon's
    ``control.obstacle_range_m`` (:func:`manetd.hw.obstacles.scan_to_obstacles`)."""

    period_s: float = field(default=0.1, metadata={"gt": 0.0, "le": 60.0, "unit": "s"})
    noise_m: float = field(default=0.0, metadata={"ge": 0.0, "le": 1.0, "unit": "m"})
    obstacle_range_m: float = field(default=OBSTACLE_RANGE_M,
                                    metadata={"gt": 0.0, "le": URG_MAX_RANGE_M, "unit": "m"})


@dataclass(frozen=True)
class OdometrySpec:
    """Which pose the Brain gets: the true pose (``true``), wheel odometry whose wheel
    speeds carry Gaussian noise of ``wheel_noise`` times the speed (fraction), read
    every tick (``odometry``: dead reckoning), or that odometry corrected by the
    line-feature EKF on the scenario's map (``ekf``, configured by the scenario's
    ``localization:`` section, see :mod:`manetd.sim.localization`)."""

    pose_source: Literal["true", "odometry", "ekf"] = "true"
    wheel_noise: float = field(default=0.0, metadata={"ge": 0.0, "le": 1.0})
    sigma_dist_1m_m: float = field(default=0.0, metadata={"ge": 0.0, "le": 1.0, "unit": "m"})
    """Distance error std (m) after 1 m travelled, a random walk common to both wheels
    (:func:`manetd.sim.odometry.read_wheels`); 0: none."""
    sigma_scale: float = field(default=0.0, metadata={"ge": 0.0, "le": 0.2})
    """Std (fraction) of each robot's systematic distance error, drawn once per robot
    from the seed (:class:`manetd.sim.odometry.WheelCalibration`: mean wheel radius
    error; 0.02: 2 % of the distance travelled); 0: none."""
    sigma_wheel_mismatch: float = field(default=0.0, metadata={"ge": 0.0, "le": 0.05})
    """Std (fraction) of each robot's right-minus-left effective wheel radius mismatch,
    drawn once per robot: a steady heading drift of ``mismatch / axle_m`` rad per metre
    (0.0015 on the Khepera III's 0.0885 m axle: ~1 deg/m); 0: none."""


@dataclass(frozen=True)
class Scenario:
    """One simulated mission, as written in the scenario file."""

    name: str
    map: str
    """Map file, relative to the scenario file."""
    duration_s: float = field(metadata={"gt": 0.0, "le": 86400.0, "unit": "s"})
    base: BaseSpec
    agent: AgentSpec
    radio: RadioSpec
    robots: tuple[RobotSpec, ...] = ()
    seed: int = field(default=1, metadata={"ge": 0, "le": 2**63 - 1})
    tick_s: float = field(default=0.1, metadata={"ge": 0.005, "le": 1.0, "unit": "s"})
    """Control period (s): every node's Brain steps once per tick."""
    speed_mps: float = field(default=0.2, metadata={"gt": 0.0, "le": 1.0, "unit": "m/s"})
    """Maximum speed (m/s), passed to the Brain as ``v_max_mps`` unless ``brain`` sets it."""
    support_robots_move: bool = True
    """False for a baseline: support robots stay where they start (no NSB)."""
    warmup_s: float = field(default=10.0, metadata={"ge": 0.0, "le": 3600.0, "unit": "s"})
    """Routing runs alone this long before the mission starts (daemons already up)."""
    trace_period_s: float = field(default=0.1, metadata={"gt": 0.0, "le": 3600.0, "unit": "s"})
    routing: RoutingTimers = field(default_factory=RoutingTimers)
    traffic: TrafficSpec = field(default_factory=TrafficSpec)
    laser: LaserSpec = field(default_factory=LaserSpec)
    control: BlindGuard = field(default_factory=BlindGuard)
    """Without a scan newer than ``laser_stale_s`` a node does not drive blind, as the
    daemon's ``control:`` (:mod:`manetd.control.guard`; with the default 0.5 s and a
    scan every 0.1 s it never is)."""
    odometry: OdometrySpec = field(default_factory=OdometrySpec)
    body: BodyGeometry = field(default_factory=BodyGeometry)
    brain: dict[str, Any] = field(default_factory=dict)
    """Overrides of the Brain's parameters (``manetd.mission.params.BrainParams``)."""
    localization: dict[str, Any] = field(default_factory=dict)
    """The EKF's configuration (:class:`manetd.loc.params.LocParams`) when
    ``odometry.pose_source`` is ``ekf``; ``odometry.wheel_frac`` defaults to
    ``odometry.wheel_noise`` and ``odometry.sigma_dist_1m_m`` to the simulator's when
    that is set (the filter then models the simulator's odometry)."""
    faults: tuple[Fault, ...] = ()
    """Faults injected during the mission (:mod:`manetd.sim.faults`)."""

    def validate(self) -> None:
        seen: dict[str, str] = {}
        for key, nid in [("base.id", self.base.id), ("agent.id", self.agent.id),
                         *((f"robots[{i}].id", r.id) for i, r in enumerate(self.robots))]:
            if not nid:
                raise ConfigError("", key, "empty node id", "give every node a name")
            if nid in seen:
                raise ConfigError("", key, f"node id {quote(nid)} already used by {seen[nid]}",
                                  "give every node its own name")
            seen[nid] = key
        if self.tick_s > self.duration_s:
            raise ConfigError("", "tick_s", "longer than duration_s", "use a tick of 0.1 s")
        if len(self.robots) > MAX_ROBOTS:
            raise ConfigError("", "robots", f"{len(self.robots)} robots, more than {MAX_ROBOTS}",
                              "simulate fewer robots")
        if self.ticks > MAX_TICKS:
            raise ConfigError("", "tick_s", f"{self.tick_s:g} s makes {self.ticks} ticks over "
                              f"warmup_s + duration_s ({self.warmup_s:g} + {self.duration_s:g} s), "
                              f"more than {MAX_TICKS}", "use a longer tick_s or a shorter duration_s")
        check_fault_nodes(self.faults, self.node_ids, [r.id for r in self.robots], "")

    @property
    def ticks(self) -> int:
        """Ticks a run steps: the routing warm-up's and the mission's."""
        return math.ceil(self.warmup_s / self.tick_s) + round(self.duration_s / self.tick_s)

    @property
    def node_ids(self) -> tuple[str, ...]:
        """Roster order: base, support robots, agent."""
        return (self.base.id, *(r.id for r in self.robots), self.agent.id)

    def start_poses(self) -> dict[str, Pose]:
        """Every node's start pose (m, rad), in roster order."""
        poses = {self.base.id: Pose(self.base.position[0], self.base.position[1], 0.0)}
        for r in self.robots:
            poses[r.id] = Pose(*r.start)
        poses[self.agent.id] = Pose(*self.agent.start)
        return poses

    @property
    def mobile_ids(self) -> list[str]:
        """Nodes whose wheels move them: the agent, and the support robots unless
        ``support_robots_move`` is false (a baseline)."""
        return [self.agent.id] + ([r.id for r in self.robots] if self.support_robots_move else [])


@dataclass(frozen=True)
class LoadedScenario:
    """A validated scenario with its map and Brain parameters."""

    scenario: Scenario
    world_map: WorldMap
    brain_params: Any
    """``manetd.mission.params.BrainParams`` built from the scenario."""
    source: str
    loc_params: LocParams | None = None
    """The EKF's configuration when ``odometry.pose_source`` is ``ekf``, else None."""


def check_geometry(scn: Scenario, wmap: WorldMap, source: str) -> None:
    """Start poses and waypoints against the map: inside its bounds, bodies clear of
    walls and of each other."""
    r = scn.body.radius_m
    starts: list[tuple[str, float, float]] = [("base.position", *scn.base.position),
                                              ("agent.start", *scn.agent.start[:2])]
    starts += [(f"robots[{i}].start", rb.start[0], rb.start[1]) for i, rb in enumerate(scn.robots)]
    for key, x, y in starts:
        if not wmap.contains(x, y):
            raise ConfigError(source, key, f"({x}, {y}) is outside the map {quote(wmap.name)} "
                              f"(bounds {_fmt_bounds(wmap)})", "move it inside the walls")
        c = wmap.clearance(x, y)
        if c < r:
            raise ConfigError(source, key, f"({x}, {y}) is inside a wall: the body (radius "
                              f"{r} m) is {c:.3f} m from the nearest wall",
                              f"keep it at least {r} m from every wall")
    for a in range(len(starts)):
        for b in range(a + 1, len(starts)):
            d = math.hypot(starts[a][1] - starts[b][1], starts[a][2] - starts[b][2])
            if d < 2.0 * r:
                raise ConfigError(source, starts[b][0], f"overlaps {starts[a][0]} "
                                  f"({d:.3f} m apart, bodies need {2 * r} m)", "move it apart")
    for i, (x, y) in enumerate(scn.agent.waypoints):
        key = f"agent.waypoints[{i}]"
        if not wmap.contains(x, y):
            raise ConfigError(source, key, f"({x}, {y}) is outside the map {quote(wmap.name)} "
                              f"(bounds {_fmt_bounds(wmap)})", "put waypoints inside the map")
        if wmap.clearance(x, y) < r:
            raise ConfigError(source, key, f"({x}, {y}) is inside a wall",
                              f"keep waypoints at least {r} m from every wall")


def _fmt_bounds(wmap: WorldMap) -> str:
    x0, y0, x1, y1 = wmap.bounds
    return f"x {x0:g}..{x1:g} m, y {y0:g}..{y1:g} m"


def parse_scenario(data: Any, source: str, base_dir: Path) -> LoadedScenario:
    """Validate scenario data (as YAML gives it); ``base_dir`` resolves the map path."""
    scn = build(Scenario, data, source)
    if scn.routing.daemon_config:
        scn = dataclasses.replace(scn, routing=with_daemon_config(scn.routing, data, source, base_dir))
    map_path = (base_dir / scn.map).resolve()
    try:
        wmap = load_map(map_path)
    except ConfigError as exc:
        if exc.key == "<top>" and "cannot read" in exc.problem:
            raise ConfigError(source, "map", f"{quote(scn.map)}: {exc.problem}",
                              "give a map file relative to the scenario file") from exc
        raise
    check_geometry(scn, wmap, source)
    return LoadedScenario(scn, wmap, checked_brain_params(scn, source), source, loc_params(scn, source))


def with_overrides(loaded: LoadedScenario, duration_s: float | None = None,
                   seed: int | None = None, brain: Mapping[str, Any] | None = None) -> LoadedScenario:
    """``loaded`` with ``manetd sim``'s ``--duration``, ``--seed`` and ``--brain``
    (``BrainParams`` fields on top of the file's ``brain:``): the same bounds and checks
    as the file's keys; errors name the flag."""
    if brain:
        scn = dataclasses.replace(loaded.scenario, brain={**loaded.scenario.brain, **brain})
        try:
            params = checked_brain_params(scn, loaded.source)
        except ConfigError as exc:
            raise ConfigError(loaded.source, f"--brain {exc.key}", exc.problem, exc.fix) from exc
        loaded = dataclasses.replace(loaded, scenario=scn, brain_params=params)
    scn = loaded.scenario
    src = loaded.source
    if seed is not None:
        scn = dataclasses.replace(scn, seed=check_field(Scenario, "seed", seed, src, "--seed"))
    if duration_s is not None:
        d = check_field(Scenario, "duration_s", duration_s, src, "--duration")
        scn = dataclasses.replace(scn, duration_s=d)
        try:
            scn.validate()
        except ConfigError as exc:
            raise ConfigError(src, "--duration", f"{exc.key}: {exc.problem}", exc.fix) from exc
    return dataclasses.replace(loaded, scenario=scn)


def load_scenario(path: str | Path) -> LoadedScenario:
    """Read and validate a scenario file and its map."""
    p = Path(path)
    return parse_scenario(read_yaml(p), str(p), p.parent)
