"""Settings of the Hokuyo URG driver (:class:`manetd.hw.urg.UrgDriver`; s, steps).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class UrgConfig:
    """Driver settings (s, steps). ``start_step``/``end_step`` ``None`` = PP AMIN/AMAX."""

    baudrate: int = field(default=115200, metadata={"gt": 0})
    read_timeout_s: float = field(default=0.05, metadata={"gt": 0.0, "unit": "s"})
    command_timeout_s: float = field(default=1.0, metadata={"gt": 0.0, "unit": "s"})
    drain_quiet_s: float = field(default=0.15, metadata={"gt": 0.0, "unit": "s"})
    drain_max_s: float = field(default=1.0, metadata={"gt": 0.0, "unit": "s"})
    max_skipped_replies: int = field(default=16, metadata={"ge": 0})
    start_step: int | None = None
    end_step: int | None = None
    cluster: int = field(default=1, metadata={"ge": 1, "le": 99})
    interval: int = field(default=0, metadata={"ge": 0, "le": 9})
    stall_timeout_s: float = field(default=1.0, metadata={"gt": 0.0, "unit": "s"})
    backoff_initial_s: float = field(default=0.1, metadata={"gt": 0.0, "unit": "s"})
    backoff_max_s: float = field(default=1.0, metadata={"gt": 0.0, "unit": "s"})
