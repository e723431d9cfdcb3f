"""The agent's own route: its waypoints in order, then back by the same waypoints to
where it started."""

from __future__ import annotations

from collections.abc import Sequence


class WaypointRoute:
    """Waypoints (m) visited out and back: ``w0 .. wn``, then ``wn-1 .. w0``, then the
    position of the first call of :meth:`target` (the start).

    ``tolerance_m`` (m): a waypoint counts as reached this close.
    """

    __slots__ = ("index", "legs", "n_out", "started", "tolerance_m")

    def __init__(self, waypoints: Sequence[tuple[float, float]], tolerance_m: float) -> None:
        out = [(float(x), float(y)) for x, y in waypoints]
        self.n_out = len(out)
        """Waypoints of the outbound leg (the first ``n_out`` of :attr:`legs`)."""
        self.legs: tuple[tuple[float, float], ...] = (*out, *reversed(out[:-1]))
        self.tolerance_m = tolerance_m
        self.index = 0
        self.started = False

    @property
    def done(self) -> bool:
        """True once the start was reached again (or there were no waypoints)."""
        return self.index >= len(self.legs)

    @property
    def outbound(self) -> bool:
        """True while the last waypoint has not been reached (nor the leg ended)."""
        return self.index < self.n_out

    def turn_back(self) -> bool:
        """End the outbound leg where the node is: from now on back by the waypoints
        already passed, then the start. Returns False if it was not outbound (or the
        route has not started: the start is not known yet)."""
        if not self.outbound or not self.started:
            return False
        k = self.index  # heading to waypoint k: waypoints 0..k-1 are behind
        n = self.n_out - 1
        # legs: w0..wn, then wn-1..w0 (w_j at 2n - j), then the start
        self.index = 2 * n - (k - 1) if k >= 1 else len(self.legs) - 1
        return True

    def target(self, x_m: float, y_m: float) -> tuple[float, float] | None:
        """Current waypoint (m) for a node at ``(x_m, y_m)``, advancing past reached
        ones; None once done."""
        if not self.started:
            self.started = True
            if self.legs:
                self.legs = (*self.legs, (x_m, y_m))
        legs = self.legs
        tol2 = self.tolerance_m * self.tolerance_m
        while self.index < len(legs):
            gx, gy = legs[self.index]
            if (gx - x_m) ** 2 + (gy - y_m) ** 2 > tol2:
                return gx, gy
            self.index += 1
        return None
