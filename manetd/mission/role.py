"""Roles of the finite state system (README "Mission protocol"), carried in beacons."""

from __future__ import annotations

import enum


class Role(enum.IntEnum):
    """What a node is doing now. Values are on the wire: never renumber."""

    BASE = 0
    """Fixed base station: stationary, beacons only."""
    AGENT = 1
    """Agent following its own waypoints with a route to the base."""
    AGENT_HALTED = 2
    """Agent that lost its route to the base: stopped, announcing its position."""
    AGENT_RETURNING = 3
    """Agent not reconnected within the timeout: back towards its predecessor."""
    ON_PATH = 4
    """Support robot on the agent->base path: equal distance from predecessor and successor."""
    LOST_PREDECESSOR = 5
    """On-path robot whose predecessor vanished: going to its last known position."""
    HELPER = 6
    """Off-path robot assigned to a help request: going to the stretched link's midpoint."""
    OFF_PATH = 7
    """Support robot not on the path: staying connected and ready."""
    AGENT_WAITING = 8
    """Agent with a route to the base whose link to its predecessor is stretched to its
    hold (:meth:`~manetd.mission.params.BrainParams.hold_m`) or measured weak, here or up
    its path: stopped until the chain closes up or a relay is ready in between (then it
    goes on and the link hands over to the relay)."""


ROLES_BY_KIND: dict[str, tuple[Role, ...]] = {
    "base": (Role.BASE,),
    "robot": (Role.ON_PATH, Role.LOST_PREDECESSOR, Role.HELPER, Role.OFF_PATH),
    "agent": (Role.AGENT, Role.AGENT_WAITING, Role.AGENT_HALTED, Role.AGENT_RETURNING),
}
"""The roles a node of each kind (``base``, ``robot``, ``agent``) can take."""

CUT_ROLES = (Role.AGENT_HALTED, Role.AGENT_RETURNING)
"""Agent roles that say its route to the base broke."""
ASKABLE_ROLES = (Role.OFF_PATH, Role.HELPER)
"""Roles a help request goes to (a helper may switch to a link that reaches the agent)."""
