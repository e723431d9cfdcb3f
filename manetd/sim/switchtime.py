"""Route switch time after a cut, on the three-node line base - relay - agent (all in
range of each other): how long after the direct agent-base link is cut the agent's
route to the base goes via the relay. One procedure (:func:`switch_times`) for the
simulator's routing model (:func:`model_switch_times`) and for the testbed's real
daemons (``manetd.testbed.switchtime``), so both are measured the same way.

Sans-IO: time comes from the ``advance`` callable (the model's simulated clock, or
the wall clock in the testbed).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from manetd.sim.babel_routing import routing_model
from manetd.sim.routing_timers import RoutingTimers

NODES = ("base", "relay", "agent")


class SwitchTimeoutError(RuntimeError):
    """The route did not reach the expected first hop in time; says which and when."""


def switch_times(cut: Callable[[bool], None], first_hop: Callable[[], str | None],
                 advance: Callable[[float], float], cuts: int, *, poll_s: float = 0.02,
                 limit_s: float = 60.0, settle: Callable[[int], float] = lambda k: 0.0) -> list[float]:
    """``cuts`` times: wait for the direct route (``first_hop() == "base"``), let
    ``settle(k)`` s pass (varies the phase against the daemons' timers), ``cut(True)``,
    time until ``first_hop() == "relay"``, ``cut(False)``. ``advance(dt)`` lets ``dt``
    s pass and returns the time (s). Times in s; :class:`SwitchTimeoutError` after
    ``limit_s`` without the expected route."""

    def wait_for(hop: str, since: float) -> float:
        now = since
        while first_hop() != hop:
            now = advance(poll_s)
            if now - since > limit_s:
                what = "cut" if hop == "relay" else "repair"
                raise SwitchTimeoutError(f"first hop to the base not {hop} {limit_s:g} s after the {what} "
                                         f"(it is {first_hop()})")
        return now

    out = []
    now = advance(0.0)
    for k in range(cuts):
        now = wait_for("base", now)
        now = advance(settle(k))
        cut(True)
        t_cut = now
        now = wait_for("relay", t_cut)
        out.append(now - t_cut)
        cut(False)
    return out


def model_switch_times(timers: RoutingTimers, cuts: int, seed: int = 1, warmup_s: float = 60.0,
                       step_s: float = 0.01, rest_s: float = 0.0) -> list[float]:
    """The switch times of the simulator's routing model with ``timers`` (s), every
    link delivering all frames but the cut one; each cut comes ``rest_s`` plus a random
    wait of up to a hello interval (seeded) after the direct route is back."""
    rng = np.random.default_rng(seed)
    model = routing_model(NODES, timers, rng)
    q = np.ones((3, 3))
    np.fill_diagonal(q, 0.0)
    clock = [0.0]

    def advance(dt: float) -> float:
        t_end = clock[0] + dt
        while clock[0] < t_end - 1e-12:
            clock[0] = min(t_end, clock[0] + step_s)
            model.step(clock[0], q)
        return clock[0]

    def cut(on: bool) -> None:
        q[0, 2] = q[2, 0] = 0.0 if on else 1.0

    advance(warmup_s)
    phase = np.random.default_rng([seed, 1])

    def settle(k: int) -> float:
        return rest_s + float(phase.uniform(0.0, timers.hello_interval_s))

    return switch_times(cut, lambda: model.route_view("agent").first_hop("base"), advance, cuts,
                        poll_s=step_s, settle=settle)
