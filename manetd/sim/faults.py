"""Faults injected into a mission: one vocabulary for the simulator and the testbed.

A scenario's ``faults:`` list (or the testbed's run options) names what goes wrong
and when (mission time, s):

- ``restart_routing``: the node's routing daemon restarts. Its kernel table empties
  and refills as hellos and topology messages come in again (babeld or olsrd
  restarted by SIGTERM; the testbed restarts the real daemon).
- ``kill_manetd``: the node's manetd dies (SIGKILL) and starts again after
  ``restart_after_s``. Everything its Brain knew is lost; the wheels stop when the
  service's stop command runs (its own motor watchdog dies with it); the routing
  daemon and kernel forwarding go on.
- ``mesh_loss``: every link of the mesh loses a further fraction ``loss`` of its
  frames, until ``mesh_loss_clear``.

A process fault without a ``node`` hits a relay: a support robot that says it is on
the agent's path at that moment, waiting up to ``wait_for_relay_s`` for one, then the
agent's first hop towards the base if it is a robot, else the first robot
(:func:`fault_target`). Faults keep their order: one that waits holds back the later
ones (:class:`FaultSchedule`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

from manetd.yamlconf import ConfigError

FaultAction = Literal["restart_routing", "kill_manetd", "mesh_loss", "mesh_loss_clear"]
PROCESS_FAULTS = ("restart_routing", "kill_manetd")
"""Actions that hit one node's process (the others act on the whole mesh)."""


@dataclass(frozen=True)
class Fault:
    """A fault at mission time ``at_s`` (s); see the module docstring."""

    at_s: float = field(metadata={"ge": 0.0, "le": 86400.0, "unit": "s"})
    action: FaultAction
    node: str | None = None
    """The node a process fault hits; None: a relay on the path then."""
    loss: float = field(default=0.2, metadata={"ge": 0.0, "le": 1.0})
    """``mesh_loss``: fraction of frames lost on every link."""
    restart_after_s: float = field(default=1.0, metadata={"ge": 0.0, "le": 3600.0, "unit": "s"})
    """``kill_manetd``: the daemon starts again this long after it died."""
    wait_for_relay_s: float = field(default=20.0, metadata={"ge": 0.0, "le": 3600.0, "unit": "s"})
    """A process fault with no ``node`` waits at most this long for a robot on the path."""


class Wait:
    """The fault waits for a relay on the path (see :func:`fault_target`)."""


WAIT = Wait()


def fault_target(fault: Fault, now_s: float, robots: Sequence[str], on_path_robot: Callable[[], str | None],
                 agent_hop: Callable[[], str | None]) -> str | Wait | None:
    """The node ``fault`` hits at ``now_s`` (s): its ``node``; for a process fault
    without one, a robot on the path (``on_path_robot()``), or :data:`WAIT` while none
    is and ``wait_for_relay_s`` has not passed, then the agent's first hop towards the
    base (``agent_hop()``) if it is a robot, else the first robot. None for the mesh
    faults. Raises ValueError for a process fault in a team without robots."""
    if fault.node is not None or fault.action not in PROCESS_FAULTS:
        return fault.node
    if not robots:
        raise ValueError("a fault on a relay needs a support robot; the team has none")
    relay = on_path_robot()
    if relay is not None:
        return relay
    if now_s < fault.at_s + fault.wait_for_relay_s:
        return WAIT
    hop = agent_hop()
    return hop if hop in robots else robots[0]


class FaultSchedule:
    """The faults still to come, in time order (ties in the order given)."""

    def __init__(self, faults: Sequence[Fault]) -> None:
        self._pending = sorted(faults, key=lambda f: f.at_s)

    @property
    def pending(self) -> tuple[Fault, ...]:
        return tuple(self._pending)

    def due(self, now_s: float,
            target: Callable[[Fault], str | Wait | None]) -> list[tuple[Fault, str | None]]:
        """Pop the faults due at ``now_s`` (s) with the node each hits
        (``target(fault)``, e.g. :func:`fault_target`); one that must wait stops there,
        and it and the later ones are tried again on the next call."""
        out: list[tuple[Fault, str | None]] = []
        while self._pending and self._pending[0].at_s <= now_s:
            node = target(self._pending[0])
            if isinstance(node, Wait):
                break
            out.append((self._pending.pop(0), node))
        return out


def check_fault_nodes(faults: Sequence[Fault], node_ids: Sequence[str], robots: Sequence[str],
                      source: str) -> None:
    """Every named node exists; a fault on a relay needs a robot. Raises
    :class:`ConfigError` naming ``faults[i]``."""
    for i, f in enumerate(faults):
        if f.node is not None and f.node not in node_ids:
            raise ConfigError(source, f"faults[{i}].node", f"unknown node {f.node!r}",
                              f"name one of {', '.join(node_ids)} or leave it out (a relay)")
        if f.node is None and f.action in PROCESS_FAULTS and not robots:
            raise ConfigError(source, f"faults[{i}].node", "a fault on a relay needs a support robot",
                              "name the node the fault hits")
