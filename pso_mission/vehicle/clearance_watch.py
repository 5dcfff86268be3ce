"""The live clearance watch: how far each flown position keeps from the obstacles.

The plan keeps its path a clearance away from every obstacle, sideways (outside the
footprint grown by ``horizontal_m``) or above (over the top plus ``vertical_m``): the
band of :class:`~pso_mission.model.world.Clearance`. A flown position keeps

    clearance = max(d_sideways, z - height)

from an obstacle, where ``d_sideways`` is the horizontal distance to its footprint (0
inside it) and ``z - height`` its height above the top: the largest band it is still
outside. :class:`ClearanceWatch` gives the smallest such clearance over all obstacles
and says when a position is inside the band shrunk to the margin (default: half the
planned clearance), which ``fly`` answers with a hold.

With terrain in the plan (:class:`~pso_mission.model.terrain.TerrainGrid`, issue #13) the
ground is judged too: a position keeps ``z - ground`` above it, the ground being the
highest of the plan's DEM ground under the position and on a ring of the horizontal
margin around it; below the vertical margin is too close. The take-off column (within
the planned horizontal clearance of the take-off spot) is exempt: it starts on the
ground. Such a reading names the terrain (``obstacle`` -2).

A plan read from a file may carry only the obstacles within reach of its flight (its
problem's ``obstacle_scope``, :mod:`pso_mission.planning.carry`): a position less than
``search_m`` inside that region, or outside it, may have obstacles near it the plan does
not hold, so its reading is too close (``obstacle`` -3, "outside the plan's obstacles"):
the watch never reads a position as clear that it cannot judge.

Positions come from the vehicle as latitude, longitude and AMSL altitude; they go to the
plan's local frame with the same convention the mission builder uses: horizontal
through the tangent plane at the origin, height = altitude - origin altitude (the
local z is height above the origin's level).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from ..errors import InputError
from ..model.geodesy import GeoPoint, geodetic_to_enu
from ..model.world import Cylinder, World
from ..planning.carry import WATCH_SEARCH_M, trusted_region
from ..planning.contract import ObstacleScope

__all__ = ["ClearanceWatch", "ClearanceReading", "TERRAIN", "OUTSIDE_SCOPE"]


@dataclass(frozen=True)
class ClearanceReading:
    """One position judged: ``clearance_m`` (inf: nothing within the search radius),
    the obstacle it is nearest to (index into the world's obstacles, -1 for none), and
    whether it is within the margin."""

    clearance_m: float
    obstacle: int
    too_close: bool
    #: length of the way between two samples that was too long to judge (0: judged whole)
    unjudged_m: float = 0.0

    @property
    def source(self) -> str:
        """What the clearance is kept from, for messages: "obstacle 3", "the terrain" or "nothing near"."""
        return {-1: "nothing near", TERRAIN: "the terrain",
                OUTSIDE_SCOPE: "the region whose obstacles the plan carries"}.get(self.obstacle, f"obstacle {self.obstacle}")


#: ``ClearanceReading.obstacle`` of a reading judged against the terrain.
TERRAIN = -2
#: ``ClearanceReading.obstacle`` of a position where the plan's obstacles may be incomplete.
OUTSIDE_SCOPE = -3


class ClearanceWatch:
    """Judge flown positions against ``world``'s obstacles (local metres around ``origin``).

    ``margin_m`` (horizontal, vertical) or one number for both; default half of the
    world's (planned) clearance. Only obstacles within ``search_m`` horizontally are
    measured; farther ones read as an infinite clearance. ``scope``: the plan's
    :class:`~pso_mission.planning.contract.ObstacleScope` (default: the world is complete).

    >>> from pso_mission.model.world import Clearance, World, rectangle
    >>> w = World.of([rectangle((0.0, 0.0), (10.0, 10.0), 20.0)], Clearance(5, 5))
    >>> watch = ClearanceWatch(w, GeoPoint(47.0, 8.0, 400.0))
    >>> watch.margin_m
    (2.5, 2.5)
    >>> r = watch.judge_enu(np.array([8.0, 0.0, 10.0]))
    >>> (round(r.clearance_m, 6), r.too_close)
    (3.0, False)
    >>> watch.judge_enu(np.array([6.0, 0.0, 10.0])).too_close
    True
    """

    def __init__(self, world: World, origin: GeoPoint, margin_m=None, *, search_m: float = WATCH_SEARCH_M,
                 scope: ObstacleScope | None = None) -> None:
        planned = world.clearance
        if margin_m is None:
            margin = (planned.horizontal_m / 2.0, planned.vertical_m / 2.0)
        elif np.ndim(margin_m) == 0:
            margin = (float(margin_m), float(margin_m))
        else:
            margin = tuple(float(m) for m in margin_m)
        if len(margin) != 2 or not all(math.isfinite(m) and m >= 0 for m in margin):
            raise InputError(f"clearance margin {margin_m!r} must be zero or a positive number of metres")
        self.world = world
        self.origin = origin
        self.margin_m: tuple[float, float] = margin
        self.search_m = float(search_m)
        geoms, heights = [], []
        for obstacle in world.obstacles:
            if isinstance(obstacle, Cylinder):
                geoms.append(Point(obstacle.center_m).buffer(obstacle.radius_m, quad_segs=32))
            else:
                geoms.append(Polygon(obstacle.vertices_m))
            heights.append(obstacle.top_m)
        self._footprints = np.array(geoms, dtype=object)
        self._heights = np.array(heights, dtype=float)
        self._cylinders = [
            (i, np.asarray(o.center_m, dtype=float), float(o.radius_m))
            for i, o in enumerate(world.obstacles)
            if isinstance(o, Cylinder)
        ]
        self._tree = shapely.STRtree(list(geoms)) if geoms else None
        self.scope = scope
        # Where every obstacle within search_m is carried: the region shrunk by search_m.
        self._trusted = None if scope is None else trusted_region(scope, self.search_m)

    def covers_enu(self, points_enu: np.ndarray) -> np.ndarray:
        """Whether the watch sees every obstacle near local points ``(n, 2|3)``, ``(n,)``
        (always, without a scope)."""
        pts = np.asarray(points_enu, dtype=float).reshape(-1, np.shape(points_enu)[-1])
        if self._trusted is None:
            return np.ones(len(pts), dtype=bool)
        return shapely.contains_xy(self._trusted, pts[:, 0], pts[:, 1])

    def covers_route_enu(self, route_enu: np.ndarray) -> bool:
        """Whether the whole polyline ``(k, 2|3)`` lies where the watch sees every obstacle."""
        xy = np.asarray(route_enu, dtype=float)[:, :2]
        if self._trusted is None:
            return True
        shape = LineString(xy) if len(xy) > 1 else Point(xy[0])
        return bool(self._trusted.contains(shape))

    def to_enu(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        """A vehicle position in the plan's local frame, shape (3,) (height above the origin's level)."""
        e, n, _ = geodetic_to_enu(np.array([[lat_deg, lon_deg, alt_amsl_m]]), self.origin)[0]
        return np.array([float(e), float(n), float(alt_amsl_m - self.origin.alt_m)])

    def ground_amsl_m(self, lat_deg: float, lon_deg: float) -> float:
        """The plan's ground at a position, metres AMSL (the origin's altitude without terrain)."""
        if self.world.terrain is None:
            return self.origin.alt_m
        e, n, _ = geodetic_to_enu(np.array([[lat_deg, lon_deg, self.origin.alt_m]]), self.origin)[0]
        return self.origin.alt_m + float(self.world.terrain.ground_at(np.array([[e, n]]))[0])

    def judge(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> ClearanceReading:
        """:meth:`judge_enu` of a geodetic position."""
        return self.judge_enu(self.to_enu(lat_deg, lon_deg, alt_amsl_m))

    def judge_leg(self, start_enu: np.ndarray | None, end_enu: np.ndarray, via_enu=(), spacing_m: float = 0.5) -> ClearanceReading:
        """The closest :meth:`judge_enu` along the way flown between two samples (3,).

        Telemetry comes a few times a second; a vehicle (or a sped-up simulator) moves
        metres between two reports, so the watch judges the way between them too: the
        straight line when both samples are on one leg of the mission, through the
        mission's waypoints ``via_enu`` (k, 3) that it passed in between (an autopilot
        flies straight from waypoint to waypoint; the chord across a corner would cut past
        a building the vehicle went round). ``via_enu`` None: the way is unknown (the
        mission went back, or none is flown): the straight line is judged while it is
        short (:attr:`max_leg_m`), a longer one at its end sample only, its length
        reported as ``unjudged_m``.
        """
        end = np.asarray(end_enu, dtype=float).reshape(3)
        if start_enu is None:
            return self.judge_enu(end)
        start = np.asarray(start_enu, dtype=float).reshape(3)
        if via_enu is None:
            length_m = float(np.linalg.norm(end - start))
            if length_m > self.max_leg_m:
                r = self.judge_enu(end)
                return ClearanceReading(r.clearance_m, r.obstacle, r.too_close, length_m)
            via_enu = ()
        corners = np.vstack([start[None], np.asarray(via_enu, dtype=float).reshape(-1, 3), end[None]])
        readings = []
        for a, b in zip(corners[:-1], corners[1:]):
            n = max(int(math.ceil(float(np.linalg.norm(b - a)) / spacing_m)), 1)
            readings += [self.judge_enu(a + (b - a) * t) for t in np.linspace(0.0, 1.0, n + 1)[1:]]
        closest = min(readings, key=lambda r: r.clearance_m)
        outside = any(r.obstacle == OUTSIDE_SCOPE for r in readings)
        return ClearanceReading(closest.clearance_m, OUTSIDE_SCOPE if outside else closest.obstacle,
                                any(r.too_close for r in readings))

    @property
    def max_leg_m(self) -> float:
        """The longest way of unknown shape between two samples judged as a straight line:
        twice the horizontal margin (at least 2 m), so that every point judged is within
        one margin of a sample where the vehicle really was."""
        return max(2.0 * self.margin_m[0], 2.0)

    def judge_enu(self, point_enu: np.ndarray) -> ClearanceReading:
        """The clearance a local point (3,) keeps (from the obstacles and the terrain) and
        whether it is within the margin."""
        p = np.asarray(point_enu, dtype=float).reshape(3)
        reading = self._judge_obstacles(p)
        ground = self._ground_reading(p)
        if ground is not None:
            closest = ground if ground.clearance_m < reading.clearance_m else reading
            reading = ClearanceReading(closest.clearance_m, closest.obstacle, reading.too_close or ground.too_close)
        if not self.covers_enu(p[None])[0]:
            # Obstacles the plan left out may be near: never read as clear.
            return ClearanceReading(reading.clearance_m, OUTSIDE_SCOPE, True)
        return reading

    def _ground_reading(self, p: np.ndarray) -> ClearanceReading | None:
        """The height above the terrain (highest within the horizontal margin), or None
        (no terrain, or within the take-off column)."""
        terrain = self.world.terrain
        if terrain is None:
            return None
        if float(np.hypot(*(p[:2] - np.asarray(terrain.takeoff_xy_m)))) <= max(self.world.clearance.horizontal_m, 1.0):
            return None
        mh, mv = self.margin_m
        ring = np.vstack([p[:2], p[:2] + mh * self._ring])
        height = float(p[2] - np.max(terrain.ground_at(ring)))
        return ClearanceReading(height, TERRAIN, height < mv)

    _ring = np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 16, endpoint=False)),
                             np.sin(np.linspace(0, 2 * np.pi, 16, endpoint=False))])

    def _judge_obstacles(self, p: np.ndarray) -> ClearanceReading:
        if self._tree is None:
            return ClearanceReading(math.inf, -1, False)
        here = Point(float(p[0]), float(p[1]))
        near = self._tree.query(here, predicate="dwithin", distance=self.search_m)
        if len(near) == 0:
            return ClearanceReading(math.inf, -1, False)
        sideways = shapely.distance(self._footprints[near], here).astype(float)
        # Cylinders exactly, not through their polygon approximation.
        index_of = {int(k): j for j, k in enumerate(near)}
        for i, centre, radius in self._cylinders:
            j = index_of.get(i)
            if j is not None:
                sideways[j] = max(0.0, float(np.hypot(*(p[:2] - centre))) - radius)
        above = p[2] - self._heights[near]
        clearance = np.maximum(sideways, above)
        k = int(np.argmin(clearance))
        mh, mv = self.margin_m
        too_close = bool(np.any((sideways < mh) & (above < mv)))
        return ClearanceReading(float(clearance[k]), int(near[k]), too_close)
