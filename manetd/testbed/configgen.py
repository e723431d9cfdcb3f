"""Generated files of a testbed run: the team key and one ``manetd run`` configuration
per node (:class:`manetd.daemon.config.DaemonConfig` as YAML), from a scenario.

Every node runs ``manetd``: the base without laser and wheels, the support robots
and the agent with the fake URG and fake Khepera III the world serves on ptys.
Beacons go by broadcast on ``mesh0`` (:data:`BEACON_DELIVERY`). Routes come from the
kernel table the run's routing daemon writes on ``mesh0``
(:meth:`manetd.testbed.routingd.RoutingDaemons.mesh_section`: olsrd's ``RtProto``
and ``RtTable`` and jsoninfo, or babeld's protocol 42 and local socket); drive
geometry, speeds, the blind guard (``control``), the localization (the EKF when the
scenario's ``odometry.pose_source`` is ``ekf``) and the Brain's parameters are the
scenario's, so the daemons decide as the simulator's Brains do.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml

from manetd.daemon.config_sections import DEFAULT_BEACON_PORT
from manetd.keys import write_key
from manetd.sim.scenario import LoadedScenario
from manetd.sim.scenario_params import brain_section
from manetd.testbed.babel import BABEL_PROTO
from manetd.testbed.netns import MESH_IF

BEACON_DELIVERY = "broadcast"
"""How the daemons send beacons (``beacons.delivery``): as the shipped configurations,
heard by every node in radio range, one try per frame, as the simulator's."""


def write_team_key(path: Path) -> Path:
    """A fresh key (:data:`manetd.keys.KEY_BYTES` bytes) as hex, mode 0600
    (:func:`manetd.keys.write_key`: the daemons run as root here, no manetd group)."""
    write_key(path, group=None, force=True)
    return path


def node_kind(loaded: LoadedScenario, node: str) -> str:
    """``base``, ``agent`` or ``robot``."""
    scn = loaded.scenario
    if node == scn.base.id:
        return "base"
    return "agent" if node == scn.agent.id else "robot"


def daemon_config(loaded: LoadedScenario, node: str, roster: dict[str, str], key_file: Path,
                  status_socket: Path, urg_port: str | None, khepera_port: str | None,
                  start: tuple[float, float, float], control_rate_hz: float = 20.0,
                  state_file: Path | None = None,
                  mesh_routing: Mapping[str, Any] | None = None,
                  recording_dir: Path | None = None) -> dict[str, Any]:
    """The ``manetd run`` configuration of ``node`` (a dict ready for YAML).

    ``roster``: node id -> mesh address; ``urg_port`` / ``khepera_port``: the fakes'
    pty paths (None on the base); ``start``: the pose odometry starts from (m, rad);
    ``state_file``: where the daemon keeps its pose across restarts (None: not kept);
    ``mesh_routing``: the ``routing`` and ``link_quality`` sections of ``mesh`` for the
    run's routing daemon (None: babeld's routes, no link figures; the emulated links
    are not wireless, so never signal levels); ``recording_dir``: where the daemon
    records its state (None: it does not record).
    """
    scn = loaded.scenario
    kind = node_kind(loaded, node)
    drive = asdict(scn.body.drive)
    r = scn.body.drive.wheel_radius_m
    cfg: dict[str, Any] = {
        "node": {"id": node, "kind": kind},
        "team": {"base": scn.base.id, "agent": scn.agent.id, "roster": dict(roster)},
        "mesh": {"interface": MESH_IF,
                 **(dict(mesh_routing) if mesh_routing is not None else
                    {"routing": {"source": "netlink", "daemon": "babeld", "protocol": BABEL_PROTO},
                     "link_quality": {"source": "none"}})},
        "beacons": {"port": DEFAULT_BEACON_PORT, "key_file": str(key_file), "delivery": BEACON_DELIVERY},
        "control": {"rate_hz": control_rate_hz, **asdict(scn.control)},  # the blind guard
        "drive": drive,
        "status": {"socket": str(status_socket)},
        "brain": brain_section(scn),
        "map": str(scenario_map(loaded)),  # the known map, as the simulator gives its Brains
        "initial_pose": {"x_m": start[0], "y_m": start[1], "theta_rad": start[2]},
        "localization": {"mode": "odometry"},
        "recording": {"dir": str(recording_dir)} if recording_dir is not None else {"enabled": False},
    }
    if kind == "base" or urg_port is None or khepera_port is None:
        cfg["hardware"] = {"laser": {"backend": "none"}, "base": {"backend": "none"}}
    else:
        cfg["hardware"] = {
            "laser": {"backend": "urg", "url": urg_port, "rate_hz": 1.0 / scn.laser.period_s
                      if scn.laser.period_s >= 0.1 else 10.0},
            "base": {"backend": "khepera3", "url": khepera_port,
                     "state_file": "" if state_file is None else str(state_file),
                     "khepera": {"wheel_diameter_m": 2.0 * r, "axle_m": scn.body.drive.axle_m,
                                 "max_wheel_speed_mps": scn.body.drive.wheel_max_radps * r}},
        }
        cfg["localization"] = localization_section(loaded)
    if kind == "agent":
        cfg["waypoints"] = [[float(x), float(y)] for x, y in scn.agent.waypoints]
    return cfg


def localization_section(loaded: LoadedScenario) -> dict[str, Any]:
    """The ``localization`` section of a node with wheels and laser: the scenario's
    EKF on its map (the daemon's own EKF path, from the fake Khepera's encoders and
    the fake URG's scans) when ``odometry.pose_source`` is ``ekf``, else the
    encoders' odometry (the fake Khepera's is exact, as the simulator's ``true``)."""
    if loaded.loc_params is None:
        return {"mode": "odometry"}
    return {"mode": "ekf", "map": str(scenario_map(loaded)), "ekf": asdict(loaded.loc_params)}


def scenario_map(loaded: LoadedScenario) -> Path:
    """The scenario's map file (absolute)."""
    return (Path(loaded.source).parent / loaded.scenario.map).resolve()


def write_config(path: Path, cfg: dict[str, Any]) -> Path:
    path.write_text("# generated by manetd.testbed for one run\n"
                    + yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    return path
