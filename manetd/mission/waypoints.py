"""The agent's own route: its waypoints in order, then back by the same waypoints to
where it started."""

from __future__ import annotations

from collections.abc import Sequence


class WaypointRoute:
    """Waypoints (m) visited out and back: ``w0 .. wn``, then ``wn-1 .. w0``, then the
    position of the first call of :meth:`target` (the start).

    ``tolerance_m`` (m): a waypoint counts as reached this close.
    """

    __slots__ = ("index", "legs", "started", "tolerance_m")

    def __init__(self, waypoints: Sequence[tuple[float, float]], tolerance_m: float) -> None:
        out = [(float(x), float(y)) for x, y in waypoints]
        self.legs: tuple[tuple[float, float], ...] = (*out, *reversed(out[:-1]))
        self.tolerance_m = tolerance_m
        self.index = 0
        self.started = False

    @property
    def done(self) -> bool:
        """True once the start was reached again (or there were no waypoints)."""
        return self.index >= len(self.legs)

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
