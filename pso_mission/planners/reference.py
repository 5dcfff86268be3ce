"""Reference solutions for the benchmark (never used to plan).

2D (a flat problem: start at the serving altitude, fixed altitude). The shortest path
from S into the free part of the serving disc among the obstacles that block that
altitude is a taut string: straight legs between convex vertices of the obstacles
(bitangents) and a last leg to the disc. We solve it with a visibility graph and
Dijkstra, whose targets are, for every node, its radial projection onto the disc
(the nearest disc point, when that leg is free) and the points where the disc's circle
meets an obstacle or the area boundary (the nearest free disc points when the radial
one is blocked).

"Exact" with round shapes. Cylinders and the rounded corners of footprints grown by a
clearance are not polygons. We solve twice: with *circumscribed* polygons (every
chord at least the true radius away: the path is feasible, its length an upper bound)
and with *inscribed* polygons (vertices on the true boundary: the obstacles shrink, the
length is a lower bound). With ``quad_segs = 16`` (64-gon circles) the two differ by
at most the arc overhead tan(x)/x - sin(x)/x with x = pi/64, i.e. < 0.13 % of the
length wrapped around round shapes, and typically < 0.01 % of the path. Prisms
without clearance are exact (up to a 1e-6 m outward offset that keeps tangent legs
clear of floating-point contact).

3D (start below the serving altitude, e.g. take-off). Bounds, not an optimum:

- Lower bound. Let H be the highest altitude a path reaches (H >= max(z_S, z_end)).
  Its horizontal projection avoids every obstacle taller than H, so it is at least
  L(H) = the 2D lower bound among those obstacles; it climbs and descends at least
  V(H) = (H - z_S) + (H - z_end) in total, and with a climb limit its horizontal length
  is at least V / tan(limit). A 3D length is at least sqrt(horizontal^2 + vertical^2)
  (triangle inequality for the (horizontal, vertical) split), so
  LB = min over H in {max(z_S, z_end)} + {obstacle tops above it} of
  sqrt(max(L(H), V(H) / tan)^2 + V(H)^2) (L(H) is constant between tops).
- Upper bound. For each threshold T (every obstacle top, and "none"), take the 2D
  upper-bound route avoiding obstacles taller than T, then fly the shortest altitude
  profile over it that stays above the obstacles of height <= T it crosses: the upper
  convex hull of the (arc length, top) corners of their crossings and the two ends
  (a taut string over a skyline). Keep the shortest profile whose slopes respect the
  climb limit and whose 3D path passes the world's exact collision test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, Point, Polygon

from ..errors import InputError
from ..model.world import Cylinder, World
from .base import PlanProblem
from .visgraph import _circle_hits  # the circle crossings are plain algebra: shared

__all__ = ["Reference", "shortest_path_2d", "reference_solution"]

QUAD_SEGS = 16
_OUTSET_M = 1e-6
#: The visibility graph here tests all vertex pairs (memory and time grow with the
#: square): beyond this many convex corners it refuses (1,000 city buildings, about
#: 30,000 corners, once took 488 s and 16.9 GB).
MAX_CORNERS = 3000


@dataclass(frozen=True)
class Reference:
    """A reference solution: ``upper_m`` is the length of ``path_enu`` (feasible) or inf.

    lower_m: a proven lower bound on the shortest feasible path's length.
    exact: True for 2D problems (upper and lower differ only by the polygon tolerance).
    path_enu: (k, 3) the feasible path achieving ``upper_m``, or None.
    """

    upper_m: float
    lower_m: float
    path_enu: np.ndarray | None
    exact: bool
    note: str = ""

    @property
    def feasible(self) -> bool:
        return self.path_enu is not None


def _obstacle_shapes(world: World, alt_m: float, outer: bool) -> list:
    """Grown footprints of obstacles that block altitude ``alt_m``, as shapely polygons."""
    c = world.clearance.horizontal_m
    grow = 1.0 / math.cos(math.pi / (4 * QUAD_SEGS)) if outer else 1.0
    shapes = []
    for obstacle, top in zip(world.obstacles, world.tops_m):
        if not alt_m < top:
            continue
        if isinstance(obstacle, Cylinder):
            radius = (obstacle.radius_m + c) * grow + (_OUTSET_M if outer else 0.0)
            shapes.append(Point(obstacle.center_m).buffer(radius, quad_segs=QUAD_SEGS))
        else:
            poly = Polygon(obstacle.vertices_m)
            if c > 0:
                poly = poly.buffer(c * grow + (_OUTSET_M if outer else 0.0), quad_segs=QUAD_SEGS)
            elif outer:
                poly = poly.buffer(_OUTSET_M, join_style="mitre", mitre_limit=100.0)
            shapes.append(poly)
    return shapes


def _convex_vertices(polys: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices (n, 2), previous (n, 2), next (n, 2)) of the convex corners of the exteriors."""
    pts, prev, nxt = [], [], []
    for poly in polys:
        ring = np.asarray(poly.exterior.coords)[:-1]
        if shapely.is_ccw(poly.exterior):
            ring = ring[::-1]  # make it clockwise: convex corners turn right
        p, q = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
        turn = (ring[:, 0] - p[:, 0]) * (q[:, 1] - ring[:, 1]) - (ring[:, 1] - p[:, 1]) * (q[:, 0] - ring[:, 0])
        convex = turn < 0
        pts.append(ring[convex])
        prev.append(p[convex])
        nxt.append(q[convex])
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(pts), np.concatenate(prev), np.concatenate(nxt)


def _tangent_at(u: np.ndarray, u_prev: np.ndarray, u_next: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Whether the line u->v leaves the corner at u without entering its polygon, (m,)."""
    d = v - u
    c1 = d[:, 0] * (u_prev[:, 1] - u[:, 1]) - d[:, 1] * (u_prev[:, 0] - u[:, 0])
    c2 = d[:, 0] * (u_next[:, 1] - u[:, 1]) - d[:, 1] * (u_next[:, 0] - u[:, 0])
    return c1 * c2 >= -1e-9 * (np.abs(c1) + np.abs(c2) + 1e-300)


def _blocked(tree: shapely.STRtree, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each segment a->b (m, 2) enters the interior of an indexed polygon."""
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    blocked = np.zeros(len(a), dtype=bool)
    for predicate in ("crosses", "within"):
        hit = tree.query(lines, predicate=predicate)
        blocked[hit[0]] = True
    return blocked


def _in_area(world: World, xy: np.ndarray) -> np.ndarray:
    if world.area_m is None:
        return np.ones(len(xy), dtype=bool)
    (x0, x1), (y0, y1) = world.area_m
    return (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)


def shortest_path_2d(
    world: World, start_xy, b_xy, radius_m: float, alt_m: float, *, outer: bool = True
) -> tuple[float, np.ndarray | None]:
    """Shortest path from ``start_xy`` into the disc (``b_xy``, ``radius_m``) at ``alt_m``.

    Obstacles block when ``alt_m < top`` (with the world's clearance). ``outer`` uses
    circumscribed polygons (feasible path, upper bound), else inscribed ones (lower
    bound). Returns (length in metres, path (k, 2)), or (inf, None) if unreachable.

    >>> from pso_mission.model.world import Cylinder
    >>> w = World.of([Cylinder((50.0, 0.0), 10.0, 100.0)])
    >>> round(shortest_path_2d(w, (0, 0), (200, 0), 20.0, 50.0)[0], 1)  # around the tower
    181.2
    >>> shortest_path_2d(World(), (0, 0), (3, 4), 1.0, 50.0)[0]  # no obstacles
    4.0
    """
    start = np.asarray(start_xy, dtype=float)
    centre = np.asarray(b_xy, dtype=float)
    radius = float(radius_m) * (1 - 1e-9)
    shapes = _obstacle_shapes(world, alt_m, outer)
    union = shapely.unary_union(shapes) if shapes else None
    polys = [] if union is None or union.is_empty else list(getattr(union, "geoms", [union]))
    tree = shapely.STRtree(polys) if polys else None
    if polys and shapely.contains_xy(union, *start):
        return math.inf, None
    vert, vprev, vnext = _convex_vertices(polys)
    keep = _in_area(world, vert)
    vert, vprev, vnext = vert[keep], vprev[keep], vnext[keep]
    n_v = len(vert)
    if n_v > MAX_CORNERS:
        raise InputError(
            f"the reference solver handles at most {MAX_CORNERS} obstacle corners, this map has {n_v} at "
            f"{alt_m:g} m: use it on smaller maps (planners.visgraph scales to whole cities)"
        )
    nodes = np.vstack([start[None], vert])  # node 0 = S
    n = len(nodes)

    def visible(a, b):
        return ~_blocked(tree, a, b) if tree is not None else np.ones(len(a), dtype=bool)

    # Node-to-node edges: tangent at both vertex ends (S has no corner).
    rows, cols, weights = [], [], []
    ii, jj = np.triu_indices(n, k=1)
    ok = np.ones(len(ii), dtype=bool)
    vi, vj = ii > 0, jj > 0
    ok[vi] &= _tangent_at(nodes[ii[vi]], vprev[ii[vi] - 1], vnext[ii[vi] - 1], nodes[jj[vi]])
    ok[vj] &= _tangent_at(nodes[jj[vj]], vprev[jj[vj] - 1], vnext[jj[vj] - 1], nodes[ii[vj]])
    ii, jj = ii[ok], jj[ok]
    vis = visible(nodes[ii], nodes[jj])
    ii, jj = ii[vis], jj[vis]
    length = np.hypot(*(nodes[jj] - nodes[ii]).T)
    rows += [ii, jj]
    cols += [jj, ii]
    weights += [length, length]

    # Targets: radial projections of every node, and circle/boundary crossings.
    offset = nodes - centre
    dist = np.hypot(*offset.T)
    inside = dist <= radius
    radial = centre + offset * (radius / np.maximum(dist, 1e-12))[:, None]
    targets_from = [np.nonzero(~inside)[0]]
    targets_at = [radial[~inside]]
    boundary = []
    for poly in polys:
        ring = np.asarray(poly.exterior.coords)
        boundary.append(_circle_hits(ring[:-1], ring[1:], centre, radius))
    if world.area_m is not None:
        (x0, x1), (y0, y1) = world.area_m
        box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        boundary.append(_circle_hits(box[:-1], box[1:], centre, radius))
    crossings = np.concatenate(boundary) if boundary else np.zeros((0, 2))
    if len(crossings):
        # Pull crossings a hair towards the centre so they are inside the disc.
        crossings = centre + (crossings - centre) * (1 - 1e-9)
        src = np.repeat(np.arange(n), len(crossings))
        targets_from.append(src)
        targets_at.append(np.tile(crossings, (n, 1)))
    src = np.concatenate(targets_from)
    dst = np.concatenate(targets_at)
    good = _in_area(world, dst)
    if polys:
        good &= ~shapely.contains_xy(union, dst[:, 0], dst[:, 1])
    src_nodes = np.maximum(src, 1) - 1
    tangent = np.where(src > 0, _tangent_at(nodes[src], vprev[src_nodes], vnext[src_nodes], dst) if n_v else True, True)
    good &= tangent
    src, dst = src[good], dst[good]
    vis = visible(nodes[src], dst)
    src, dst = src[vis], dst[vis]
    t_index = n + np.arange(len(dst))
    leg = np.hypot(*(dst - nodes[src]).T)
    rows.append(src)
    cols.append(t_index)
    weights.append(leg)
    total = n + len(dst)
    graph = csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(total, total))
    dist_from_s, pred = dijkstra(graph, directed=True, indices=0, return_predecessors=True)
    goal_cost = np.concatenate([np.where(inside, dist_from_s[:n], np.inf), dist_from_s[n:]])
    goal = int(np.argmin(goal_cost))
    if not np.isfinite(goal_cost[goal]):
        return math.inf, None
    all_points = np.vstack([nodes, dst])
    chain = [goal]
    while chain[-1] != 0:
        chain.append(int(pred[chain[-1]]))
    path = all_points[chain[::-1]]
    return float(goal_cost[goal]), path


def _skyline_profile(world: World, route_xy: np.ndarray, z_start: float, z_end: float, threshold: float):
    """Shortest altitude profile over a 2D route above obstacles no taller than ``threshold``.

    Returns (s (m,), z (m,)) breakpoints along the route's arc length.
    """
    line = LineString(route_xy)
    total = line.length
    corners = [(0.0, z_start), (total, z_end)]
    shapes = _obstacle_shapes(world, -1.0, True)
    for shape, top in zip(shapes, world.tops_m):
        if top > threshold:
            continue
        piece = line.intersection(shape)
        if piece.is_empty:
            continue
        for part in getattr(piece, "geoms", [piece]):
            if part.length <= 0:
                continue
            s0, s1 = line.project(Point(part.coords[0])), line.project(Point(part.coords[-1]))
            top_up = float(top) + 1e-6
            corners += [(min(s0, s1), top_up), (max(s0, s1), top_up)]
    pts = sorted(set(corners))
    hull: list[tuple[float, float]] = []
    for p in pts:
        while len(hull) >= 2 and _cross2(hull[-2], hull[-1], p) >= 0:
            hull.pop()
        hull.append(p)
    s = np.array([h[0] for h in hull])
    z = np.array([h[1] for h in hull])
    return s, z


def _cross2(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _route_3d(route_xy: np.ndarray, s_prof: np.ndarray, z_prof: np.ndarray) -> np.ndarray:
    """Lift a 2D route to 3D with a piecewise-linear profile z(s)."""
    seg = np.hypot(*np.diff(route_xy, axis=0).T)
    s_route = np.concatenate([[0.0], np.cumsum(seg)])
    s_all = np.unique(np.concatenate([s_route, s_prof]))
    x = np.interp(s_all, s_route, route_xy[:, 0])
    y = np.interp(s_all, s_route, route_xy[:, 1])
    z = np.interp(s_all, s_prof, z_prof)
    return np.column_stack([x, y, z])


def reference_solution(problem: PlanProblem) -> Reference:
    """The benchmark's reference for a problem: exact in 2D, bounds in 3D."""
    world = problem.world
    start = problem.start
    z_end = problem.altitude_m
    region = problem.region
    radius = region.radius_at(z_end)
    b_xy = problem.user[:2]
    if region.satisfied(start[None])[0]:
        return Reference(0.0, 0.0, start[None].copy(), True, "start already served")
    flat = abs(start[2] - z_end) < 1e-9 and problem.altitude_limits_m in (None, (z_end, z_end))
    if flat:
        hi, path = shortest_path_2d(world, start[:2], b_xy, radius, z_end, outer=True)
        lo, _ = shortest_path_2d(world, start[:2], b_xy, radius, z_end, outer=False)
        if path is None:
            return Reference(math.inf, lo, None, True, "no feasible path (2D)")
        path3 = np.column_stack([path, np.full(len(path), z_end)])
        return Reference(hi, lo, path3, True, "2D visibility graph, 64-gon bracket")

    tan = math.inf if problem.climb_limit_deg >= 90 else math.tan(math.radians(problem.climb_limit_deg))
    tops = np.unique(world.tops_m)
    z_hi = max(start[2], z_end)
    lower = math.inf
    for h in [z_hi] + [float(t) for t in tops if t > z_hi]:
        length, _ = shortest_path_2d(world, start[:2], b_xy, radius, h, outer=False)
        vertical = (h - start[2]) + (h - z_end)
        horizontal = max(length, vertical / tan if math.isfinite(tan) else 0.0)
        lower = min(lower, math.hypot(horizontal, vertical))
    upper, best = math.inf, None
    for threshold in [-1.0] + [float(t) for t in tops]:
        length, route = shortest_path_2d(world, start[:2], b_xy, radius, threshold, outer=True)
        if route is None:
            continue
        s, z = _skyline_profile(world, route, start[2], z_end, threshold)
        slopes = np.abs(np.diff(z)) / np.maximum(np.diff(s), 1e-12)
        if math.isfinite(tan) and np.any(slopes > tan):
            continue
        path = _route_3d(route, s, z)
        if world.path_blocked(path) or not np.all(world.points_in_area(path)):
            continue
        value = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        if value < upper:
            upper, best = value, path
    note = "3D bounds: lower from the tallest-obstacle 2D bound plus climb; upper from skyline profiles"
    return Reference(upper, lower, best, False, note)
