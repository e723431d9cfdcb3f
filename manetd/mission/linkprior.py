"""What the known map says about a link before anything is measured (sans-IO).

Distance alone is a poor prior indoors: a wall between two robots costs the link as
much as a few more metres of corridor. :class:`LinkPrior` turns the map's walls
into an *effective distance*, the free-space distance with the same path loss under
a log-distance model (exponent ``n``, ``wall_loss_db`` per wall crossed)::

    10 n log10(d_eff) = 10 n log10(d) + walls * wall_loss_db
    d_eff = d * 10 ** (walls * wall_loss_db / (10 n))

so every distance rule of the Brain (help, hold, the agent's wait, relay readiness)
keeps its meaning in free space (``d_eff = d`` with line of sight) and tightens
behind walls: with n = 3 and 6 dB per wall a 13 m link through one wall counts as
20.6 m. Without a map, or with no loss per wall (a disk radio, where walls do not matter),
it is the plain distance and relays stand at midpoints.

:meth:`LinkPrior.relay_point` is where a relay between two ends should stand: their
midpoint when it sees both, else the map corner (a wall end) that sees both ends
and is nearest to the farther of them, set back ``corner_offset_m`` into the free
side of the corner; the midpoint when no corner sees both (two relays are needed,
and the first goes where it can). :meth:`LinkPrior.via` is the way there: round the
corner point rather than into the wall.

Units: m, dB. Walls are segments ``(x1, y1, x2, y2)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Segment = tuple[float, float, float, float]
Point = tuple[float, float]

_hypot = math.hypot
CACHE_CELL_M = 0.1
"""Grid (m) the ends of a link are rounded to for :meth:`LinkPrior.walls_crossed`."""
CACHE_SIZE = 4096
"""Pairs of cells remembered (then the cache starts afresh)."""
_CELLS_PER_M = 1.0 / CACHE_CELL_M
RELAY_CELL_M = 0.25
"""Grid (m) of the ends for the cache of :meth:`LinkPrior.relay_point`."""


class LinkPrior:
    """The map's walls as a link prior.

    Parameters
    ----------
    walls:
        Wall segments (m).
    wall_loss_db:
        Attenuation assumed per wall crossed (dB).
    path_loss_exponent:
        Log-distance exponent ``n`` assumed (2 free space, 3 typical indoors).
    corner_offset_m:
        How far a relay point stands from the corner it turns round (m).
    """

    def __init__(self, walls: Sequence[Segment] = (), wall_loss_db: float = 6.0,
                 path_loss_exponent: float = 3.0, corner_offset_m: float = 1.0) -> None:
        if not (wall_loss_db >= 0.0 and path_loss_exponent > 0.0 and corner_offset_m >= 0.0):
            raise ValueError("LinkPrior: wall_loss_db >= 0 dB, path_loss_exponent > 0 and "
                             "corner_offset_m >= 0 m needed")
        # walls that cost nothing do not change a link: none to consider
        self.walls: tuple[Segment, ...] = () if wall_loss_db == 0.0 else tuple(
            (float(a), float(b), float(c), float(d)) for a, b, c, d in walls)
        self._boxes = tuple((min(a, c), max(a, c), min(b, d), max(b, d)) for a, b, c, d in self.walls)
        self.wall_factor = 10.0 ** (wall_loss_db / (10.0 * path_loss_exponent))
        """``d_eff / d`` per wall crossed."""
        self.corner_offset_m = corner_offset_m
        self._cache: dict[tuple[int, int, int, int], int] = {}
        self._relay_cache: dict[tuple[int, int, int, int], Point] = {}
        self.corners = self._corners()
        """Wall ends with the unit vector into their free side: ``(x, y, ux, uy)``."""
        self.corner_points: tuple[Point, ...] = tuple(
            (x + corner_offset_m * ux, y + corner_offset_m * uy) for x, y, ux, uy in self.corners)
        """Where a relay or a node turning each corner stands: ``corner_offset_m`` along
        its free side."""

    # ------------------------------------------------------------------ queries

    def walls_crossed(self, ax: float, ay: float, bx: float, by: float) -> int:
        """Walls the segment a-b crosses (touching an end of it or of a wall does not
        count: a line through a corner's vertex crosses one wall, not both), for ends
        rounded to a grid of ``CACHE_CELL_M`` (cached: nodes move a few cm a tick, so
        the same pairs come back tick after tick)."""
        if not self.walls:
            return 0
        key = (round(ax * _CELLS_PER_M), round(ay * _CELLS_PER_M),
               round(bx * _CELLS_PER_M), round(by * _CELLS_PER_M))
        n = self._cache.get(key)
        if n is None:
            if len(self._cache) >= CACHE_SIZE:
                self._cache.clear()
            s = 1.0 / _CELLS_PER_M
            n = self._count(key[0] * s, key[1] * s, key[2] * s, key[3] * s)
            self._cache[key] = n
        return n

    def _count(self, ax: float, ay: float, bx: float, by: float) -> int:
        lo_x, hi_x = (ax, bx) if ax <= bx else (bx, ax)
        lo_y, hi_y = (ay, by) if ay <= by else (by, ay)
        rx, ry = bx - ax, by - ay
        n = 0
        for (x1, y1, x2, y2), (wx0, wx1, wy0, wy1) in zip(self.walls, self._boxes, strict=True):
            if wx1 < lo_x or wx0 > hi_x or wy1 < lo_y or wy0 > hi_y:
                continue
            ex, ey = x2 - x1, y2 - y1
            den = rx * ey - ry * ex
            if abs(den) <= 1e-12:
                continue
            wx, wy = x1 - ax, y1 - ay
            t = (wx * ey - wy * ex) / den
            u = (wx * ry - wy * rx) / den
            if 0.0 < t < 1.0 and 0.0 < u < 1.0:  # through a wall end: at most the next wall
                n += 1
        return n

    def sees(self, a: Point, b: Point) -> bool:
        """True if no wall stands between ``a`` and ``b``."""
        return self.walls_crossed(a[0], a[1], b[0], b[1]) == 0

    def effective_distance(self, a: Point, b: Point) -> float:
        """The free-space distance (m) with the path loss of the link a-b (module
        docstring)."""
        d = _hypot(b[0] - a[0], b[1] - a[1])
        if not self.walls:
            return d
        k = self.walls_crossed(a[0], a[1], b[0], b[1])
        return d if k == 0 else d * self.wall_factor ** k

    def relay_point(self, a: Point, b: Point) -> Point:
        """Where one relay between ``a`` and ``b`` should stand (m): their midpoint
        when it sees both; else the point that sees both ends and whose longer link is
        shortest in effective distance, of the candidates :meth:`_slides` gives for
        each corner point that sees both ends; the midpoint when none does. Cached on a
        ``RELAY_CELL_M`` grid of the ends."""
        mid = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]))
        if not self.walls or (self.sees(mid, a) and self.sees(mid, b)):
            return mid
        key = (round(a[0] / RELAY_CELL_M), round(a[1] / RELAY_CELL_M),
               round(b[0] / RELAY_CELL_M), round(b[1] / RELAY_CELL_M))
        hit = self._relay_cache.get(key)
        if hit is not None:
            return hit
        if len(self._relay_cache) >= CACHE_SIZE:
            self._relay_cache.clear()
        best, best_d = mid, math.inf
        for c in self.corner_points:
            if not (self.sees(a, c) and self.sees(c, b)):
                continue
            for x in self._slides(a, b, c):
                d = max(self.effective_distance(x, a), self.effective_distance(x, b))
                if d < best_d:
                    best, best_d = x, d
        self._relay_cache[key] = best
        return best

    def _slides(self, a: Point, b: Point, c: Point) -> tuple[Point, ...]:
        """Candidate relay points (m) at the corner point ``c`` that sees both ``a`` and
        ``b``: ``c`` itself, and for each end ``e`` the point on the line from ``e``
        through ``c``, beyond ``c``, at equal distance from both ends. That line is the
        edge of the region in sight of ``e`` round the corner, so the relay slides
        along it towards the farther end and both links stay in line of sight and of
        equal length: a relay held at the corner point would leave the links past it
        all the remaining length. Where the equal point is out of sight of either end,
        the farthest point towards it that sees both (bisection, ``CACHE_CELL_M``)."""
        out = [c]
        for e, f in ((a, b), (b, a)):
            ux, uy = c[0] - e[0], c[1] - e[1]
            da = _hypot(ux, uy)
            if da <= 1e-9:
                continue
            ux, uy = ux / da, uy / da
            fx, fy = c[0] - f[0], c[1] - f[1]
            db2 = fx * fx + fy * fy
            w = ux * fx + uy * fy
            # |x - e| = da + t and |x - f|^2 = db2 + 2 t w + t^2 are equal at t
            if db2 <= da * da or da - w <= 1e-9:
                continue  # c is already nearer f than e: sliding only lengthens
            t = (db2 - da * da) / (2.0 * (da - w))
            lo, hi = 0.0, t
            x = (c[0] + t * ux, c[1] + t * uy)
            if not (self.sees(x, e) and self.sees(x, f)):
                while hi - lo > CACHE_CELL_M:
                    m = 0.5 * (lo + hi)
                    xm = (c[0] + m * ux, c[1] + m * uy)
                    if self.sees(xm, e) and self.sees(xm, f):
                        lo = m
                    else:
                        hi = m
                x = (c[0] + lo * ux, c[1] + lo * uy)
            out.append(x)
        return tuple(out)

    def via(self, p: Point, target: Point) -> Point:
        """Where a node at ``p`` should head for ``target`` (m): the target itself when
        no wall is in the way, else the corner point that sees both and makes the
        shortest way round (a goal behind a convex corner is a trap for a purely local
        controller: avoidance holds the node against the wall)."""
        if not self.walls or self.sees(p, target):
            return target
        best = target
        best_d = math.inf
        for c in self.corner_points:
            d = _hypot(c[0] - p[0], c[1] - p[1]) + _hypot(target[0] - c[0], target[1] - c[1])
            if d < best_d and _hypot(c[0] - p[0], c[1] - p[1]) > 0.1 and self.sees(p, c) \
                    and self.sees(c, target):
                best, best_d = c, d
        return best

    # ------------------------------------------------------------------ setup

    def _corners(self) -> tuple[tuple[float, float, float, float], ...]:
        """Every wall end, with the direction that leads away from the walls meeting
        there (the free side of a convex corner, or past a lone wall end)."""
        ends: dict[tuple[float, float], list[tuple[float, float]]] = {}
        for x1, y1, x2, y2 in self.walls:
            length = _hypot(x2 - x1, y2 - y1)
            if length <= 0.0:
                continue
            ux, uy = (x2 - x1) / length, (y2 - y1) / length
            ends.setdefault((round(x1, 6), round(y1, 6)), []).append((ux, uy))
            ends.setdefault((round(x2, 6), round(y2, 6)), []).append((-ux, -uy))
        out = []
        for (x, y), dirs in ends.items():
            sx = -sum(d[0] for d in dirs)
            sy = -sum(d[1] for d in dirs)
            norm = _hypot(sx, sy)
            if norm < 1e-6:  # a straight joint or a T: no corner to turn round
                continue
            out.append((x, y, sx / norm, sy / norm))
        return tuple(out)
