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
_SHRINK_M = 1e-7
_PAIR_CHUNK = 200_000  # candidate edges of the local graph tested at once
#: Neighbours a node of the local graph may have within its edge length, on average: among
#: small buildings on a close grid a 150 m leg reaches ~600 corners, and the local graph's
#: cost (pairs, tangency and exact tests, their memory) is nodes times neighbours; the
#: edges are shortened there instead (the chain is pulled straight afterwards). The
#: benchmark's districts have 90-140 (60 m pitch): unchanged.
LOCAL_MAX_NEIGHBOURS = 160  # pieces of a split segment: rounding puts them a hair off a side they run along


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


def _intervals(a: np.ndarray, b: np.ndarray, verts: np.ndarray, count: np.ndarray,
               shrink_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Open parameter interval ``(t0, t1)`` where ``a + t (b - a)`` is inside each convex polygon.

    a, b: (m, 2); verts: (m, V, 2) padded CCW; count: (m,). Returns two (m,) arrays.
    ``shrink_m``: the polygons shrunk by that much (a segment along a side, rounded a
    hair inside, does not count as entering).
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
    if shrink_m:
        num = num - shrink_m * np.hypot(e[..., 0], e[..., 1])
    den = _cross(e[..., 0], e[..., 1], d[:, None, 0], d[:, None, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -num / den
    lo = np.where(den > 0, root, -np.inf)
    hi = np.where(den < 0, root, np.inf)
    never = (den == 0) & (num <= 0)
    lo = np.where(never | ~real, np.where(real, np.inf, -np.inf), lo)
    hi = np.where(never | ~real, np.where(real, -np.inf, np.inf), hi)
    return lo.max(axis=1), hi.min(axis=1)


def _pairs_hit(a, b, polys: Polygons, pi: np.ndarray, tol: float = 1e-9, shrink_m: float = 0.0) -> np.ndarray:
    """Whether segment a->b (m, 2) enters the interior of polygon ``pi`` (m,) of ``polys``, ``(m,)``.

    Pairs are tested in chunks and in groups of polygons with about the same real
    vertex count (the padding beyond a group's largest count cut off): a map of
    32-sided towers and 4-sided blocks does not test every block as a 32-gon, and the
    polygons' vertices are gathered a chunk at a time.
    """
    out = np.zeros(len(a), dtype=bool)
    width = polys.vertices.shape[1]
    bounds = [w for w in (4, 8, 16) if w < width] + [width]
    count = polys.count[pi]
    group = np.searchsorted(np.array(bounds), count)
    for g, w in enumerate(bounds):
        idx = np.nonzero(group == g)[0] if len(bounds) > 1 else np.arange(len(a))
        for s in range(0, len(idx), _CHUNK):
            sl = idx[s : s + _CHUNK]
            t0, t1 = _intervals(a[sl], b[sl], polys.vertices[pi[sl], :w], count[sl], shrink_m)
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

    def hits(self, a: np.ndarray, b: np.ndarray, active: np.ndarray | None = None,
             shrink_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(segment index, polygon index) pairs where segment a->b (m, 2) enters a polygon
        (deeper than ``shrink_m``)."""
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
            hit = _pairs_hit(a[si], b[si], self.polys, pi, shrink_m=shrink_m)
            seg_out.append(si[hit])
            poly_out.append(pi[hit])
        return np.concatenate(seg_out), np.concatenate(poly_out)

    def blocked(self, a: np.ndarray, b: np.ndarray, active: np.ndarray | None = None,
                shrink_m: float = 0.0) -> np.ndarray:
        si, _ = self.hits(a, b, active, shrink_m)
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
        width = self.polys.vertices.shape[1]
        bounds = [w for w in (4, 8, 16) if w < width] + [width]
        group = np.searchsorted(np.array(bounds), self.polys.count[pi])
        for g, w in enumerate(bounds):  # by vertex count and in chunks, as in _pairs_hit
            idx = np.nonzero(group == g)[0]
            for s in range(0, len(idx), _CHUNK):
                sl = idx[s : s + _CHUNK]
                verts, count = self.polys.vertices[pi[sl], :w], self.polys.count[pi[sl]]
                e = np.roll(verts, -1, axis=1) - verts
                last = count - 1
                e[np.arange(len(e)), last] = verts[:, 0] - verts[np.arange(len(e)), last]
                rel = points[si[sl]][:, None, :] - verts
                depth = _cross(e[..., 0], e[..., 1], rel[..., 0], rel[..., 1]) / np.maximum(
                    np.hypot(e[..., 0], e[..., 1]), 1e-300)
                real = np.arange(w)[None, :] < count[:, None]
                depth = np.where(real, depth, np.inf).min(axis=1)
                out[si[sl][depth > tol_m]] = True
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


def _in_area(area, p: np.ndarray) -> np.ndarray:
    """Whether points ``(m, 2)`` lie in ``area`` (xmin, xmax, ymin, ymax; None: everywhere), ``(m,)``."""
    if area is None:
        return np.ones(len(p), bool)
    return (p[:, 0] >= area[0]) & (p[:, 0] <= area[1]) & (p[:, 1] >= area[2]) & (p[:, 1] <= area[3])


def _corners(sub: Polygons) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every real corner of the polygons, with the corners before and after it: three ``(k, 2)``."""
    k = sub.vertices.shape[1]
    real = np.arange(k)[None, :] < sub.count[:, None]
    op, iv = np.nonzero(real)
    cnt = sub.count[op]
    return sub.vertices[op, iv], sub.vertices[op, (iv - 1) % cnt], sub.vertices[op, (iv + 1) % cnt]


def _disc_crossings(sub: Polygons, centre: np.ndarray, radius: float, area) -> np.ndarray:
    """Where the circle crosses the sides of the polygons near it and the area's edge, ``(k, 2)``,
    pulled a hair inside the disc."""
    crossings = [np.zeros((0, 2))]
    if area is not None:
        x0, x1, y0, y1 = area
        box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        crossings.append(_circle_hits(box[:-1], box[1:], centre, radius))
    if len(sub):
        mid = 0.5 * (sub.bbox[:, :2] + sub.bbox[:, 2:])
        size = np.hypot(sub.bbox[:, 2] - sub.bbox[:, 0], sub.bbox[:, 3] - sub.bbox[:, 1])
        near = np.hypot(*(mid - centre).T) < radius + size
        if np.any(near):
            ring_a = sub.vertices[near]
            ring_b = np.roll(ring_a, -1, axis=1)
            ring_b[np.arange(len(ring_a)), sub.count[near] - 1] = ring_a[:, 0]
            crossings.append(_circle_hits(ring_a.reshape(-1, 2), ring_b.reshape(-1, 2), centre, radius))
    cross = np.concatenate(crossings)
    return centre + (cross - centre) * (1 - 1e-9)


def _tangent_pairs(xy, prv, nxt, ii, jj) -> np.ndarray:
    """Whether the edges ``ii - jj`` (node 0, the start, has no corner) are tangent at both ends."""
    good = np.ones(len(ii), dtype=bool)
    for u, v in ((ii, jj), (jj, ii)):
        corner = u > 0
        good[corner] &= _tangent(xy[u[corner]], prv[u[corner]], nxt[u[corner]], xy[v[corner]])
    return good


def _solve(points: np.ndarray, rows, cols, w, goal_cost_of) -> tuple[float, np.ndarray | None, np.ndarray]:
    """Dijkstra from node 0 over the edges ``rows -> cols`` (weights ``w``) among ``points (t, 2)``;
    ``goal_cost_of(dist)`` gives each node's cost as an end. Returns (length, path (k, 2) or
    None, the start distances (t,))."""
    total = len(points)
    graph = csr_matrix((np.maximum(w, 1e-12), (rows, cols)), shape=(total, total))
    dist_s, pred = dijkstra(graph, directed=True, indices=0, return_predecessors=True)
    goal_cost = goal_cost_of(dist_s)
    goal = int(np.argmin(goal_cost))
    if not np.isfinite(goal_cost[goal]):
        return math.inf, None, dist_s
    chain = [goal]
    while chain[-1] != 0:
        chain.append(int(pred[chain[-1]]))
    return float(goal_cost[goal]), points[chain[::-1]], dist_s


def shortest_route(blockers: "Blockers", start_xy: np.ndarray, b_xy: np.ndarray, radius_m: float,
                   area: tuple[float, float, float, float] | None, *, max_rounds: int = 200, **options) -> Route:
    """Shortest route from ``start_xy`` into the disc (``b_xy``, ``radius_m``) avoiding polygons.

    blockers: the polygons with their index; ``allowed`` (n,) bool selects the ones to
    avoid (default all). Lazy: the visibility graph grows only by the polygons that
    some intermediate shortest path enters, starting from ``initial_active``.
    ``area``: (xmin, xmax, ymin, ymax) or None. Options (keywords) ``allowed``,
    ``initial_active``, ``max_nodes``, ``deadline`` as for :func:`bounded_route` (this
    is it without an incumbent): with ``max_nodes``, gives up (a route with
    ``complete=False`` and no path) once the graph would hold more corners (it costs
    their square), also once ``deadline`` (``time.perf_counter()``) has passed.
    """
    return bounded_route(blockers, start_xy, b_xy, radius_m, area, max_rounds=max_rounds, give_up=True, **options)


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


def local_route(blockers: "Blockers", start_xy: np.ndarray, b_xy: np.ndarray, radius_m: float,
                area: tuple[float, float, float, float] | None, *, allowed: np.ndarray | None = None,
                edge_m: float = 150.0, corridor_m: float = 300.0, axis_xy: np.ndarray | None = None,
                max_neighbours: float = LOCAL_MAX_NEIGHBOURS, deadline: float = math.inf) -> Route:
    """A short route on the *local* visibility graph: edges no longer than ``edge_m``.

    For dense maps, where the lazy full graph grows with the square of the obstacles
    near the route. Nodes are the corners of the ``allowed`` polygons within
    ``corridor_m`` of ``axis_xy`` (a polyline ``(k, 2)``, default the straight line from
    the start to B: corridor culling); the
    start and the disc targets join nodes within ``edge_m`` too. Every edge is tested
    exactly, so the route is feasible; it is near-optimal, not exact (a long free leg
    becomes a chain of shorter ones; the caller pulls it straight). Where the corners are
    so dense that a node would have more than ``max_neighbours`` within
    ``edge_m``, the legs between corners are shortened to keep that many (the graph's
    cost stays linear in its nodes). The corridor and the edge length double until a
    route is found. Past ``deadline`` (``time.perf_counter()``, checked between rounds and
    chunks of edges) it gives up: no path, ``complete=False``.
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
        if time.perf_counter() > deadline:
            return Route(math.inf, None, 0, rounds, complete=False)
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
        vert, prev, nxt = _corners(sub)
        ok = (off_axis(vert) <= corridor_m) & _in_area(area, vert)
        if np.any(ok):
            ok[ok] &= ~blockers.inside(vert[ok], allowed)
        nodes = np.vstack([start[None], vert[ok]])
        prev, nxt = np.vstack([start[None], prev[ok]]), np.vstack([start[None], nxt[ok]])
        n = len(nodes)
        node_tree = cKDTree(nodes)
        pairs = node_tree.query_pairs(_capped_edge_m(node_tree, edge_m, max_neighbours), output_type="ndarray")
        edges = []
        for s in range(0, len(pairs), _PAIR_CHUNK):  # bounds the temporaries' memory
            if time.perf_counter() > deadline:
                return Route(math.inf, None, 0, rounds, complete=False)
            ii, jj = pairs[s : s + _PAIR_CHUNK, 0], pairs[s : s + _PAIR_CHUNK, 1]
            good = _tangent_pairs(nodes, prev, nxt, ii, jj)
            ii, jj = ii[good], jj[good]
            vis = ~blockers.blocked(nodes[ii], nodes[jj], allowed)
            edges.append((ii[vis], jj[vis]))
        ii = np.concatenate([e[0] for e in edges]) if edges else np.zeros(0, np.int64)
        jj = np.concatenate([e[1] for e in edges]) if edges else np.zeros(0, np.int64)
        length = np.hypot(*(nodes[jj] - nodes[ii]).T)
        # Targets: radial projections of the nodes within edge_m of the disc, circle crossings.
        offset = nodes - centre
        dist = np.hypot(*offset.T)
        inside_disc = dist <= radius
        close = ~inside_disc & (dist <= radius + edge_m)
        src = [np.nonzero(close)[0]]
        dst = [(centre + offset * (radius / np.maximum(dist, 1e-12))[:, None])[close]]
        cross = _disc_crossings(sub, centre, radius, area)
        if len(cross):
            # Crossings within edge_m of a node (a wide disc among many buildings has
            # thousands of each: not every pair).
            near = node_tree.query_ball_tree(cKDTree(cross), edge_m)
            src.append(np.repeat(np.arange(n), [len(c) for c in near]))
            dst.append(cross[np.concatenate([np.asarray(c, dtype=np.int64) for c in near])])
        src, dst = np.concatenate(src), np.concatenate(dst)
        keep = _in_area(area, dst)
        src, dst = src[keep], dst[keep]
        if len(dst):
            keep = ~blockers.inside(dst, allowed) & _tangent_pairs(
                np.vstack([nodes, dst]), np.vstack([prev, dst]), np.vstack([nxt, dst]), src, n + np.arange(len(dst)))
            src, dst = src[keep], dst[keep]
            vis = ~blockers.blocked(nodes[src], dst, allowed)
            src, dst = src[vis], dst[vis]
        rows = np.concatenate([ii, jj, src])
        cols = np.concatenate([jj, ii, n + np.arange(len(dst))])
        w = np.concatenate([length, length, np.hypot(*(dst - nodes[src]).T)])
        found, path, _ = _solve(np.vstack([nodes, dst]), rows, cols, w,
                                lambda d: np.concatenate([np.where(inside_disc, d[:n], np.inf), d[n:]]))
        if path is not None:
            return Route(found, path, len(sub_ids), rounds)
        corridor_m *= 2
        edge_m *= 1.5
    return Route(math.inf, None, 0, rounds)


def _capped_edge_m(tree, edge_m: float, max_neighbours: float = LOCAL_MAX_NEIGHBOURS) -> float:
    """``edge_m``, shortened until the nodes of ``tree`` (a cKDTree) have at most
    ``max_neighbours`` others within it on average (sampled at up to 256 nodes), so the
    local graph's pairs stay within nodes x that, whatever the map's density."""
    n = tree.n
    if n < 2:
        return edge_m
    sample = tree.data[:: max(1, n // 256)]
    for _ in range(6):
        mean = float(np.mean(tree.query_ball_point(sample, edge_m, return_length=True))) - 1.0
        if mean <= max_neighbours:
            break
        # Uniform in the plane, neighbours grow with the square of the radius (in a narrow
        # corridor more slowly, hence the loop).
        edge_m *= max(math.sqrt(max_neighbours / mean), 0.25)
    return edge_m


# -- an incremental lazy graph, pruned by an upper bound: lower bounds on large maps --


def _blocked_by(polys: Polygons, ids: np.ndarray, a: np.ndarray, b: np.ndarray, pieces_m=(100.0, 400.0, 1600.0)) -> np.ndarray:
    """Whether segments a->b ``(m, 2)`` enter polygons ``ids`` of ``polys``, ``(m,)``.

    Long segments are tested a piece at a time (the first ``pieces_m[0]`` metres, then
    up to ``pieces_m[1]``, ...): most long candidate edges among buildings are blocked
    near their start, so the rest is never visited.
    """
    out = np.zeros(len(a), dtype=bool)
    if len(ids) == 0 or len(a) == 0:
        return out
    if len(ids) * len(a) <= 100_000:
        # Few pairs: every segment against every box, no index, in one piece.
        box = polys.bbox[ids]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        si, pi = np.nonzero((lo[:, None, 0] <= box[None, :, 2]) & (hi[:, None, 0] >= box[None, :, 0])
                            & (lo[:, None, 1] <= box[None, :, 3]) & (hi[:, None, 1] >= box[None, :, 1]))
        hit = _pairs_hit(a[si], b[si], polys, ids[pi], shrink_m=_SHRINK_M)
        out[si[hit]] = True
        return out
    sub = Blockers(polys.subset(ids))
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    alive = np.arange(len(a))
    lo_m = 0.0
    for hi_m in (*pieces_m, math.inf):
        sel = alive[length[alive] > lo_m] if lo_m > 0 else alive
        if len(sel) == 0:
            break
        scale = np.maximum(length[sel], 1e-300)
        t0 = np.minimum(lo_m / scale, 1.0)
        t1 = np.minimum(hi_m / scale, 1.0) if math.isfinite(hi_m) else np.ones(len(sel))
        hit = sub.blocked(a[sel] + t0[:, None] * d[sel], a[sel] + t1[:, None] * d[sel], shrink_m=_SHRINK_M)
        out[sel[hit]] = True
        alive = sel[~hit & (length[sel] > hi_m)]
        lo_m = hi_m
    return out


class _Shadows:
    """Per graph node, the directions a nearby polygon blocks for every leg longer than a reach.

    A convex polygon P seen from a point u outside it covers an open angle; a leg from u
    in a direction strictly inside that angle enters P's interior, and when the leg is
    at least as long as u's distance to P's farthest vertex it crosses P, so it is
    blocked. ``mask[t, u, k]``: angular bin ``k`` (``bins`` per turn) lies wholly inside
    the angle of some polygon within ``reach_m[t]`` of node ``u``, so every leg from
    ``u`` that long in that direction is blocked. Only ever says "blocked" where the
    exact test would (up to its 1e-7 m tolerance): a filter in front of it, the
    same graph, far fewer exact segment tests (in a dense district most long candidate
    legs between corners are shadowed by a building near one end). The directions not
    tangent at a corner (:meth:`mark_corners`) are dark at every reach too, and
    :meth:`pairs_in_view` never forms the pairs with a far cell of nodes that is wholly
    dark: the graph's cost no longer grows with the square of its corners.
    """

    def __init__(self, reach_m: tuple[float, ...] = (0.0, 60.0, 200.0, 600.0), bins: int = 720,
                 stride: int = 2) -> None:
        self.reach_m = np.asarray(reach_m, dtype=float)
        self.bins = bins
        self.stride = stride
        if bins % 8:
            raise ValueError(f"bins={bins} must be a multiple of 8 (packed bits)")
        self.mask = np.zeros((len(reach_m), 0, bins // 8), dtype=np.uint8)  # bits, bin k at byte k // 8
        self.n = 0

    def grow(self, n: int) -> None:
        """Room for ``n`` nodes (new rows are unshadowed)."""
        if n > self.mask.shape[1]:
            more = np.zeros((len(self.reach_m), max(n, 2 * self.mask.shape[1]), self.bins // 8), dtype=np.uint8)
            more[:, : self.mask.shape[1]] = self.mask
            self.mask = more
        self.n = max(self.n, n)

    def mark(self, node_xy: np.ndarray, nodes: np.ndarray, polys: Polygons, ids: np.ndarray) -> None:
        """OR in the shadows of polygons ``ids`` on ``nodes`` (indices into ``node_xy (N, 2)``)."""
        from scipy.spatial import cKDTree

        if len(nodes) == 0 or len(ids) == 0:
            return
        reach = float(self.reach_m.max())
        centre = 0.5 * (polys.bbox[ids, :2] + polys.bbox[ids, 2:])
        size = 0.5 * np.hypot(polys.bbox[ids, 2] - polys.bbox[ids, 0], polys.bbox[ids, 3] - polys.bbox[ids, 1])
        # (node, polygon) pairs within reach: the tree on the fewer of the two.
        if len(ids) <= len(nodes):
            near = cKDTree(node_xy[nodes]).query_ball_point(centre, reach + size)
            counts = np.fromiter((len(h) for h in near), dtype=np.int64, count=len(near))
            if counts.sum() == 0:
                return
            poly_at = np.repeat(np.arange(len(ids)), counts)
            node_at = np.concatenate([np.asarray(h, dtype=np.int64) for h in near])
        else:
            near = cKDTree(centre).query_ball_point(node_xy[nodes], reach + float(size.max()))
            counts = np.fromiter((len(h) for h in near), dtype=np.int64, count=len(near))
            if counts.sum() == 0:
                return
            node_at = np.repeat(np.arange(len(nodes)), counts)
            poly_at = np.concatenate([np.asarray(h, dtype=np.int64) for h in near])
        order = np.argsort(node_at, kind="stable")
        node_at, poly_at = node_at[order], ids[poly_at[order]]
        touched, row_of = np.unique(node_at, return_inverse=True)
        width = 2.0 * np.pi / self.bins
        span = 2 * self.bins + 1  # angles in (-2 pi, 2 pi): bins -bins .. bins
        step = 2000  # touched nodes at a time (the bin counts are (step, 2 bins + 1))
        bounds = np.searchsorted(row_of, np.arange(0, len(touched) + step, step))
        for c in range(len(bounds) - 1):
            sl = slice(bounds[c], bounds[c + 1])
            if bounds[c] == bounds[c + 1]:
                continue
            row0 = c * step
            chunk = nodes[touched[row0 : row0 + step]]
            row, poly = row_of[sl] - row0, poly_at[sl]
            u = node_xy[chunk][row]
            # Every other vertex: the polygon they span lies inside P, so its shadow is P's
            # or less (any subset of the vertices would do), for half the work.
            rel = polys.vertices[poly, :: self.stride] - u[:, None, :]  # (k, V', 2); padding repeats a real vertex
            dist = np.hypot(rel[..., 0], rel[..., 1])
            far = dist.max(axis=1)
            keep = far <= reach
            row, poly, u, rel, dist, far = row[keep], poly[keep], u[keep], rel[keep], dist[keep], far[keep]
            mid = 0.5 * (polys.bbox[poly, :2] + polys.bbox[poly, 2:]) - u
            ref = np.arctan2(mid[:, 1], mid[:, 0])
            d = (np.arctan2(rel[..., 1], rel[..., 0]) - ref[:, None] + np.pi) % (2 * np.pi) - np.pi
            d = np.where(dist > 1e-9, d, 0.0)  # u a vertex of P: its own corner says nothing
            lo = d.min(axis=1) + 1e-7
            hi = d.max(axis=1) - 1e-7
            # u outside P sees it under less than a half turn (on or in it: skip, no claim).
            ok = (hi > lo) & (hi - lo < np.pi - 1e-6)
            b0 = np.ceil((ref + lo) / width).astype(np.int64)  # first bin wholly inside
            b1 = np.floor((ref + hi) / width).astype(np.int64)  # one past the last
            ok &= b1 > b0
            for t, r_t in enumerate(self.reach_m):
                sel = ok & (far <= r_t)
                if not np.any(sel):
                    continue
                key = row[sel] * span + self.bins
                diff = (np.bincount(key + b0[sel], minlength=len(chunk) * span)
                        - np.bincount(key + b1[sel], minlength=len(chunk) * span))
                cover = np.cumsum(diff.reshape(len(chunk), span), axis=1)[:, : 2 * self.bins] > 0
                self.mask[t, chunk] |= np.packbits(cover[:, : self.bins] | cover[:, self.bins :], axis=1)

    def mark_corners(self, xy: np.ndarray, prv: np.ndarray, nxt: np.ndarray, nodes: np.ndarray) -> None:
        """OR in, at every reach, the directions that are not tangent at corner nodes ``nodes``.

        At a CCW corner u the polygon fills the wedge from u->next to u->prev; a line
        through u is tangent unless it runs strictly inside that wedge or its opposite,
        and legs not tangent at a corner lie on no shortest path (they are dropped).
        """
        nodes = nodes[nodes > 0]  # node 0, the start, is no corner
        if len(nodes) == 0:
            return
        width = 2.0 * np.pi / self.bins
        a_next = np.arctan2(*(nxt[nodes] - xy[nodes])[:, ::-1].T)
        a_prev = np.arctan2(*(prv[nodes] - xy[nodes])[:, ::-1].T)
        alpha = (a_prev - a_next) % (2 * np.pi)
        ok = (alpha > 2e-6) & (alpha < np.pi - 1e-6)
        nodes, a_next, alpha = nodes[ok], a_next[ok], alpha[ok]
        span = 3 * self.bins + 1  # angles in (-pi, 3 pi): bins -bins/2 .. 3 bins/2
        off = self.bins // 2 + 1
        diff = np.zeros(len(nodes) * span, dtype=np.int64)
        row = np.arange(len(nodes)) * span + off
        for turn in (0.0, np.pi):
            b0 = np.ceil((a_next + turn + 1e-6) / width).astype(np.int64)
            b1 = np.floor((a_next + turn + alpha - 1e-6) / width).astype(np.int64)
            good = b1 > b0
            diff += np.bincount(row[good] + b0[good], minlength=len(diff))
            diff -= np.bincount(row[good] + b1[good], minlength=len(diff))
        cover = np.cumsum(diff.reshape(len(nodes), span), axis=1)[:, : 3 * self.bins] > 0
        folded = np.zeros((len(nodes), self.bins), dtype=bool)
        for k in range(3):
            folded |= np.roll(cover[:, k * self.bins : (k + 1) * self.bins], -off, axis=1)
        self.mask[:, nodes] |= np.packbits(folded, axis=1)[None]

    @staticmethod
    def cells(xy: np.ndarray, live: np.ndarray, cell_m: float = 150.0) -> tuple:
        """The live nodes in square cells of ``cell_m``: (cell_m, sorted live nodes, first
        index and count per cell, lower-left corners ``(c, 2)``)."""
        origin = xy[live].min(axis=0)
        cell = np.floor((xy[live] - origin) / cell_m).astype(np.int64)
        key = cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1]
        order = np.argsort(key, kind="stable")
        _, first, per_cell = np.unique(key[order], return_index=True, return_counts=True)
        return cell_m, live[order], first, per_cell, origin + cell[order][first] * cell_m

    def pairs_in_view(self, xy: np.ndarray, new: np.ndarray, cells: tuple) -> tuple[np.ndarray, np.ndarray]:
        """Candidate legs ``(u, v)``, ``u`` in ``new``, ``v`` a live node of ``cells`` with
        ``v < u``, not surely dark at ``u``: two ``(m,)`` arrays.

        A far cell whose whole angular range seen from ``u`` is dark (shadowed or not
        tangent at ``u`` at the cell's distance) contributes no pair, so most of the
        square of the corners is never formed. Every pair dropped here would have been
        dropped by :meth:`blocked`.
        """
        cell_m, live_sorted, first, per_cell, lo_xy = cells
        if len(new) == 0 or len(live_sorted) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        width = 2.0 * np.pi / self.bins
        u = new
        p = xy[u]
        # Each cell lies in the disc of its half diagonal about its centre: seen from u
        # (outside it) under the centre's direction +- asin(half diagonal / distance),
        # every point of it at least (distance - half diagonal) away.
        half = cell_m / math.sqrt(2.0)
        rel = (lo_xy + 0.5 * cell_m)[None] - p[:, None]  # (k, c, 2)
        centre_m = np.hypot(rel[..., 0], rel[..., 1])
        dist = centre_m - half
        far = dist >= cell_m  # a range under a half turn
        ref = np.arctan2(rel[..., 1], rel[..., 0])
        spread = np.arcsin(np.minimum(half / np.maximum(centre_m, 1e-300), 1.0)) + 1e-9
        b_lo = np.floor((ref - spread) / width).astype(np.int64) % self.bins
        b_hi = np.floor((ref + spread) / width).astype(np.int64) % self.bins
        view = np.ones(dist.shape, dtype=bool)
        tier = np.searchsorted(self.reach_m, dist, side="right") - 1  # the longest reach within dist
        for t in range(len(self.reach_m)):
            ku, kc = np.nonzero(far & (tier == t))
            if len(ku) == 0:
                continue
            lit = np.concatenate([np.zeros((len(u), 1), np.int32),
                                  np.cumsum(np.unpackbits(self.mask[t, u], axis=1) == 0, axis=1, dtype=np.int32)],
                                 axis=1)  # (k, bins + 1) lit bins before each
            lo, hi = b_lo[ku, kc], b_hi[ku, kc]
            count = np.where(lo <= hi, lit[ku, hi + 1] - lit[ku, lo], lit[ku, self.bins] - lit[ku, lo] + lit[ku, hi + 1])
            view[ku, kc] = count > 0
        ku, kc = np.nonzero(view)
        n_v = per_cell[kc]
        uu = np.repeat(u[ku], n_v)
        offset = np.arange(len(uu)) - np.repeat(np.cumsum(n_v) - n_v, n_v)
        vv = live_sorted[np.repeat(first[kc], n_v) + offset]
        keep = vv < uu
        return uu[keep], vv[keep]

    def dark(self, tier: int, node: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Whether bin ``k`` of ``node`` is dark at reach ``tier``, ``(m,)``."""
        return ((self.mask[tier, node, k >> 3] >> (7 - (k & 7))) & 1).astype(bool)

    def blocked(self, xy: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Whether the legs ``u - v`` (node indices) are surely blocked by a shadow at either end, ``(m,)``."""
        out = np.zeros(len(u), dtype=bool)
        if len(u) == 0:
            return out
        d = xy[v] - xy[u]
        length = np.hypot(d[:, 0], d[:, 1])
        width = 2.0 * np.pi / self.bins
        bin_u = np.floor(np.arctan2(d[:, 1], d[:, 0]) / width).astype(np.int64) % self.bins
        bin_v = np.floor(np.arctan2(-d[:, 1], -d[:, 0]) / width).astype(np.int64) % self.bins
        for t, r_t in enumerate(self.reach_m):
            sel = np.nonzero(length >= r_t)[0]
            if len(sel):
                out[sel] |= self.dark(t, u[sel], bin_u[sel]) | self.dark(t, v[sel], bin_v[sel])
        return out


def bounded_route(
    blockers: "Blockers",
    start_xy: np.ndarray,
    b_xy: np.ndarray,
    radius_m: float,
    area: tuple[float, float, float, float] | None,
    *,
    allowed: np.ndarray | None = None,
    upper_m: float = math.inf,
    initial_active: np.ndarray | None = None,
    deadline: float = math.inf,
    max_rounds: int = 400,
    max_nodes: int | None = None,
    give_up: bool = False,
    pair_chunk: int = 500_000,
) -> Route:
    """The lazy visibility graph, built incrementally and pruned by an incumbent.

    Each round adds the polygons the last shortest path ran into; the graph is kept
    between rounds (old edges are re-tested against the new polygons only, new corners
    are paired with every live corner). ``upper_m`` is the length of a path known to
    avoid these polygons (an incumbent): a corner ``u`` with ``g(u) + h(u) > upper_m``
    (``g`` the straight distance from the start, ``h`` the straight distance into the
    disc) and an edge ``u-v`` with ``g(u) + |uv| + h(v) > upper_m`` lie on no path
    shorter than the incumbent and are dropped: only the ellipse with foci start and
    disc and major axis ``upper_m`` is searched. Candidate legs in the shadow of a
    nearby active polygon (:class:`_Shadows`) skip the exact segment test: the same
    graph, several times faster on dense maps. (The graph's start distances are no
    bound for later rounds: the graph keeps only edges tangent at both ends, so a
    corner may be reached more cheaply once a new corner gives a tangent way in.)

    ``length_m`` of the result is the shortest path among the polygons in the graph
    after the last completed round (``upper_m`` when none is shorter): for inscribed
    polygons a proven lower bound on every path's length after any round (fewer
    obstacles never lengthen a shortest path). ``complete``: the path is free of every
    allowed polygon, so it is the shortest path. Without ``give_up`` it stops after
    the round that passes ``deadline`` (``time.perf_counter()``) or ``max_rounds`` with
    that bound; with ``give_up`` it returns no path instead, and also once the graph
    would hold more than ``max_nodes`` corners.
    """
    polys = blockers.polys
    start = np.asarray(start_xy, dtype=float)
    centre = np.asarray(b_xy, dtype=float)
    radius = float(radius_m) * (1 - 1e-9)  # rounding never puts the endpoint outside
    n_all = len(polys)
    allowed = np.ones(n_all, dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
    active = np.zeros(n_all, dtype=bool)
    if radius < 0 or (n_all and blockers.inside(start[None], allowed)[0]):
        return Route(math.inf, None, 0, 0)
    upper = float(upper_m) * (1 + 1e-9) + 1e-9

    def h_of(p):
        return np.maximum(np.hypot(*(p - centre).T) - radius, 0.0)

    def radial(p):
        return centre + (p - centre) * (radius / np.maximum(np.hypot(*(p - centre).T), 1e-12))[:, None]

    # Nodes: 0 is the start; the others corners (xy, previous and next corner of their polygon).
    xy, prv, nxt = start[None].copy(), start[None].copy(), start[None].copy()
    alive = np.ones(1, dtype=bool)
    g = np.zeros(1)  # a lower bound on each node's start distance: the straight line
    ei, ej = np.zeros(0, np.int64), np.zeros(0, np.int64)  # visible edges
    radial_ok = np.zeros(1, dtype=bool)  # free leg to the node's radial projection
    add = np.zeros(n_all, dtype=bool)
    if initial_active is not None:
        add |= np.asarray(initial_active, bool) & allowed
    if not np.any(add):
        _, first = blockers.hits(start[None], centre[None], allowed)
        add[first] = True
    best = Route(math.inf, None, 0, 0, active.copy(), complete=False)
    shadows = _Shadows()
    rounds = 0
    while rounds == 0 or np.any(add):
        out_of_time = rounds and time.perf_counter() > deadline
        too_big = max_nodes is not None and int(polys.count[active | add].sum()) > max_nodes
        if rounds >= max_rounds or out_of_time or too_big:
            return Route(math.inf, None, int(active.sum()), rounds, active, complete=False) if give_up else best
        rounds += 1
        new_ids = np.nonzero(add & ~active)[0]
        active |= add
        act_ids = np.nonzero(active)[0]
        new_mask = np.zeros(n_all, dtype=bool)
        new_mask[new_ids] = True
        # Old corners inside a new polygon die; old edges and radial legs through one too.
        live = np.nonzero(alive)[0][1:]
        if len(live):
            alive[live[blockers.inside(xy[live], new_mask)]] = False
        keep = alive[ei] & alive[ej]
        ei, ej = ei[keep], ej[keep]
        if len(ei):
            gone = _blocked_by(polys, new_ids, xy[ei], xy[ej])
            ei, ej = ei[~gone], ej[~gone]
        ridx = np.nonzero(radial_ok & alive)[0]
        radial_ok[:] = False
        if len(ridx):
            radial_ok[ridx[~_blocked_by(polys, new_ids, xy[ridx], radial(xy[ridx]))]] = True
        # New corners, inside the ellipse.
        v_xy, v_prv, v_nxt = _corners(polys.subset(new_ids))
        ok = _in_area(area, v_xy)
        if np.any(ok):
            ok[ok] &= ~blockers.inside(v_xy[ok], active)
        ok[ok] &= np.hypot(*(v_xy[ok] - start).T) + h_of(v_xy[ok]) <= upper
        first_new = len(xy)
        xy, prv, nxt = np.vstack([xy, v_xy[ok]]), np.vstack([prv, v_prv[ok]]), np.vstack([nxt, v_nxt[ok]])
        alive = np.concatenate([alive, np.ones(int(ok.sum()), bool)])
        radial_ok = np.concatenate([radial_ok, np.zeros(int(ok.sum()), bool)])
        g = np.concatenate([g, np.hypot(*(v_xy[ok] - start).T)])
        h = h_of(xy)
        new_nodes = np.arange(first_new, len(xy))
        if rounds == 1:
            new_nodes = np.concatenate([[0], new_nodes])
        shadows.grow(len(xy))
        shadows.mark(xy, np.nonzero(alive[:first_new])[0], polys, new_ids)
        shadows.mark(xy, new_nodes, polys, act_ids)
        # New pairs: each new node with every live node before it, tangent at both ends.
        live = np.nonzero(alive)[0]
        shadows.mark_corners(xy, prv, nxt, new_nodes)
        cells = shadows.cells(xy, live)
        pair_i, pair_j = [], []
        step = max(1, min(4 * pair_chunk // max(len(live), 1), 200_000 // len(cells[2])))
        for s in range(0, len(new_nodes), step):
            uu, vv = shadows.pairs_in_view(xy, new_nodes[s : s + step], cells)
            sel = ~shadows.blocked(xy, uu, vv)
            uu, vv = uu[sel], vv[sel]
            sel = np.minimum(g[uu] + h[vv], g[vv] + h[uu]) + np.hypot(*(xy[uu] - xy[vv]).T) <= upper
            uu, vv = uu[sel], vv[sel]
            sel = _tangent_pairs(xy, prv, nxt, uu, vv)
            pair_i.append(uu[sel])
            pair_j.append(vv[sel])
        pi_, pj_ = np.concatenate(pair_i), np.concatenate(pair_j)
        if len(pi_):
            vis = ~_blocked_by(polys, act_ids, xy[pi_], xy[pj_])
            ei, ej = np.concatenate([ei, pi_[vis]]), np.concatenate([ej, pj_[vis]])
        # Radial legs of the new nodes (tangent at the corner).
        cand = new_nodes[h[new_nodes] > 0]
        if len(cand):
            proj = radial(xy[cand])
            sel = _tangent_pairs(np.vstack([xy, proj]), np.vstack([prv, proj]), np.vstack([nxt, proj]),
                                 cand, len(xy) + np.arange(len(cand)))
            sel &= _in_area(area, proj)
            sel[sel] &= ~blockers.inside(proj[sel], active)
            cand, proj = cand[sel], proj[sel]
            radial_ok[cand[~_blocked_by(polys, act_ids, xy[cand], proj)]] = True
        # Crossings of the circle with the active polygons and the area edge: shared targets.
        cross = _disc_crossings(polys.subset(act_ids), centre, radius, area)
        cross = cross[_in_area(area, cross)]
        if len(cross):
            cross = cross[~blockers.inside(cross, active)]
        live = np.nonzero(alive)[0]
        cs = np.repeat(live, len(cross))
        cd = np.tile(np.arange(len(cross)), len(live))
        if len(cs):
            sel = g[cs] + np.hypot(*(xy[cs] - cross[cd]).T) <= upper
            cs, cd = cs[sel], cd[sel]
            sel = _tangent_pairs(np.vstack([xy, cross]), np.vstack([prv, cross]), np.vstack([nxt, cross]), cs, len(xy) + cd)
            cs, cd = cs[sel], cd[sel]
            vis = ~_blocked_by(polys, act_ids, xy[cs], cross[cd])
            cs, cd = cs[vis], cd[vis]
        # The graph: nodes, then one radial target per node, then the crossings.
        n = len(xy)
        keep = alive[ei] & alive[ej]
        ei, ej = ei[keep], ej[keep]
        rad = np.nonzero(radial_ok & alive)[0]
        edge_len = np.hypot(*(xy[ej] - xy[ei]).T)
        rows = np.concatenate([ei, ej, rad, cs])
        cols = np.concatenate([ej, ei, n + rad, 2 * n + cd])
        w = np.concatenate([edge_len, edge_len, h[rad], np.hypot(*(xy[cs] - cross[cd]).T)])
        points = np.vstack([xy, radial(xy), cross])
        length_m, path, dist_s = _solve(points, rows, cols, w, lambda d: np.concatenate(
            [np.where(alive & (h <= 0), d[:n], np.inf), d[n:]]))
        if path is None:
            # No path among these polygons (shorter than the incumbent, when there is one).
            return Route(float(upper_m), None, int(active.sum()), rounds, active, complete=not math.isfinite(upper))
        best = Route(min(length_m, float(upper_m)), path, int(active.sum()), rounds, active.copy(), complete=False)
        _, hit = blockers.hits(path[:-1], path[1:], allowed & ~active) if len(path) > 1 else (None, np.zeros(0, int))
        if len(hit) == 0:
            return Route(length_m, path, int(active.sum()), rounds, active.copy(), complete=True)
        add = np.zeros(n_all, dtype=bool)
        add[hit] = True
    return best
