"""Metric and timers of the simulator's routing model
(:mod:`manetd.sim.routing`), a scenario's ``routing:`` section.

The defaults of :class:`RoutingTimers` are ``configs/olsrd.conf``'s (the daemon
the robots run): ``HelloInterval`` 1.0 s, ``HelloValidityTime`` 6.0 s
(``neighbour_hold_s``), ``TcInterval`` 2.0 s, ``TcValidityTime`` 60.0 s
(``topology_hold_s``), no hysteresis (one hello detects a link), etx_ff's fixed
32-bucket window (``LinkQualityAging`` applies to the other LQ algorithms only)
and fisheye off; the metric defaults to ``hop_count``, which every shipped scenario
that predates ``etx`` uses (a test checks the defaults against the file).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from manetd.sim.etx import QUICKSTART_BUCKETS
from manetd.yamlconf import ConfigError

SPF_BACKOFF_S = 1.0
"""olsrd's SPF backoff (s, fixed in ``olsr_spf.c``): after a route computation, the
changes of the next second are dropped (the default of ``spf_backoff_s``)."""


@dataclass(frozen=True)
class RoutingTimers:
    """Metric and timers of the routing model (s). Defaults: ``configs/olsrd.conf``."""

    hello_interval_s: float = field(default=1.0, metadata={"gt": 0.0, "le": 60.0, "unit": "s"})
    """olsrd ``HelloInterval``."""
    hello_jitter_s: float = field(default=0.1, metadata={"ge": 0.0, "le": 60.0, "unit": "s"})
    """Each interval is drawn uniformly in ``interval +- jitter`` (both HELLO and TC)."""
    hellos_to_detect: int = field(default=1, metadata={"ge": 1, "le": 100})
    """Consecutive hellos before a link counts (1: olsrd without hysteresis)."""
    neighbour_hold_s: float = field(default=6.0, metadata={"gt": 0.0, "le": 600.0, "unit": "s"})
    """olsrd ``HelloValidityTime``."""
    tc_interval_s: float = field(default=2.0, metadata={"gt": 0.0, "le": 60.0, "unit": "s"})
    """olsrd ``TcInterval``."""
    topology_hold_s: float = field(default=60.0, metadata={"gt": 0.0, "le": 600.0, "unit": "s"})
    """olsrd ``TcValidityTime``."""
    metric: Literal["hop_count", "etx", "babel"] = "hop_count"
    """Path cost: hop count, etx_ff's ETX (olsrd ``LinkQualityLevel 2``), or babeld's
    wireless link costs and route selection (:mod:`manetd.sim.babel_routing`; no
    neighbour hold: a link's cost follows its last 16 hellos)."""
    lq_window: int = field(default=32, metadata={"ge": QUICKSTART_BUCKETS, "le": 256})
    """etx: one-second buckets in the LQ window (etx_ff's ``LQ_FF_WINDOW``)."""
    spf_backoff_s: float = field(default=SPF_BACKOFF_S, metadata={"ge": 0.0, "le": 10.0, "unit": "s"})
    """etx: olsrd's SPF backoff (fixed at 1 s in olsrd, so no olsrd.conf key): routes
    are computed at most once in this time, and a change within it waits for the next
    hello (see the module docstring). 0: every change at once."""
    lq_fisheye: bool = False
    """etx: TC TTLs cycle as with olsrd's ``LinkQualityFishEye 1`` (the shipped file
    has it off: 0)."""
    smoothing_half_life_s: float | None = field(default=None, metadata={"ge": 0.0, "le": 600.0, "unit": "s"})
    """babel: babeld's ``smoothing-half-life`` (whole seconds; 0: no metric smoothing),
    the one the testbed gives babeld and the model's route selection follows. None
    (the default): :func:`manetd.sim.babelconf.smoothing_for_radio` of the scenario's
    radio in a run (:func:`manetd.sim.babelconf.with_smoothing`), else 0."""
    daemon: Literal["olsrd", "babeld"] = "olsrd"
    """The routing daemon the scenario stands for: the one the testbed runs in each
    namespace (olsrd from ``configs/olsrd.conf`` with these timers, or babeld with
    ``hello_interval_s``); the model is olsrd's unless ``metric`` is ``babel``."""
    daemon_config: str = ""
    """An olsrd configuration (path relative to the scenario file; resolved when it is
    loaded): the timers, the metric (``LinkQualityLevel``) and the fisheye are that
    file's (:func:`manetd.sim.olsrconf.model_fields`), and the testbed runs olsrd from
    it. Empty: the keys above."""

    def validate(self) -> None:
        if self.hello_jitter_s >= self.hello_interval_s:
            raise ConfigError("", "hello_jitter_s", "must be below hello_interval_s",
                              "use a jitter of about a tenth of the interval")
        if self.neighbour_hold_s <= self.hello_interval_s:
            raise ConfigError("", "neighbour_hold_s", "must exceed hello_interval_s, or every "
                              "neighbour expires between two hellos", "use 3 x hello_interval_s")
        hl = self.smoothing_half_life_s
        if hl is not None and hl != int(hl):
            raise ConfigError("", "smoothing_half_life_s", f"{hl} s is not a whole number of seconds",
                              "babeld takes whole seconds: use 0, 1, 2, 4, ...")
        if self.topology_hold_s <= self.tc_interval_s:
            raise ConfigError("", "topology_hold_s", "must exceed tc_interval_s",
                              "use 3 x tc_interval_s")
