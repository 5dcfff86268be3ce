"""Shortest paths among vertical obstacles by a lazy visibility graph (the swarm's seed).

Method. At one altitude the obstacles that block it are convex polygons in the plane
(cylinders and the convex pieces of prism footprints, grown by the clearance). The
shortest path from the start into the serving disc is a taut string: straight legs
between convex corners (bitangents) and a last leg into the disc (the radial
projection of a corner, or a point where the disc's circle meets an obstacle or the
area edge) (Lozano-Pérez & Wesley 1979). We build the visibility graph *lazily*
(corridor culling): first among no obstacle at all (the straight line), then only
among the obstacles some shortest path so far has run into, until the shortest path
among those is free of every obstacle. Obstacles far from the route are never
touched; the work grows with the obstacles near it, not with the map.

Round shapes (cylinders, corners grown by a clearance) are polygons with
``n_circle`` sides per full turn: *circumscribed* (``outer=True``: every point of the
true shape is inside, so the path is feasible and its length an upper bound) or
*inscribed* (``outer=False``: vertices on the true boundary, so the obstacles shrink
and the length is a lower bound). Removing obstacles never lengthens a shortest
path, so the inscribed length among *any* subset of the obstacles is a lower bound
too: the lazy loop's inscribed result is a proven lower bound at every step.

All geometry is vectorised numpy; the graph search is ``scipy.sparse.csgraph.dijkstra``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..model.spatial import GridIndex
from ..model.world import World

__all__ = ["Polygons", "Blockers", "obstacle_polygons", "Route", "shortest_route", "skyline_profile", "lift"]

_OUTSET_M = 1e-6  # circumscribed shapes grow by this: tangent legs stay clear of rounding
_CHUNK = 50_000  # segment x polygon pairs tested at once (bounds the memory)


@dataclass(frozen=True)
class Polygons:
    """Convex CCW polygons padded to a common vertex count.

    vertices: (n, V, 2), padded by repeating the last vertex
    count: (n,) real vertex count
    top_m: (n,) blocking top (height + vertical clearance)
    owner: (n,) obstacle index in the world
    bbox: (n, 4) xmin, ymin, xmax, ymax
    """

    vertices: np.ndarray
    count: np.ndarray
    top_m: np.ndarray
    owner: np.ndarray
    bbox: np.ndarray

    def subset(self, keep: np.ndarray) -> "Polygons":
        return Polygons(self.vertices[keep], self.count[keep], self.top_m[keep], self.owner[keep], self.bbox[keep])

    def __len__(self) -> int:
        return len(self.count)


def _regular(centres: np.ndarray, radii: np.ndarray, k: int) -> np.ndarray:
    theta = 2 * np.pi * (np.arange(k) + 0.5) / k
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return centres[:, None, :] + radii[:, None, None] * ring[None]


def _grown_pieces(verts: np.ndarray, c: float, n_circle: int, outer: bool) -> np.ndarray:
    """Convex CCW pieces ``(p, v, 2)`` (all with ``v`` distinct vertices) grown by ``c``, ``(p, w, 2)``."""
    p, v, _ = verts.shape
    if c <= 0:
        if not outer:
            return verts
        centroid = verts.mean(axis=1, keepdims=True)
        r = np.linalg.norm(verts - centroid, axis=2, keepdims=True)
        return centroid + (verts - centroid) * (1 + _OUTSET_M / np.maximum(r.min(axis=1, keepdims=True), 1e-3))
    edge = np.roll(verts, -1, axis=1) - verts  # edge i: vertex i -> i+1
    normal_angle = np.arctan2(-edge[..., 0], edge[..., 1])  # outward normal (dy, -dx) of a CCW edge
    a0 = np.roll(normal_angle, 1, axis=1)  # normal of the edge into vertex i
    turn = (normal_angle - a0) % (2 * np.pi)  # exterior angle at vertex i
    m = max(1, int(math.ceil(float(turn.max()) / (2 * np.pi / n_circle) - 1e-9)))
    delta = turn / m  # (p, v)
    if outer:
        j = np.arange(m) + 0.5
        ang = a0[..., None] + j * delta[..., None]  # (p, v, m)
        dist = c / np.cos(delta / 2)[..., None] + _OUTSET_M
    else:
        j = np.arange(m + 1)
        ang = a0[..., None] + j * delta[..., None]
        dist = np.full(ang.shape, c)
    pts = verts[:, :, None, :] + dist[..., None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    return pts.reshape(p, -1, 2)


def obstacle_polygons(world: World, *, outer: bool, n_circle: int = 32) -> Polygons:
    """Every obstacle's grown footprint as convex polygons (cylinders as ``n_circle``-gons)."""
    c = world.clearance.horizontal_m
    centres, radii, cyl_tops, cyl_owner = world._cylinders
    pieces = world._pieces
    groups: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    if len(centres):
        grow = (1 / math.cos(math.pi / n_circle)) if outer else 1.0
        r = radii * grow + (_OUTSET_M if outer else 0.0)
        groups.append((_regular(centres, r, n_circle), cyl_tops, cyl_owner))
    if len(pieces.top_m):
        # Real vertex count per piece (the padding repeats the last vertex).
        v = pieces.vertices
        distinct = np.concatenate([np.ones((len(v), 1), bool), np.any(np.abs(np.diff(v, axis=1)) > 0, axis=2)], axis=1)
        counts = distinct.sum(axis=1)
        for n_v in np.unique(counts):
            sel = np.nonzero(counts == n_v)[0]
            verts = v[sel][:, :n_v]
            groups.append((_grown_pieces(verts, c, n_circle, outer), pieces.top_m[sel], pieces.owner[sel]))
    if not groups:
        return Polygons(np.zeros((0, 3, 2)), np.zeros(0, int), np.zeros(0), np.zeros(0, int), np.zeros((0, 4)))
    width = max(g[0].shape[1] for g in groups)
    verts, counts, tops, owners = [], [], [], []
    for poly, top, owner in groups:
        pad = np.repeat(poly[:, -1:], width - poly.shape[1], axis=1)
        verts.append(np.concatenate([poly, pad], axis=1))
        counts.append(np.full(len(poly), poly.shape[1]))
        tops.append(top)
        owners.append(owner)
    vertices = np.concatenate(verts)
    bbox = np.concatenate([vertices.min(axis=1), vertices.max(axis=1)], axis=1)
    return Polygons(vertices, np.concatenate(counts), np.concatenate(tops), np.concatenate(owners), bbox)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _intervals(a: np.ndarray, b: np.ndarray, verts: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Open parameter interval ``(t0, t1)`` where ``a + t (b - a)`` is inside each convex polygon.

    a, b: (m, 2); verts: (m, V, 2) padded CCW; count: (m,). Returns two (m,) arrays.
    """
    v0 = verts
    v1 = np.roll(verts, -1, axis=1)
    # The padded tail's wrap-around edge closes the polygon: last real vertex -> vertex 0.
    e = v1 - v0
    real = np.arange(verts.shape[1])[None, :] < count[:, None]
    last = count - 1
    e[np.arange(len(e)), last] = verts[:, 0] - verts[np.arange(len(e)), last]
    d = b - a
    rel = a[:, None, :] - v0
    num = _cross(e[..., 0], e[..., 1], rel[..., 0], rel[..., 1])  # > 0: inside of edge
    den = _cross(e[..., 0], e[..., 1], d[:, None, 0], d[:, None, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -num / den
    lo = np.where(den > 0, root, -np.inf)
    hi = np.where(den < 0, root, np.inf)
    never = (den == 0) & (num <= 0)
    lo = np.where(never | ~real, np.where(real, np.inf, -np.inf), lo)
    hi = np.where(never | ~real, np.where(real, -np.inf, np.inf), hi)
    return lo.max(axis=1), hi.min(axis=1)


def _pairs_hit(a, b, verts, count, tol: float = 1e-9) -> np.ndarray:
    """Whether segment a->b (m, 2) enters the interior of polygon (m, V, 2), ``(m,)``."""
    out = np.zeros(len(a), dtype=bool)
    for s in range(0, len(a), _CHUNK):
        sl = slice(s, s + _CHUNK)
        t0, t1 = _intervals(a[sl], b[sl], verts[sl], count[sl])
        lo, hi = np.maximum(t0, 0.0), np.minimum(t1, 1.0)
        length = np.linalg.norm(b[sl] - a[sl], axis=1)
        out[sl] = (hi - lo) * np.maximum(length, 1e-12) > tol
    return out


class Blockers:
    """The polygons that block one altitude, with a grid index, for segment queries."""

    def __init__(self, polys: Polygons) -> None:
        self.polys = polys
        self.index = GridIndex.build(polys.bbox) if len(polys) else None
        self._centres = None

    def centres(self):
        """(centres (n, 2), bounding-box diagonals (n,), a KD-tree of the centres), built once."""
        if self._centres is None:
            from scipy.spatial import cKDTree

            centre = 0.5 * (self.polys.bbox[:, :2] + self.polys.bbox[:, 2:])
            size = np.hypot(self.polys.bbox[:, 2] - self.polys.bbox[:, 0], self.polys.bbox[:, 3] - self.polys.bbox[:, 1])
            self._centres = (centre, size, cKDTree(centre) if len(centre) else None)
        return self._centres

    def hits(self, a: np.ndarray, b: np.ndarray, active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(segment index, polygon index) pairs where segment a->b (m, 2) enters a polygon."""
        if self.index is None or len(a) == 0:
            return np.zeros(0, int), np.zeros(0, int)
        seg_out, poly_out = [], []
        step = max(1, _CHUNK // 8)
        for s in range(0, len(a), step):
            si, pi = self.index.query_segments(a[s : s + step], b[s : s + step], unique=False)
            si = si + s
            if active is not None:
                keep = active[pi]
                si, pi = si[keep], pi[keep]
            box = self.polys.bbox[pi]
            lo = np.minimum(a[si], b[si])
            hi = np.maximum(a[si], b[si])
            keep = (lo[:, 0] <= box[:, 2]) & (hi[:, 0] >= box[:, 0]) & (lo[:, 1] <= box[:, 3]) & (hi[:, 1] >= box[:, 1])
            si, pi = si[keep], pi[keep]
            hit = _pairs_hit(a[si], b[si], self.polys.vertices[pi], self.polys.count[pi])
            seg_out.append(si[hit])
            poly_out.append(pi[hit])
        return np.concatenate(seg_out), np.concatenate(poly_out)

    def blocked(self, a: np.ndarray, b: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        si, _ = self.hits(a, b, active)
        out = np.zeros(len(a), dtype=bool)
        out[si] = True
        return out

    def inside(self, points: np.ndarray, active: np.ndarray | None = None, tol_m: float = 1e-9) -> np.ndarray:
        """Whether points (m, 2) are strictly inside an (active) polygon (deeper than ``tol_m``), ``(m,)``."""
        out = np.zeros(len(points), dtype=bool)
        if self.index is None or len(points) == 0:
            return out
        si, pi = self.index.query_segments(points, points, unique=False)
        if active is not None:
            keep = active[pi]
            si, pi = si[keep], pi[keep]
        if len(si) == 0:
            return out
        verts, count = self.polys.vertices[pi], self.polys.count[pi]
        e = np.roll(verts, -1, axis=1) - verts
        last = count - 1
        e[np.arange(len(e)), last] = verts[:, 0] - verts[np.arange(len(e)), last]
        rel = points[si][:, None, :] - verts
        depth = _cross(e[..., 0], e[..., 1], rel[..., 0], rel[..., 1]) / np.maximum(np.hypot(e[..., 0], e[..., 1]), 1e-300)
        real = np.arange(verts.shape[1])[None, :] < count[:, None]
        depth = np.where(real, depth, np.inf).min(axis=1)
        out[si[depth > tol_m]] = True
        return out


@dataclass(frozen=True)
class Route:
    """A shortest route into the disc. path_xy: (k, 2); length_m its length (inf: none)."""

    length_m: float
    path_xy: np.ndarray | None
    n_active: int  # obstacles (polygons) the lazy graph ended with
    n_rounds: int  # lazy rounds
    active: np.ndarray | None = None  # (n,) bool: those polygons
    complete: bool = True  # False: the search gave up (size or round cap), no verdict


def _tangent(u, u_prev, u_next, v):
    """Whether the line u->v leaves the corner u without entering its polygon, (m,)."""
    d = v - u
    c1 = d[:, 0] * (u_prev[:, 1] - u[:, 1]) - d[:, 1] * (u_prev[:, 0] - u[:, 0])
    c2 = d[:, 0] * (u_next[:, 1] - u[:, 1]) - d[:, 1] * (u_next[:, 0] - u[:, 0])
    return c1 * c2 >= -1e-9 * (np.abs(c1) + np.abs(c2) + 1e-300)


def _circle_hits(a, b, centre, radius):
    d = b - a
    f = a - centre
    qa = np.einsum("ij,ij->i", d, d)
    qb = 2 * np.einsum("ij,ij->i", f, d)
    qc = np.einsum("ij,ij->i", f, f) - radius**2
    disc = qb**2 - 4 * qa * qc
    ok = (disc >= 0) & (qa > 0)
    out = []
    for sign in (-1.0, 1.0):
        t = (-qb[ok] + sign * np.sqrt(disc[ok])) / (2 * qa[ok])
        keep = (t >= 0) & (t <= 1)
        out.append(a[ok][keep] + t[keep, None] * d[ok][keep])
    return np.concatenate(out)


def shortest_route(
    blockers: "Blockers",
    start_xy: np.ndarray,
    b_xy: np.ndarray,
    radius_m: float,
    area: tuple[float, float, float, float] | None,
    *,
    allowed: np.ndarray | None = None,
    initial_active: np.ndarray | None = None,
    max_rounds: int = 200,
    max_nodes: int | None = None,
    deadline: float = math.inf,
) -> Route:
    """Shortest route from ``start_xy`` into the disc (``b_xy``, ``radius_m``) avoiding polygons.

    blockers: the polygons with their index; ``allowed`` (n,) bool selects the ones to
    avoid (default all). Lazy: the visibility graph grows only by the polygons that
    some intermediate shortest path enters, starting from ``initial_active``.
    ``area``: (xmin, xmax, ymin, ymax) or None. With ``max_nodes``, gives up (a route
    with ``complete=False`` and no path) once the graph would hold more corners: it
    costs their square; also once ``deadline`` (``time.perf_counter()``) has passed.
    """
    polys = blockers.polys
    start = np.asarray(start_xy, dtype=float)
    centre = np.asarray(b_xy, dtype=float)
    radius = float(radius_m) * (1 - 1e-9)  # rounding never puts the endpoint outside
    if radius < 0:
        return Route(math.inf, None, 0, 0)
    n_all = len(polys)
    allowed = np.ones(n_all, dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
    active = np.zeros(n_all, dtype=bool) if initial_active is None else (np.asarray(initial_active, bool) & allowed)
    if n_all and blockers.inside(start[None], allowed)[0]:
        return Route(math.inf, None, 0, 0)
    # Area edge crossings of the circle are fixed targets.
    fixed_targets = np.zeros((0, 2))
    if area is not None:
        x0, x1, y0, y1 = area
        box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        fixed_targets = _circle_hits(box[:-1], box[1:], centre, radius)

    def in_area(p):
        if area is None:
            return np.ones(len(p), bool)
        return (p[:, 0] >= area[0]) & (p[:, 0] <= area[1]) & (p[:, 1] >= area[2]) & (p[:, 1] <= area[3])

    rounds = 0
    while rounds < max_rounds:
        if (max_nodes is not None and int(polys.count[active].sum()) > max_nodes) or (
            rounds and time.perf_counter() > deadline
        ):
            return Route(math.inf, None, int(active.sum()), rounds, active, complete=False)
        rounds += 1
        ids = np.nonzero(active)[0]
        sub = polys.subset(ids)
        # Nodes: start + every vertex of the active polygons that is not inside another one.
        k = sub.vertices.shape[1]
        real = np.arange(k)[None, :] < sub.count[:, None]
        vert = sub.vertices[real]
        idx_in_poly = np.nonzero(real)[1]
        owner_poly = np.nonzero(real)[0]
        cnt = sub.count[owner_poly]
        prev = sub.vertices[owner_poly, (idx_in_poly - 1) % cnt]
        nxt = sub.vertices[owner_poly, (idx_in_poly + 1) % cnt]
        ok = in_area(vert)
        if len(vert):
            ok &= ~blockers.inside(vert, active)
        vert, prev, nxt = vert[ok], prev[ok], nxt[ok]
        nodes = np.vstack([start[None], vert])
        n = len(nodes)
        # Node-to-node edges, tangent at both ends (the start has no corner).
        ii, jj = np.triu_indices(n, k=1)
        good = np.ones(len(ii), dtype=bool)
        vi = ii > 0
        good[vi] &= _tangent(nodes[ii[vi]], prev[ii[vi] - 1], nxt[ii[vi] - 1], nodes[jj[vi]])
        good &= _tangent(nodes[jj], prev[jj - 1], nxt[jj - 1], nodes[ii])
        ii, jj = ii[good], jj[good]
        if len(ids) and len(ii):
            vis = ~blockers.blocked(nodes[ii], nodes[jj], active)
            ii, jj = ii[vis], jj[vis]
        length = np.hypot(*(nodes[jj] - nodes[ii]).T)
        # Targets: radial projections, circle crossings with active polygons and the area edge.
        offset = nodes - centre
        dist = np.hypot(*offset.T)
        inside_disc = dist <= radius
        radial = centre + offset * (radius / np.maximum(dist, 1e-12))[:, None]
        src = [np.nonzero(~inside_disc)[0]]
        dst = [radial[~inside_disc]]
        crossings = [fixed_targets]
        if len(ids):
            ring_a = sub.vertices
            ring_b = np.roll(sub.vertices, -1, axis=1)
            ring_b[np.arange(len(sub)), sub.count - 1] = sub.vertices[:, 0]
            near = np.hypot(*(sub.vertices.mean(axis=1) - centre).T) < radius + np.hypot(
                sub.bbox[:, 2] - sub.bbox[:, 0], sub.bbox[:, 3] - sub.bbox[:, 1]
            )
            if np.any(near):
                crossings.append(_circle_hits(ring_a[near].reshape(-1, 2), ring_b[near].reshape(-1, 2), centre, radius))
        cross = np.concatenate(crossings)
        if len(cross):
            cross = centre + (cross - centre) * (1 - 1e-9)
            src.append(np.repeat(np.arange(n), len(cross)))
            dst.append(np.tile(cross, (n, 1)))
        src = np.concatenate(src)
        dst = np.concatenate(dst)
        keep = in_area(dst)
        if len(ids) and len(dst):
            keep &= ~blockers.inside(dst, active)
        vsrc = src > 0
        tan_ok = np.ones(len(src), dtype=bool)
        tan_ok[vsrc] = _tangent(nodes[src[vsrc]], prev[src[vsrc] - 1], nxt[src[vsrc] - 1], dst[vsrc])
        keep &= tan_ok
        src, dst = src[keep], dst[keep]
        if len(ids) and len(src):
            vis = ~blockers.blocked(nodes[src], dst, active)
            src, dst = src[vis], dst[vis]
        total = n + len(dst)
        rows = np.concatenate([ii, jj, src])
        cols = np.concatenate([jj, ii, n + np.arange(len(dst))])
        w = np.concatenate([length, length, np.hypot(*(dst - nodes[src]).T)])
        graph = csr_matrix((np.maximum(w, 1e-12), (rows, cols)), shape=(total, total))
        dist_s, pred = dijkstra(graph, directed=True, indices=0, return_predecessors=True)
        goal_cost = np.concatenate([np.where(inside_disc, dist_s[:n], np.inf), dist_s[n:]])
        goal = int(np.argmin(goal_cost))
        if not np.isfinite(goal_cost[goal]):
            return Route(math.inf, None, int(active.sum()), rounds, active)
        points = np.vstack([nodes, dst])
        chain = [goal]
        while chain[-1] != 0:
            chain.append(int(pred[chain[-1]]))
        path = points[chain[::-1]]
        if len(path) == 1:
            return Route(0.0, path, int(active.sum()), rounds, active)
        _, hit = blockers.hits(path[:-1], path[1:], allowed & ~active)
        if len(hit) == 0:
            return Route(float(goal_cost[goal]), path, int(active.sum()), rounds, active)
        active[hit] = True
    return Route(math.inf, None, int(active.sum()), rounds, active, complete=False)


# -- 3D: a 2D route among the obstacles it cannot fly over, a taut climb over the rest --


def skyline_profile(
    blockers: "Blockers", over: np.ndarray, route_xy: np.ndarray, z_start: float, z_end: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shortest altitude profile over a 2D route that stays above every polygon it crosses.

    over: (n,) bool, the polygons that may be flown over (their ``top_m``). Returns
    (s (j,), z (j,)) breakpoints along the route's arc length (the upper convex hull of
    the crossings' corners and the two ends), and the crossings: polygon index (c,),
    arc length where the route enters (c,) and leaves (c,) it.
    """
    seg = np.diff(route_xy, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    s_at = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = float(s_at[-1])
    polys = blockers.polys
    si, pi = blockers.hits(route_xy[:-1], route_xy[1:], over)
    corners = [np.array([[0.0, z_start], [total, z_end]])]
    s0 = s1 = np.zeros(0)
    if len(si):
        t0, t1 = _intervals(route_xy[si], route_xy[si + 1], polys.vertices[pi], polys.count[pi])
        t0, t1 = np.clip(t0, 0, 1), np.clip(t1, 0, 1)
        top = polys.top_m[pi] + 1e-6
        s0, s1 = s_at[si] + t0 * seg_len[si], s_at[si] + t1 * seg_len[si]
        corners.append(np.column_stack([s0, top]))
        corners.append(np.column_stack([s1, top]))
    pts = np.unique(np.concatenate(corners), axis=0)  # sorted by s, then z
    hull: list[np.ndarray] = []
    for p in pts:
        while len(hull) >= 2 and _cross(*(hull[-1] - hull[-2]), *(p - hull[-2])) >= 0:
            hull.pop()
        hull.append(p)
    h = np.array(hull)
    return h[:, 0], h[:, 1], pi, s0, s1


def lift(route_xy: np.ndarray, s_prof: np.ndarray, z_prof: np.ndarray) -> np.ndarray:
    """A 2D route ``(k, 2)`` lifted to 3D by a piecewise-linear profile z(s), ``(k', 3)``."""
    seg = np.hypot(*np.diff(route_xy, axis=0).T)
    s_route = np.concatenate([[0.0], np.cumsum(seg)])
    s_all = np.unique(np.concatenate([s_route, np.clip(s_prof, 0, s_route[-1])]))
    x = np.interp(s_all, s_route, route_xy[:, 0])
    y = np.interp(s_all, s_route, route_xy[:, 1])
    z = np.interp(s_all, s_prof, z_prof)
    return np.column_stack([x, y, z])


def local_route(
    blockers: "Blockers",
    start_xy: np.ndarray,
    b_xy: np.ndarray,
    radius_m: float,
    area: tuple[float, float, float, float] | None,
    *,
    allowed: np.ndarray | None = None,
    edge_m: float = 150.0,
    corridor_m: float = 300.0,
    axis_xy: np.ndarray | None = None,
) -> Route:
    """A short route on the *local* visibility graph: edges no longer than ``edge_m``.

    For dense maps, where the lazy full graph grows with the square of the obstacles
    near the route. Nodes are the corners of the ``allowed`` polygons within
    ``corridor_m`` of ``axis_xy`` (a polyline ``(k, 2)``, default the straight line from
    the start to B: corridor culling); the
    start and the disc targets join nodes within ``edge_m`` too. Every edge is tested
    exactly, so the route is feasible; it is near-optimal, not exact (a long free leg
    becomes a chain of shorter ones; the caller pulls it straight). The corridor and
    the edge length double until a route is found.
    """
    from scipy.spatial import cKDTree

    polys = blockers.polys
    start = np.asarray(start_xy, dtype=float)
    centre = np.asarray(b_xy, dtype=float)
    radius = float(radius_m) * (1 - 1e-9)
    allowed = np.ones(len(polys), bool) if allowed is None else np.asarray(allowed, bool)
    if radius < 0 or (len(polys) and blockers.inside(start[None], allowed)[0]):
        return Route(math.inf, None, 0, 0)
    line = np.vstack([start, centre]) if axis_xy is None else np.asarray(axis_xy, dtype=float)
    seg_a, seg_d = line[:-1], np.diff(line, axis=0)
    seg_len2 = np.maximum(np.einsum("ij,ij->i", seg_d, seg_d), 1e-18)

    seg_len = np.sqrt(seg_len2)

    def samples_along(spacing_m: float) -> np.ndarray:
        """Points along the axis at most ``spacing_m`` apart, both ends included, ``(s, 2)``."""
        k = np.maximum(np.ceil(seg_len / spacing_m).astype(int), 1)
        t = np.concatenate([np.arange(j) / j for j in k] + [np.ones(1)])
        seg_of = np.concatenate([np.repeat(np.arange(len(seg_a)), k), [len(seg_a) - 1]])
        return seg_a[seg_of] + t[:, None] * seg_d[seg_of]

    rounds = 0
    poly_centre, poly_size, centre_tree = blockers.centres()
    max_size = float(poly_size.max()) if len(poly_size) else 0.0
    while rounds < 6:
        rounds += 1
        # Corridor culling: the corridor is the points within ``corridor_m`` of a sample of
        # the axis (samples a quarter of that apart: within an eighth of the true distance).
        dense = samples_along(corridor_m / 4)
        axis_tree = cKDTree(dense)

        def off_axis(p):
            return axis_tree.query(p)[0] if len(p) else np.zeros(0)

        sparse = samples_along(corridor_m)
        hits = centre_tree.query_ball_point(sparse, 1.5 * corridor_m + max_size) if len(poly_size) else []
        cand = np.unique(np.concatenate([np.asarray(h, dtype=int) for h in hits])) if len(hits) else np.zeros(0, int)
        cand = cand[allowed[cand]]
        sub_ids = cand[off_axis(poly_centre[cand]) <= corridor_m + poly_size[cand]]
        sub = polys.subset(sub_ids)
        k = sub.vertices.shape[1]
        real = np.arange(k)[None, :] < sub.count[:, None]
        owner_poly, idx_in_poly = np.nonzero(real)
        vert = sub.vertices[owner_poly, idx_in_poly]
        cnt = sub.count[owner_poly]
        prev = sub.vertices[owner_poly, (idx_in_poly - 1) % cnt]
        nxt = sub.vertices[owner_poly, (idx_in_poly + 1) % cnt]
        ok = off_axis(vert) <= corridor_m
        if area is not None:
            ok &= (vert[:, 0] >= area[0]) & (vert[:, 0] <= area[1]) & (vert[:, 1] >= area[2]) & (vert[:, 1] <= area[3])
        if np.any(ok):
            ok[ok] &= ~blockers.inside(vert[ok], allowed)
        vert, prev, nxt = vert[ok], prev[ok], nxt[ok]
        nodes = np.vstack([start[None], vert])
        n = len(nodes)
        tree = cKDTree(nodes)
        pairs = tree.query_pairs(edge_m, output_type="ndarray")
        ii, jj = pairs[:, 0], pairs[:, 1]
        good = np.ones(len(ii), dtype=bool)
        vi = ii > 0
        good[vi] &= _tangent(nodes[ii[vi]], prev[ii[vi] - 1], nxt[ii[vi] - 1], nodes[jj[vi]])
        vj = jj > 0
        good[vj] &= _tangent(nodes[jj[vj]], prev[jj[vj] - 1], nxt[jj[vj] - 1], nodes[ii[vj]])
        ii, jj = ii[good], jj[good]
        vis = ~blockers.blocked(nodes[ii], nodes[jj], allowed)
        ii, jj = ii[vis], jj[vis]
        length = np.hypot(*(nodes[jj] - nodes[ii]).T)
        # Targets: radial projections of the nodes within edge_m of the disc, circle crossings.
        offset = nodes - centre
        dist = np.hypot(*offset.T)
        inside_disc = dist <= radius
        close = ~inside_disc & (dist <= radius + edge_m)
        src = [np.nonzero(close)[0]]
        dst = [(centre + offset * (radius / np.maximum(dist, 1e-12))[:, None])[close]]
        near_disc = np.hypot(*(sub.vertices.mean(axis=1) - centre).T) < radius + np.hypot(
            sub.bbox[:, 2] - sub.bbox[:, 0], sub.bbox[:, 3] - sub.bbox[:, 1])
        crossings = []
        if np.any(near_disc):
            ring_a = sub.vertices[near_disc]
            ring_b = np.roll(ring_a, -1, axis=1)
            ring_b[np.arange(len(ring_a)), sub.count[near_disc] - 1] = ring_a[:, 0]
            crossings.append(_circle_hits(ring_a.reshape(-1, 2), ring_b.reshape(-1, 2), centre, radius))
        if area is not None:
            x0, x1, y0, y1 = area
            box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
            crossings.append(_circle_hits(box[:-1], box[1:], centre, radius))
        cross = np.concatenate(crossings) if crossings else np.zeros((0, 2))
        if len(cross):
            cross = centre + (cross - centre) * (1 - 1e-9)
            near_nodes = np.nonzero(dist <= radius + edge_m)[0]
            src.append(np.repeat(near_nodes, len(cross)))
            dst.append(np.tile(cross, (len(near_nodes), 1)))
        src, dst = np.concatenate(src), np.concatenate(dst)
        keep = np.hypot(*(dst - nodes[src]).T) <= 2 * edge_m + 2 * radius
        if area is not None:
            keep &= (dst[:, 0] >= area[0]) & (dst[:, 0] <= area[1]) & (dst[:, 1] >= area[2]) & (dst[:, 1] <= area[3])
        src, dst = src[keep], dst[keep]
        if len(dst):
            free = ~blockers.inside(dst, allowed)
            vsrc = src > 0
            tan_ok = np.ones(len(src), dtype=bool)
            tan_ok[vsrc] = _tangent(nodes[src[vsrc]], prev[src[vsrc] - 1], nxt[src[vsrc] - 1], dst[vsrc])
            src, dst = src[free & tan_ok], dst[free & tan_ok]
            vis = ~blockers.blocked(nodes[src], dst, allowed)
            src, dst = src[vis], dst[vis]
        total = n + len(dst)
        rows = np.concatenate([ii, jj, src])
        cols = np.concatenate([jj, ii, n + np.arange(len(dst))])
        w = np.concatenate([length, length, np.hypot(*(dst - nodes[src]).T)])
        graph = csr_matrix((np.maximum(w, 1e-12), (rows, cols)), shape=(total, total))
        dist_s, pred = dijkstra(graph, directed=True, indices=0, return_predecessors=True)
        goal_cost = np.concatenate([np.where(inside_disc, dist_s[:n], np.inf), dist_s[n:]])
        goal = int(np.argmin(goal_cost))
        if np.isfinite(goal_cost[goal]):
            points = np.vstack([nodes, dst])
            chain = [goal]
            while chain[-1] != 0:
                chain.append(int(pred[chain[-1]]))
            return Route(float(goal_cost[goal]), points[chain[::-1]], len(sub_ids), rounds)
        corridor_m *= 2
        edge_m *= 1.5
    return Route(math.inf, None, 0, rounds)
