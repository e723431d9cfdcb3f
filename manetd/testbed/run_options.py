"""How a testbed run goes (:class:`RunOptions`; rates in Hz, times in s) and where run
records are kept (:data:`DEFAULT_STATE_DIR`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from manetd.sim.faults import Fault
from manetd.testbed.routingd import DaemonName

DEFAULT_STATE_DIR = Path("/run/manetd-testbed")
"""Where run records are kept for ``tools/testbed --cleanup``."""


@dataclass(frozen=True)
class RunOptions:
    """How a run goes; rates in Hz, times in s."""

    duration_s: float | None = None
    """Mission time limit; None: the scenario's ``duration_s``."""
    physics_hz: float = 50.0
    links_hz: float = 10.0
    status_hz: float = 4.0
    stop_when_finished: bool = True
    """End the run once the agent has reached its last waypoint (plus ``finished_grace_s``)."""
    finished_grace_s: float = 3.0
    finish_tolerance_m: float = 1.0
    faults: tuple[Fault, ...] = ()
    hello_interval_s: float | None = None
    """The routing daemon's hello interval (s); None: the scenario's ``routing.hello_interval_s``."""
    daemon: DaemonName | None = None
    """The routing daemon; None: the scenario's ``routing.daemon``."""
    olsrd_conf: Path | None = None
    """The olsrd configuration templated for each node; None: the scenario's
    ``routing.daemon_config``, else the shipped ``configs/olsrd.conf``."""
    warmup_timeout_s: float = 30.0
    startup_timeout_s: float = 60.0
    prefix: str | None = None
    state_dir: Path = DEFAULT_STATE_DIR
    progress: Callable[[float, float], None] | None = None
    """``progress(mission_s, duration_s)`` about once per second."""

    def __post_init__(self) -> None:
        if self.physics_hz < 20.0:
            raise ValueError(f"physics_hz {self.physics_hz} < 20 Hz")
        if self.links_hz < 10.0:
            raise ValueError(f"links_hz {self.links_hz} < 10 Hz")
