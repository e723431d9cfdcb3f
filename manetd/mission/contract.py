"""The Brain's contract with every driver (the daemon, the simulator, the testbed
through the daemon): what one step is given and what the driver reads back.

- :class:`~manetd.mission.brain.BrainInputs` (the one input type, re-exported here);
- :class:`Decision`: what a driver reads of a step's outputs
  (:class:`~manetd.mission.brain.BrainOutputs` is one);
- :class:`Outgoing`: one message of its outbox (``dest`` None: every one-hop
  neighbour, see :mod:`manetd.net.link` for what that means on the air);
- :class:`Decider`: the decision core, :class:`~manetd.mission.brain.Brain` or a
  test double.

Drivers type against these protocols only, so a test double needs no more than they
name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

from manetd.mission.brain import BrainInputs
from manetd.mission.messages import Message, NodeId
from manetd.mission.role import Role

__all__ = ["BrainInputs", "Decider", "Decision", "Outgoing"]


class Outgoing(Protocol):
    """A message to send: to ``dest``, or to every one-hop neighbour when None."""

    @property
    def dest(self) -> NodeId | None: ...

    @property
    def msg(self) -> Message: ...


class Decision(Protocol):
    """What a driver reads of one step's outputs: the point velocity (m/s, world
    frame), the outbox, the role and the path membership, and the help requests made
    so far (a count)."""

    @property
    def vx_mps(self) -> float: ...

    @property
    def vy_mps(self) -> float: ...

    @property
    def outbox(self) -> Sequence[Outgoing]: ...

    @property
    def role(self) -> Role: ...

    @property
    def on_path(self) -> bool: ...

    @property
    def predecessor(self) -> NodeId | None: ...

    @property
    def successor(self) -> NodeId | None: ...

    @property
    def help_requests_sent(self) -> int: ...


class Decider(Protocol):
    """A node's decision core: ``step`` at the control rate with the time (s, any
    monotonic clock) and the tick's inputs; ``snapshot`` for status (JSON-ready)."""

    def step(self, now_s: float, inputs: BrainInputs) -> Decision: ...

    def snapshot(self) -> Mapping[str, Any]: ...
