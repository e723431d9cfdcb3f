"""MCAP channels of a recording, their JSON schemas and message builders.

Every message is JSON (MCAP message encoding ``json``, schema encoding
``jsonschema``). Where Foxglove has a well-known schema the channel uses it, so
Foxglove shows it as it is (the 3D panel in frame ``world``, the log panel):

- ``/pose`` ``foxglove.PoseInFrame``: the pose the Brain was given (frame ``world``);
- ``/scan`` ``foxglove.LaserScan``: decimated laser scans, placed at the laser's pose;
- ``/faults`` ``foxglove.Log``: laser state, health, task failures, error counters.

What has none is ``manetd``'s own:

- ``/state`` ``manetd.NodeState``: every control tick, see :data:`NODE_STATE_SCHEMA`;
- ``/links`` ``manetd.LinkTable``: per neighbour, every source's link figures (the
  rows of ``manetd links``, :func:`manetd.daemon.linktable.neighbour_links`) and the Brain's
  counters the report sums.

Times: a message's MCAP ``log_time`` is the wall clock (ns since the Unix epoch,
what joins the nodes' recordings); ``t_mono_s`` in ``/state`` is the daemon's loop
clock (s, monotonic within one daemon run). Units are SI, as in the status.
"""

from __future__ import annotations

import math
from typing import Any

STATE = "/state"
POSE = "/pose"
SCAN = "/scan"
FAULTS = "/faults"
LINKS = "/links"
METADATA = "manetd"
"""Name of the MCAP metadata record every file opens with (node, kind, team, session)."""
PROFILE = ""
FRAME = "world"

_TIME = {"type": "object", "title": "time",
         "properties": {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_NULLABLE_ID = {"type": ["string", "null"]}

POSE_IN_FRAME_SCHEMA: dict[str, Any] = {
    "title": "foxglove.PoseInFrame", "description": "A timestamped pose in a named frame",
    "type": "object",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE}}

LASER_SCAN_SCHEMA: dict[str, Any] = {
    "title": "foxglove.LaserScan", "description": "A single scan from a planar laser range-finder",
    "type": "object",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE,
                   "start_angle": {"type": "number"}, "end_angle": {"type": "number"},
                   "ranges": {"type": "array", "items": {"type": "number"}},
                   "intensities": {"type": "array", "items": {"type": "number"}}}}

LOG_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Log", "description": "A log message", "type": "object",
    "properties": {"timestamp": _TIME,
                   "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5],
                             "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
                   "message": {"type": "string"}, "name": {"type": "string"},
                   "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}}}

NODE_STATE_SCHEMA: dict[str, Any] = {
    "title": "manetd.NodeState",
    "description": "One control tick of a manetd daemon (SI units)",
    "type": "object",
    "required": ["t_mono_s", "tick", "pose", "role", "on_path", "path", "neighbours"],
    "properties": {
        "t_mono_s": {"type": "number", "description": "daemon loop clock (s), monotonic in a run"},
        "tick": {"type": "integer", "description": "control ticks done before this one"},
        "pose": {"type": "object", "description": "the pose the Brain was given",
                 "properties": {"x_m": {"type": "number"}, "y_m": {"type": "number"},
                                "theta_rad": {"type": "number"}}},
        "covariance": {"type": ["array", "null"],
                       "description": "EKF covariance of (x_m, y_m, theta_rad), 3 x 3 row-major "
                                      "(m^2, m rad, rad^2); null without the EKF"},
        "role": {"type": ["string", "null"], "description": "manetd.mission.role.Role, lower case"},
        "on_path": {"type": "boolean"},
        "path": {"type": "object", "properties": {
            "predecessor": _NULLABLE_ID, "successor": _NULLABLE_ID,
            "hop_to_base": _NULLABLE_ID, "hop_to_agent": _NULLABLE_ID}},
        "neighbours": {"type": "array", "items": {"type": "string"},
                       "description": "one-hop neighbours of the routing view"},
        "routes": {"type": "object", "description": "destination -> first hop",
                   "additionalProperties": {"type": "string"}},
        "velocity_mps": {"type": ["array", "null"], "description": "the Brain's point velocity (m/s)"},
        "wheels_mps": {"type": "array", "description": "wheel speeds commanded (left, right; m/s)"},
        "laser": {"type": "string", "description": "none | missing | stale | fresh"},
        "healthy": {"type": "boolean"},
    },
}

LINK_TABLE_SCHEMA: dict[str, Any] = {
    "title": "manetd.LinkTable",
    "description": "Per neighbour, every source's link figures; the Brain's counters",
    "type": "object",
    "properties": {
        "t_mono_s": {"type": "number"},
        "links": {"type": "array", "description": "rows of manetd links (manetd.daemon.linktable)"},
        "help_requests_sent": {"type": "integer"},
        "outbound_end": {"type": ["string", "null"]},
        "waypoint_index": {"type": ["integer", "null"]},
    },
}

TEAM = "/team"
TEAM_STATE_SCHEMA: dict[str, Any] = {
    "title": "manetd.TeamState",
    "description": "A node's state as the base received it for the live team view (manetd.view)",
    "type": "object",
    "properties": {
        "node": {"type": "string"}, "kind": {"type": "string"},
        "session": {"type": "integer"}, "seq": {"type": "integer"},
        "send_ns": {"type": "integer", "description": "sender's wall clock (ns since the epoch)"},
        "x_m": {"type": "number"}, "y_m": {"type": "number"}, "theta_rad": {"type": "number"},
        "role": {"type": ["string", "null"]}, "on_path": {"type": "boolean"},
        "predecessor": _NULLABLE_ID, "successor": _NULLABLE_ID, "hop_to_base": _NULLABLE_ID,
        "links": {"type": "array", "description": "neighbour and beacon-measured quality (0..1 or null)"},
    },
}
VIEW_CHANNELS: dict[str, dict[str, Any]] = {TEAM: TEAM_STATE_SCHEMA}
"""The channels of the base's view recording (``manetd view``)."""

CHANNELS: dict[str, dict[str, Any]] = {
    STATE: NODE_STATE_SCHEMA, POSE: POSE_IN_FRAME_SCHEMA, SCAN: LASER_SCAN_SCHEMA,
    FAULTS: LOG_SCHEMA, LINKS: LINK_TABLE_SCHEMA,
}
"""Topic -> JSON schema (its ``title`` is the MCAP schema name)."""

LOG_INFO, LOG_WARNING, LOG_ERROR = 2, 3, 4


def stamp(wall_ns: int) -> dict[str, int]:
    """Foxglove's ``time`` of a wall-clock time (ns since the epoch)."""
    return {"sec": wall_ns // 1_000_000_000, "nsec": wall_ns % 1_000_000_000}


def planar_pose(x_m: float, y_m: float, theta_rad: float) -> dict[str, Any]:
    """Foxglove's ``Pose`` of a planar pose (rotation about z)."""
    return {"position": {"x": x_m, "y": y_m, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(theta_rad / 2.0),
                            "w": math.cos(theta_rad / 2.0)}}


def pose_in_frame(wall_ns: int, x_m: float, y_m: float, theta_rad: float) -> dict[str, Any]:
    return {"timestamp": stamp(wall_ns), "frame_id": FRAME, "pose": planar_pose(x_m, y_m, theta_rad)}


def log_entry(wall_ns: int, level: int, message: str, node: str) -> dict[str, Any]:
    return {"timestamp": stamp(wall_ns), "level": level, "message": message, "name": node,
            "file": "", "line": 0}
