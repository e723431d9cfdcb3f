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
and the first goes where it can). Whatever the rule picks, a relay point is a free
point of the map a robot can reach (:meth:`LinkPrior.free_point`): one that falls in
or behind a wall, in a door recess or outside the corridor (a midpoint whose link cuts
a turn's inner corner) moves along the bisector to the nearest free point. That holds
with walls that cost a link nothing too (a disk radio): the walls still stand in a
robot's way. :meth:`LinkPrior.via` is the way there: round the corner point rather
than into the wall (with the map's walls, whatever they cost a link).

Units: m, dB. Walls are segments ``(x1, y1, x2, y2)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

from manetd.geometry import closest_point_on_segment, crosses

Segment = tuple[float, float, float, float]
Point = tuple[float, float]

_hypot = math.hypot
CACHE_CELL_M = 0.1
"""Grid (m) the ends of a link are rounded to for :meth:`LinkPrior.walls_crossed`."""
CACHE_SIZE = 4096
"""Pairs of cells remembered (then the cache starts afresh)."""
_CELLS_PER_M = 1.0 / CACHE_CELL_M
KEEP_SIGHT_STEP_M = 0.25  # the step (m) of LinkPrior.keep_sight's search aside
RELAY_CELL_M = 0.25
"""Grid (m) of the ends for the cache of :meth:`LinkPrior.relay_point`."""
BISECTOR_STEP_M = 0.2
"""Step (m) of the search along a link's perpendicular bisector for its relay point."""
BISECTOR_SEARCH_M = 20.0
"""How far (m) from the midpoint that search goes, at most."""
BISECTOR_SOFT = 0.3
"""Fraction of a link's length a relay point may stand off its midpoint for a wider
line of sight (both links then ``sqrt(0.25 + 0.3**2)`` = 0.58 of it, 17 % longer)."""


def share_point(a: Point, b: Point, share: float) -> Point:
    """The point ``share`` of the way from ``a`` to ``b`` (m); the midpoint computed as
    ``(a + b) / 2`` at 1/2."""
    if share == 0.5:
        return (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]))
    return (a[0] + share * (b[0] - a[0]), a[1] + share * (b[1] - a[1]))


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
    los_margin_m:
        How far a relay's planned lines of sight should pass from a corner's wall end (m).
    clearance_m:
        How far a relay point stands at least from every wall (m).

    With ``wall_loss_db`` 0 the walls cost a link nothing (:attr:`walls` is empty:
    effective distance is distance, relays stand at midpoints), but they still bound
    where a robot can stand and go (:attr:`map_walls`: :meth:`free_point`,
    :meth:`via`).
    """

    def __init__(self, walls: Sequence[Segment] = (), wall_loss_db: float = 6.0,
                 path_loss_exponent: float = 3.0, corner_offset_m: float = 1.0,
                 los_margin_m: float = 1.0, clearance_m: float = 0.6) -> None:
        if not (wall_loss_db >= 0.0 and path_loss_exponent > 0.0 and corner_offset_m >= 0.0
                and los_margin_m >= 0.0 and clearance_m >= 0.0):
            raise ValueError("LinkPrior: wall_loss_db >= 0 dB, path_loss_exponent > 0, "
                             "corner_offset_m, los_margin_m and clearance_m >= 0 m needed")
        self.map_walls: tuple[Segment, ...] = tuple(
            (float(a), float(b), float(c), float(d)) for a, b, c, d in walls)
        """The map's walls, where robots can stand and go (m)."""
        # walls that cost nothing do not change a link: none to consider
        self.walls: tuple[Segment, ...] = () if wall_loss_db == 0.0 else self.map_walls
        """The walls that cost a link ``wall_loss_db`` each (m)."""
        self._map_boxes = _boxes(self.map_walls)
        self._boxes = self._map_boxes if self.walls else ()
        self.wall_factor = 10.0 ** (wall_loss_db / (10.0 * path_loss_exponent))
        """``d_eff / d`` per wall crossed."""
        self.corner_offset_m = corner_offset_m
        self.los_margin_m = los_margin_m
        self.clearance_m = clearance_m
        self._cache: dict[tuple[int, int, int, int], int] = {}
        self._map_cache: dict[tuple[int, int, int, int], int] = self._cache if self.walls else {}
        self._relay_cache: dict[tuple[int, int, int, int, int], Point] = {}
        self.corners = self._corners()
        """Wall ends with the unit vector into their free side: ``(x, y, ux, uy)``."""
        self.corner_points: tuple[Point, ...] = tuple(
            (x + corner_offset_m * ux, y + corner_offset_m * uy) for x, y, ux, uy in self.corners)
        """Where a relay or a node turning each corner stands: ``corner_offset_m`` along
        its free side."""

    # ------------------------------------------------------------------ queries

    def walls_crossed(self, ax: float, ay: float, bx: float, by: float) -> int:
        """Walls the segment a-b crosses (:func:`manetd.geometry.crosses`: touching an
        end of it or of a wall does not count), for ends rounded to a grid of
        ``CACHE_CELL_M`` (cached: nodes move a few cm a tick, so the same pairs come
        back tick after tick); 0 with walls that cost nothing."""
        if not self.walls:
            return 0
        return _crossed(self._cache, self.walls, self._boxes, ax, ay, bx, by)

    def map_walls_crossed(self, ax: float, ay: float, bx: float, by: float) -> int:
        """:meth:`walls_crossed` over the map's walls, whatever they cost a link."""
        if not self.map_walls:
            return 0
        return _crossed(self._map_cache, self.map_walls, self._map_boxes, ax, ay, bx, by)

    def sees(self, a: Point, b: Point) -> bool:
        """True if no wall that costs a link stands between ``a`` and ``b``."""
        return self.walls_crossed(a[0], a[1], b[0], b[1]) == 0

    def in_sight(self, a: Point, b: Point) -> bool:
        """True if no wall of the map stands between ``a`` and ``b``."""
        return self.map_walls_crossed(a[0], a[1], b[0], b[1]) == 0

    def free_point(self, p: Point, a: Point, b: Point) -> bool:
        """True if a robot can stand at ``p`` (m) for the link a-b: at least
        ``clearance_m`` from every wall of the map (not in a wall, nor in a door
        recess shallower than twice that), and in sight of ``a`` or ``b`` (on their side
        of the walls, not behind a corner or outside the corridor)."""
        return self.clear_of_walls(p) and (self.in_sight(p, a) or self.in_sight(p, b))

    def effective_distance(self, a: Point, b: Point) -> float:
        """The free-space distance (m) with the path loss of the link a-b (module
        docstring)."""
        d = _hypot(b[0] - a[0], b[1] - a[1])
        if not self.walls:
            return d
        k = self.walls_crossed(a[0], a[1], b[0], b[1])
        return d if k == 0 else d * self.wall_factor ** k

    def relay_point(self, a: Point, b: Point, share: float = 0.5) -> Point:
        """Where one relay between ``a`` and ``b`` should stand (m): on their
        perpendicular bisector, where both links are equally long, at the point
        :meth:`_bisector_point` picks (the midpoint itself when it sees both ends with
        ``los_margin_m`` to spare); else, of the corner points that see both ends, the
        one whose longer link is shortest in effective distance; the midpoint when
        none does. With walls that cost nothing, the midpoint. With ``share`` other
        than 1/2, the line perpendicular to a-b at ``a + share (b - a)`` and that point
        replace the bisector and the midpoint (a link measured weaker than the other
        gets the shorter length). A point a robot cannot stand at
        (:meth:`free_point`) moves to the nearest free point of the bisector
        (:meth:`_free_on_bisector`). Cached on a ``RELAY_CELL_M`` grid of the ends and
        the share."""
        mid = share_point(a, b, share)
        if not self.map_walls:
            return mid
        key = (round(a[0] / RELAY_CELL_M), round(a[1] / RELAY_CELL_M),
               round(b[0] / RELAY_CELL_M), round(b[1] / RELAY_CELL_M), round(share * 100.0))
        hit = self._relay_cache.get(key)
        if hit is not None:
            return hit
        if len(self._relay_cache) >= CACHE_SIZE:
            self._relay_cache.clear()
        best = self._bisector_point(a, b, mid) if self.walls else mid
        if best is None:
            best, best_d = mid, math.inf
            for c in self.corner_points:
                if not (self.sees(a, c) and self.sees(c, b)):
                    continue
                d = max(self.effective_distance(c, a), self.effective_distance(c, b))
                if d < best_d:
                    best, best_d = c, d
        if not self.free_point(best, a, b):
            best = self._free_on_bisector(a, b, mid)
        self._relay_cache[key] = best
        return best

    def _free_on_bisector(self, a: Point, b: Point, mid: Point) -> Point:
        """The free point (:meth:`free_point`, m) of the bisector of a-b through
        ``mid`` nearest to it, in steps of ``BISECTOR_STEP_M`` up to ``min(|ab|,
        BISECTOR_SEARCH_M)``; ``mid`` if there is none."""
        for _, x in _bisector_walk(a, b, mid):
            if self.free_point(x, a, b):
                return x
        return mid

    def _bisector_point(self, a: Point, b: Point, mid: Point) -> Point | None:
        """The relay point (m) on the perpendicular bisector of a-b, searched outwards
        from ``mid`` in steps of ``BISECTOR_STEP_M`` up to ``min(|ab|,
        BISECTOR_SEARCH_M)``; None if no point there sees both ends.

        Every point of the bisector is equally far from both ends, and one
        ``BISECTOR_SOFT`` of the link's length off the midpoint makes both links 17 %
        longer. Within that band the relay takes the point nearest the midpoint
        whose lines of sight pass ``los_margin_m`` from every corner (else the one with
        the widest such margin): a relay standing a little to the side of a corner's
        line of sight opens the view of the node beyond it, which can then go farther
        round the corner, and the chain straightens round the turn instead of piling up
        at its corner. Past the band, the nearest point that sees both ends at all.
        Points closer than ``clearance_m`` to a wall are never taken (but the midpoint,
        where the chain's plain bisector rule puts the relay anyway)."""
        if _hypot(b[0] - a[0], b[1] - a[1]) <= 1e-9:
            return mid
        want = self.los_margin_m
        soft = BISECTOR_SOFT * _hypot(b[0] - a[0], b[1] - a[1])
        best: Point | None = None
        best_m = -1.0
        for off, x in _bisector_walk(a, b, mid):
            if off > soft and best is not None:
                break
            if off and not self.clear_of_walls(x):
                continue
            m = min(self.sight_margin(x, a), self.sight_margin(x, b))
            if m < 0.0:
                continue
            if m >= want:
                return x
            if off > soft:
                return x  # past the band: the nearest in sight of both
            if m > best_m:
                best, best_m = x, m
        return best

    def sight_margin(self, a: Point, b: Point) -> float:
        """How far (m) the line a-b passes from the nearest wall end it passes on that
        end's free side (the corner it grazes), at most ``los_margin_m``; ignoring
        wall ends within that margin of ``a`` or ``b`` (a node standing at a corner
        still sees along it); -1 when a wall is in the way."""
        if not self.sees(a, b):
            return -1.0
        ax, ay = a
        dx, dy = b[0] - ax, b[1] - ay
        d2 = dx * dx + dy * dy
        m = self.los_margin_m
        if d2 <= 0.0:
            return m
        length = math.sqrt(d2)
        best2 = m * m
        for vx, vy, ux, uy in self.corners:
            t = ((vx - ax) * dx + (vy - ay) * dy) / d2
            if t * length <= m or (1.0 - t) * length <= m:
                continue
            qx, qy = ax + t * dx - vx, ay + t * dy - vy
            # only a line on the corner's free side grazes it (one past a concave
            # corner's back, outside the walls, never comes here in sight)
            if qx * ux + qy * uy > 0.0:
                q2 = qx * qx + qy * qy
                if q2 < best2:
                    best2 = q2
        return math.sqrt(best2)

    def keep_sight(self, p: Point, ahead: Point, other: Point, margin_m: float,
                   max_offset_m: float) -> Point | None:
        """Where a node at ``p`` heading for ``ahead`` (m) keeps ``other`` in sight: the
        point nearest ``ahead`` on the perpendicular to p-ahead through it, at most
        ``max_offset_m`` aside in steps of ``KEEP_SIGHT_STEP_M``, that sees ``other``
        with ``margin_m`` to spare (:meth:`sight_margin`), stands clear of the walls and
        is in sight of ``p``; None when no such point is there."""
        dx, dy = ahead[0] - p[0], ahead[1] - p[1]
        length = _hypot(dx, dy)
        if length <= 0.0:
            return None
        nx, ny = -dy / length, dx / length
        for i in range(int(max_offset_m / KEEP_SIGHT_STEP_M + 1e-9) + 1):
            for s in ((0.0,) if i == 0 else (i * KEEP_SIGHT_STEP_M, -i * KEEP_SIGHT_STEP_M)):
                q = (ahead[0] + s * nx, ahead[1] + s * ny)
                if (self.sight_margin(q, other) >= margin_m and self.clear_of_walls(q)
                        and self.sees(p, q)):
                    return q
        return None

    def clear_of_walls(self, p: Point) -> bool:
        """True if ``p`` (m) is at least ``clearance_m`` from every wall of the map."""
        px, py = p
        c = self.clearance_m
        m2 = c * c
        for (x1, y1, x2, y2), (x0, x1b, y0, y1b) in zip(self.map_walls, self._map_boxes, strict=True):
            if px < x0 - c or px > x1b + c or py < y0 - c or py > y1b + c:
                continue  # the wall's box, widened by the clearance, is away from p
            cx, cy = closest_point_on_segment(px, py, x1, y1, x2, y2)
            if (cx - px) ** 2 + (cy - py) ** 2 < m2:
                return False
        return True

    def via(self, p: Point, target: Point) -> Point:
        """Where a node at ``p`` should head for ``target`` (m): the target itself when
        no wall of the map is in the way, else the corner point that sees both and
        makes the shortest way round (a goal behind a convex corner is a trap for a
        purely local controller: avoidance holds the node against the wall, or slides
        it along the wall into a door recess)."""
        if not self.map_walls or self.in_sight(p, target):
            return target
        best = target
        best_d = math.inf
        for c in self.corner_points:
            d = _hypot(c[0] - p[0], c[1] - p[1]) + _hypot(target[0] - c[0], target[1] - c[1])
            if d < best_d and _hypot(c[0] - p[0], c[1] - p[1]) > 0.1 and self.in_sight(p, c) \
                    and self.in_sight(c, target):
                best, best_d = c, d
        return best

    # ------------------------------------------------------------------ setup

    def _corners(self) -> tuple[tuple[float, float, float, float], ...]:
        """Every wall end, with the direction that leads away from the walls meeting
        there (the free side of a convex corner, or past a lone wall end)."""
        ends: dict[tuple[float, float], list[tuple[float, float]]] = {}
        for x1, y1, x2, y2 in self.map_walls:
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


_Box = tuple[float, float, float, float]


def _boxes(walls: Sequence[Segment]) -> tuple[_Box, ...]:
    """Each wall's bounding box ``(x0, x1, y0, y1)`` (m)."""
    return tuple((min(a, c), max(a, c), min(b, d), max(b, d)) for a, b, c, d in walls)


def _crossed(cache: dict[tuple[int, int, int, int], int], walls: Sequence[Segment],
             boxes: Sequence[_Box], ax: float, ay: float, bx: float, by: float) -> int:
    """Walls the segment a-b crosses, ends rounded to ``CACHE_CELL_M``, remembered in
    ``cache`` (:meth:`LinkPrior.walls_crossed`)."""
    key = (round(ax * _CELLS_PER_M), round(ay * _CELLS_PER_M),
           round(bx * _CELLS_PER_M), round(by * _CELLS_PER_M))
    n = cache.get(key)
    if n is None:
        if len(cache) >= CACHE_SIZE:
            cache.clear()
        s = 1.0 / _CELLS_PER_M
        n = _count(walls, boxes, key[0] * s, key[1] * s, key[2] * s, key[3] * s)
        cache[key] = n
    return n


def _count(walls: Sequence[Segment], boxes: Sequence[_Box], ax: float, ay: float, bx: float,
           by: float) -> int:
    """Walls the segment a-b (m) crosses."""
    lo_x, hi_x = (ax, bx) if ax <= bx else (bx, ax)
    lo_y, hi_y = (ay, by) if ay <= by else (by, ay)
    rx, ry = bx - ax, by - ay
    n = 0
    for (x1, y1, x2, y2), (wx0, wx1, wy0, wy1) in zip(walls, boxes, strict=True):
        if wx1 < lo_x or wx0 > hi_x or wy1 < lo_y or wy0 > hi_y:
            continue
        if crosses(ax, ay, rx, ry, x1, y1, x2 - x1, y2 - y1):
            n += 1
    return n


def _bisector_walk(a: Point, b: Point, mid: Point) -> Iterator[tuple[float, Point]]:
    """Points (m) of the line through ``mid`` perpendicular to a-b, outwards from
    ``mid`` (first) in steps of ``BISECTOR_STEP_M`` on both sides, up to ``min(|ab|,
    BISECTOR_SEARCH_M)``, each with its offset from ``mid`` (m)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = _hypot(dx, dy)
    yield 0.0, mid
    if length <= 1e-9:
        return
    nx, ny = -dy / length, dx / length
    for k in range(1, int(min(length, BISECTOR_SEARCH_M) / BISECTOR_STEP_M) + 1):
        off = k * BISECTOR_STEP_M
        yield off, (mid[0] + off * nx, mid[1] + off * ny)
        yield off, (mid[0] - off * nx, mid[1] - off * ny)
