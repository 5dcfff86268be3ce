"""What a plan file carries of the world: the obstacles within reach of the planned flight.

A plan travels with its obstacles so that ``fly`` can watch the clearance (issues #10,
#11); a whole district (11,000 buildings) made 12-14 MB report and mission files that
cost as much CPU to write as the planning. The vehicle flies the trajectory, and from
any point of it may go straight home (RTL) or hold: every such position lies in the
convex hull of the flown path, home and the user. :func:`carried_plan` keeps the
obstacles whose footprint reaches into that hull grown by ``margin_m``
(:data:`REACH_MARGIN_M`), and records in the problem's
:class:`~pso_mission.planning.contract.ObstacleScope` the region, how many were left out
and the obstacle file's SHA-256. The clearance watch looks ``search_m`` (100 m) around a
position: anywhere more than that inside the region it sees every obstacle the full
world has there, and beyond it says it cannot (``fly`` holds).

>>> import numpy as np
>>> from pso_mission.model.world import Cylinder, World
>>> region = reach_region(np.array([[0.0, 0.0], [1000.0, 0.0]]), 250.0)
>>> kept = keep_within(World((Cylinder((500.0, 200.0), 5.0, 30.0), Cylinder((500.0, 900.0), 5.0, 30.0))), region)
>>> kept.tolist()
[True, False]
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import shapely
from shapely.geometry import MultiPoint, Polygon
from shapely.geometry.polygon import orient

from ..model.world import Cylinder, World
from .contract import ObstacleScope, Plan

__all__ = ["REACH_MARGIN_M", "WATCH_SEARCH_M", "reach_region", "keep_within", "carried_plan", "scope_region",
           "trusted_region"]

#: How far beyond the flight's convex hull the carried obstacles reach: the clearance watch's
#: look-around (:data:`WATCH_SEARCH_M`) plus 150 m of straying off the planned track.
REACH_MARGIN_M = 250.0
#: The clearance watch's default search radius (``ClearanceWatch(search_m=...)``).
WATCH_SEARCH_M = 100.0


def reach_region(points_xy: np.ndarray, margin_m: float) -> Polygon:
    """The convex hull of ``points_xy`` ``(n, 2)`` grown by ``margin_m`` > 0 (a polygon, its
    ring counter-clockwise; round ends as 8 chords a quarter turn, inside the true disc)."""
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    return orient(MultiPoint([tuple(p) for p in pts]).convex_hull.buffer(margin_m, quad_segs=8), 1.0)


def keep_within(world: World, region: Polygon) -> np.ndarray:
    """Whether each obstacle's footprint reaches into ``region``, ``(n_obstacles,)`` bool (exact
    for circles and polygons)."""
    n = len(world.obstacles)
    keep = np.zeros(n, dtype=bool)
    shapely.prepare(region)
    polys = [i for i, o in enumerate(world.obstacles) if not isinstance(o, Cylinder)]
    if polys:
        shapes = np.array([Polygon(world.obstacles[i].vertices_m) for i in polys], dtype=object)
        keep[polys] = shapely.intersects(region, shapes)
    circles = [i for i, o in enumerate(world.obstacles) if isinstance(o, Cylinder)]
    if circles:
        centres = shapely.points(np.array([world.obstacles[i].center_m for i in circles], dtype=float))
        radii = np.array([world.obstacles[i].radius_m for i in circles], dtype=float)
        keep[circles] = shapely.distance(region, centres) <= radii
    return keep


def carried_plan(plan: Plan, *, margin_m: float = REACH_MARGIN_M, source: str = "",
                 source_sha256: str | None = None) -> Plan:
    """``plan`` with only the obstacles within reach of its flight (see the module docstring).

    Returns ``plan`` itself when every obstacle is within reach (nothing recorded);
    otherwise a plan whose problem holds the kept obstacles (in their order) and an
    :class:`~pso_mission.planning.contract.ObstacleScope`.
    """
    problem = plan.problem
    world = problem.world
    if not world.obstacles:
        return plan
    path = plan.path_enu[:, :2]
    points = np.vstack([path, np.asarray(plan.result.path_enu, dtype=float)[:, :2], problem.start[None, :2],
                        np.zeros((1, 2)), problem.user[None, :2]]
                       + [np.asarray(u.position_enu, dtype=float)[None, :2] for u in problem.users])
    region = reach_region(points, margin_m)
    keep = keep_within(world, region)
    if keep.all():
        return plan
    ring = np.asarray(region.exterior.coords, dtype=float)[:-1]
    scope = ObstacleScope(tuple(map(tuple, ring)), margin_m, int(np.count_nonzero(~keep)), source, source_sha256)
    kept = World(tuple(o for o, k in zip(world.obstacles, keep) if k), world.clearance, world.area_m, world.terrain)
    return Plan(replace(problem, world=kept, obstacle_scope=scope), plan.result, plan.trajectory)


def scope_region(scope: ObstacleScope) -> Polygon:
    """The region of ``scope`` as a shapely polygon."""
    return Polygon(scope.region_enu)


def trusted_region(scope: ObstacleScope, search_m: float = WATCH_SEARCH_M) -> Polygon:
    """Where a watch looking ``search_m`` around a position sees every obstacle: the region
    shrunk by ``search_m`` (possibly empty)."""
    inner = scope_region(scope).buffer(-search_m, quad_segs=8)
    shapely.prepare(inner)
    return inner

