"""The daemon's status snapshot: what the status socket answers (:mod:`manetd.daemon.status`),
JSON-ready, from the daemon's latest tick and each part's own snapshot."""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Any

from manetd.daemon.linktable import neighbour_links
from manetd.daemon.parts import Parts

if TYPE_CHECKING:
    from manetd.daemon.core import Daemon


def daemon_snapshot(d: Daemon) -> dict[str, Any]:
    """The status socket's answer of daemon ``d`` (JSON-ready; see :mod:`manetd.daemon.status`)."""
    cfg = d.cfg
    out = d.last
    routes = d.route_view
    loop_stats = d.ticker.stats.snapshot().as_dict() if d.ticker else {}
    role = getattr(out.role, "name", None) if out is not None else None
    p = d.parts
    driving = "stopped"
    if p.wheels is not None and d.wheel_cmd_mps != (0.0, 0.0):
        driving = "creeping" if d.laser_state != "fresh" and p.laser is not None else "driving"
    parts_state, brain = _part_states(p)
    pose = {"x_m": d.pose.x_m, "y_m": d.pose.y_m, "theta_rad": d.pose.theta_rad}
    return {
        "node": cfg.node.id,
        "kind": cfg.node.kind,
        "pid": os.getpid(),
        "uptime_s": round(time.monotonic() - d.started_mono_s, 3),
        "healthy": d.healthy,
        "role": role.lower() if isinstance(role, str) else None,
        "pose": pose,
        "on_path": bool(out.on_path) if out is not None else False,
        "predecessor": out.predecessor if out is not None else None,
        "successor": out.successor if out is not None else None,
        "neighbours": sorted(routes.neighbours),
        "path": {
            "on_path": bool(out.on_path) if out is not None else False,
            "predecessor": out.predecessor if out is not None else None,
            "successor": out.successor if out is not None else None,
            "hop_to_base": routes.first_hop(cfg.team.base),
            "hop_to_agent": routes.first_hop(cfg.team.agent),
        },
        "routes": dict(routes.next_hop),
        "laser": d.laser_state,
        "driving": driving,
        "blind_policy": cfg.control.blind,
        "wheels_mps": {"left": d.wheel_cmd_mps[0], "right": d.wheel_cmd_mps[1]},
        "velocity_mps": ({"vx": out.vx_mps, "vy": out.vy_mps} if out is not None else None),
        "loop": loop_stats,
        "rejected": dict(p.link.rejected()),
        "errors": dict(d.errors),
        "task_failures": dict(d.task_failures),
        "tasks": sorted(n for n, t in d.tasks.items() if not t.done()),
        "watchdog": {"interval_s": d.notifier.watchdog_s, "sent": d.watchdog_sent},
        "status_socket": {"served": d.status_server.served,
                          "rejected": dict(d.status_server.rejected)},
        "parts": parts_state,
        "brain": brain,
        "links": neighbour_links(pose, brain, cfg.mesh.routing.daemon),
    }


def _part_states(p: Parts) -> tuple[dict[str, Any], dict[str, Any]]:
    """Each part's snapshot and the Brain's (an ``error`` entry for one that failed)."""
    parts_state: dict[str, Any] = {}
    for name, part in (("wheels", p.wheels), ("laser", p.laser), ("routes", p.routes),
                       ("link", p.link), ("localizer", p.localizer), ("links", p.links),
                       ("recording", p.recorder), ("view", p.view)):
        if part is not None:
            try:
                parts_state[name] = dict(part.snapshot())
            except Exception as exc:
                parts_state[name] = {"error": f"{type(exc).__name__}: {exc}"}
    try:
        brain = dict(p.decider.snapshot())
    except Exception as exc:
        brain = {"error": f"{type(exc).__name__}: {exc}"}
    return parts_state, brain
