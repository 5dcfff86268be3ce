"""The obstacle world: vertical cylinders and prisms standing on the ground, and the terrain.

An obstacle stands on its ``base_m`` (0: the flat ground at the origin's altitude; with
a DEM, the highest ground under it, relative to the origin) and rises ``height_m``
above it; its top is ``base_m + height_m``. With a :class:`~pso_mission.model.terrain.TerrainGrid`
the ground's cells block like boxes (docs/model.md §6a), except for the vertical
take-off column, which starts on the ground.

Blocking rule (docs/model.md §6): a point at altitude z is blocked by an obstacle when
``z < height + vertical clearance`` and its horizontal position lies strictly within
the footprint grown by the horizontal clearance (the Minkowski sum with a disc).
With zero clearance, an obstacle exactly as tall as the flight altitude does not block.

Every test is vectorised: points are ``(n, 3)`` arrays, segments are pairs of
``(n, 3)`` arrays. Prism footprints are split into convex pieces once, so segment
tests are exact (half-plane clipping, capsules and discs), never sampled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from ..errors import InputError
from .spatial import GridIndex
from .terrain import TerrainGrid

__all__ = [
    "Cylinder",
    "Prism",
    "Clearance",
    "World",
    "square",
    "rectangle",
]


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder: centre ``(x, y)`` in metres, radius and height in metres."""

    center_m: tuple[float, float]
    radius_m: float
    height_m: float
    name: str = ""
    base_m: float = 0.0

    def __post_init__(self) -> None:
        _check_finite("cylinder centre", self.center_m)
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise InputError(f"cylinder radius {self.radius_m!r} must be a positive number of metres")
        if not (math.isfinite(self.height_m) and self.height_m >= 0):
            raise InputError(f"cylinder height {self.height_m!r} must be a non-negative number of metres")
        if not math.isfinite(self.base_m):
            raise InputError(f"cylinder base {self.base_m!r} must be a finite number of metres")

    @property
    def top_m(self) -> float:
        """The top relative to the origin: base plus height."""
        return self.base_m + self.height_m


@dataclass(frozen=True)
class Prism:
    """A vertical prism: a simple polygon footprint ``((x, y), ...)`` extruded to a height."""

    vertices_m: tuple[tuple[float, float], ...]
    height_m: float
    name: str = ""
    base_m: float = 0.0

    @property
    def top_m(self) -> float:
        """The top relative to the origin: base plus height."""
        return self.base_m + self.height_m

    def __post_init__(self) -> None:
        if not math.isfinite(self.base_m):
            raise InputError(f"prism base {self.base_m!r} must be a finite number of metres")
        if len(self.vertices_m) < 3:
            raise InputError("a prism footprint needs at least 3 vertices")
        for vertex in self.vertices_m:
            _check_finite("prism vertex", vertex)
        if not (math.isfinite(self.height_m) and self.height_m >= 0):
            raise InputError(f"prism height {self.height_m!r} must be a non-negative number of metres")
        vertices = np.asarray(self.vertices_m, dtype=float)
        if _self_intersects(vertices):
            raise InputError("a prism footprint is self-intersecting: fix its vertex order")
        if abs(_signed_area(vertices)) <= 1e-9:
            raise InputError("a prism footprint has zero area: check its vertices")

    @classmethod
    def prechecked(cls, vertices_m: tuple[tuple[float, float], ...], height_m: float, name: str = "",
                   base_m: float = 0.0) -> "Prism":
        """A prism whose footprint the caller has already checked as ``__post_init__`` would.

        For bulk readers (:mod:`pso_mission.model.geojson` checks 10,000 footprints at once with
        shapely); the per-prism check costs about half a millisecond each.
        """
        prism = object.__new__(cls)
        object.__setattr__(prism, "vertices_m", vertices_m)
        object.__setattr__(prism, "height_m", float(height_m))
        object.__setattr__(prism, "name", name)
        object.__setattr__(prism, "base_m", float(base_m))
        return prism


def square(center_m: tuple[float, float], half_side_m: float, height_m: float, name: str = "") -> Prism:
    """The paper's "square" of radius R: an axis-aligned square of side 2R."""
    return rectangle(center_m, (2 * half_side_m, 2 * half_side_m), height_m, name)


def rectangle(center_m: tuple[float, float], size_m: tuple[float, float], height_m: float, name: str = "") -> Prism:
    """An axis-aligned rectangle of ``size_m = (width_east, depth_north)``."""
    cx, cy = center_m
    hx, hy = size_m[0] / 2.0, size_m[1] / 2.0
    if not (hx > 0 and hy > 0):
        raise InputError(f"rectangle size {size_m!r} must be positive")
    vertices = ((cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy))
    return Prism(vertices, height_m, name)


@dataclass(frozen=True)
class Clearance:
    """Safety margins: footprints grow by ``horizontal_m``, heights by ``vertical_m``."""

    horizontal_m: float = 0.0
    vertical_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("horizontal_m", "vertical_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"clearance {name}={value!r} must be a non-negative number of metres")


def _check_finite(what: str, values: Sequence[float]) -> None:
    if len(values) != 2 or not all(isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) for v in values):
        raise InputError(f"{what} {tuple(values)!r} must be two finite numbers (x, y in metres)")


def _self_intersects(vertices: np.ndarray) -> bool:
    """Whether any two non-adjacent edges of a closed polygon touch or cross."""
    v = vertices[:-1] if len(vertices) > 3 and np.array_equal(vertices[0], vertices[-1]) else vertices
    n = len(v)
    if len(np.unique(v, axis=0)) != n:
        return True
    a, b = v, np.roll(v, -1, axis=0)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))
    i, j = i[keep], j[keep]
    if len(i) == 0:
        return False
    p, r = a[i], b[i] - a[i]
    q, s = a[j], b[j] - a[j]
    def orient(o, d, pt):
        return _cross(d[:, 0], d[:, 1], pt[:, 0] - o[:, 0], pt[:, 1] - o[:, 1])
    d1, d2 = orient(p, r, q), orient(p, r, q + s)
    d3, d4 = orient(q, s, p), orient(q, s, p + r)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    def on_segment(o, d, pt, orientation):
        t = np.einsum("ij,ij->i", pt - o, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
        return (np.abs(orientation) <= 1e-12) & (t >= 0) & (t <= 1)
    touching = on_segment(p, r, q, d1) | on_segment(p, r, q + s, d2) | on_segment(q, s, p, d3) | on_segment(q, s, p + r, d4)
    return bool(np.any(proper | touching))


def _signed_area(vertices: np.ndarray) -> float:
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _is_convex_ccw(vertices: np.ndarray) -> bool:
    edges = np.roll(vertices, -1, axis=0) - vertices
    nxt = np.roll(edges, -1, axis=0)
    return bool(np.all(_cross(edges[:, 0], edges[:, 1], nxt[:, 0], nxt[:, 1]) >= -1e-12))


def _clean_ring(vertices: np.ndarray) -> np.ndarray:
    """A footprint's ring without its closing copy and repeated vertices, CCW, ``(n, 2)``."""
    verts = np.asarray(vertices, dtype=float).copy()
    if np.allclose(verts[0], verts[-1]):
        verts = verts[:-1]
    keep = np.any(np.abs(verts - np.roll(verts, 1, axis=0)) > 0, axis=1)
    verts = verts[keep]
    return verts[::-1] if _signed_area(verts) < 0 else verts


def _triangulated(rings: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray] | None]:
    """Each simple ring (from :func:`_clean_ring`) cut into CCW triangles at once by GEOS's
    constrained Delaunay triangulation: per ring (triangles (t, 3, 2), internal (t, 3), edge
    k of a triangle running from its corner k to k + 1), or None where the triangles do
    not use exactly the ring's corners and cover its area (the caller ear-clips those).
    """
    try:
        import shapely
        triangulate = shapely.constrained_delaunay_triangles  # shapely >= 2.1
    except (ImportError, AttributeError):
        return [None] * len(rings)
    if not rings:
        return []
    parts, owner = shapely.get_parts(triangulate(shapely.polygons([np.vstack([r, r[:1]]) for r in rings])),
                                     return_index=True)
    rings_of = shapely.get_exterior_ring(parts)
    if len(parts) == 0 or np.any(shapely.get_num_coordinates(rings_of) != 4):
        return [None] * len(rings)
    tri = shapely.get_coordinates(rings_of).reshape(-1, 4, 2)[:, :3]
    area2 = _cross(*(tri[:, 1] - tri[:, 0]).T, *(tri[:, 2] - tri[:, 0]).T)
    tri = np.where((area2 < 0)[:, None, None], tri[:, ::-1], tri)
    out: list[tuple[np.ndarray, np.ndarray] | None] = []
    order = np.argsort(owner, kind="stable")
    bounds = np.searchsorted(owner[order], np.arange(len(rings) + 1))
    for k, ring in enumerate(rings):
        sel = order[bounds[k] : bounds[k + 1]]
        sel = sel[np.abs(area2[sel]) > 1e-12]
        index = {(float(x), float(y)): i for i, (x, y) in enumerate(ring)}
        corner = [index.get((float(x), float(y)), -1) for x, y in tri[sel].reshape(-1, 2)]
        if not len(sel) or min(corner) < 0 or abs(0.5 * float(np.abs(area2[sel]).sum()) - _signed_area(ring)) > 1e-9 * max(
                1.0, _signed_area(ring)):
            out.append(None)
            continue
        idx = np.array(corner).reshape(-1, 3)
        step = (np.roll(idx, -1, axis=1) - idx) % len(ring)
        out.append((tri[sel], (step != 1) & (step != len(ring) - 1)))
    return out


def _convex_pieces(vertices: np.ndarray) -> list[np.ndarray]:
    """Split a simple polygon (any orientation) into convex CCW pieces (ear clipping).

    Edges of a piece that are not edges of the polygon are internal diagonals; see
    :func:`_internal_edges`.
    """
    verts = _clean_ring(vertices)
    if _is_convex_ccw(verts):
        return [verts]
    pieces: list[np.ndarray] = []
    idx = list(range(len(verts)))
    guard = 0
    while len(idx) > 3 and guard < 10 * len(verts) ** 2:
        guard += 1
        n = len(idx)
        for k in range(n):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % n]
            a, b, c = verts[i0], verts[i1], verts[i2]
            if _cross(*(b - a), *(c - b)) <= 1e-12:
                continue
            others = [verts[j] for j in idx if j not in (i0, i1, i2)]
            if any(_point_in_triangle(p, a, b, c) for p in others):
                continue
            pieces.append(np.array([a, b, c]))
            idx.pop(k)
            break
        else:
            raise InputError("a prism footprint is self-intersecting or degenerate: fix its vertex order")
    pieces.append(verts[idx])
    return pieces


def _internal_edges(piece: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(len(piece),) bool: whether edge k of a piece (piece[k] -> piece[k+1]) is a diagonal."""
    boundary = {
        (tuple(p), tuple(q)) for p, q in zip(polygon, np.roll(polygon, -1, axis=0))
    }
    boundary |= {(q, p) for p, q in boundary}
    return np.array(
        [(tuple(p), tuple(q)) not in boundary for p, q in zip(piece, np.roll(piece, -1, axis=0))], dtype=bool
    )


def _point_in_triangle(p, a, b, c) -> bool:
    d1 = _cross(*(b - a), *(p - a))
    d2 = _cross(*(c - b), *(p - b))
    d3 = _cross(*(a - c), *(p - c))
    return d1 >= -1e-12 and d2 >= -1e-12 and d3 >= -1e-12


@dataclass(frozen=True)
class _Pieces:
    """Convex pieces padded to a common vertex count.

    vertices: (P, V, 2) CCW, padded by repeating the last vertex (zero-length edges)
    internal: (P, V) whether edge k is an internal diagonal: points on it are inside
    top_m: (P,) blocking top (height + vertical clearance)
    owner: (P,) index of the obstacle the piece belongs to
    bbox: (P, 4) xmin, ymin, xmax, ymax grown by the horizontal clearance
    count: (P,) real vertex count
    """

    vertices: np.ndarray
    internal: np.ndarray
    top_m: np.ndarray
    owner: np.ndarray
    bbox: np.ndarray
    count: np.ndarray


@dataclass(frozen=True)
class World:
    """Obstacles plus the clearance they are flown with, and the planning area.

    ``area_m`` is ``((xmin, xmax), (ymin, ymax))`` in local metres, or None for unbounded.
    ``terrain``: the ground's cells (None: flat ground at the origin's altitude).
    """

    obstacles: tuple[Cylinder | Prism, ...] = ()
    clearance: Clearance = Clearance()
    area_m: tuple[tuple[float, float], tuple[float, float]] | None = None
    terrain: TerrainGrid | None = None
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    @staticmethod
    def of(obstacles: Iterable[Cylinder | Prism], clearance: Clearance | None = None, area_m=None,
           terrain: TerrainGrid | None = None) -> "World":
        return World(tuple(obstacles), clearance or Clearance(), area_m, terrain)

    def with_clearance(self, clearance: Clearance) -> "World":
        return World(self.obstacles, clearance, self.area_m, self.terrain, self._shared_cache())

    def _shared_cache(self) -> dict:
        """A cache for a copy: it shares (by reference) the compiled arrays that do not depend on
        the clearance or the terrain, whichever of the copies compiles them first."""
        return {"shared": self._cache.setdefault("shared", {})}

    def without_terrain(self) -> "World":
        """The same obstacles and clearance on flat ground (the buildings keep their bases)."""
        return World(self.obstacles, self.clearance, self.area_m, None, self._shared_cache())

    def ground_m(self, points_enu: np.ndarray) -> np.ndarray:
        """Ground under local points ``(n, 2|3)`` relative to the origin, ``(n,)`` (0 without terrain)."""
        pts = np.asarray(points_enu, dtype=float)
        n = len(pts.reshape(-1, pts.shape[-1]))
        return np.zeros(n) if self.terrain is None else self.terrain.ground_at(pts)

    # -- compiled arrays -------------------------------------------------------
    @property
    def _cylinders(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(centres (C, 2), grown radii (C,), tops (C,), owner (C,))."""
        if "cyl" not in self._cache:
            ids = [i for i, o in enumerate(self.obstacles) if isinstance(o, Cylinder)]
            centres = np.array([self.obstacles[i].center_m for i in ids], dtype=float).reshape(-1, 2)
            radii = np.array([self.obstacles[i].radius_m for i in ids], dtype=float) + self.clearance.horizontal_m
            tops = np.array([self.obstacles[i].top_m for i in ids], dtype=float) + self.clearance.vertical_m
            self._cache["cyl"] = (centres, radii, tops, np.array(ids, dtype=int))
        return self._cache["cyl"]

    @property
    def _raw_pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Clearance-independent convex pieces: vertices (P, V, 2), internal (P, V), top (P,),
        owner (P,), real vertex count (P,).

        Convex footprints (most buildings) are their own piece, handled in bulk per
        vertex count; only the others are split one by one. Shared by
        :meth:`with_clearance` copies.
        """
        shared = self._cache.setdefault("shared", {})
        if "raw_pieces" not in shared:
            # Another World over the very same obstacle tuple (the pipeline rebuilds the world
            # with the terrain and the area) compiled them already.
            for obstacles, raw in _RAW_PIECES_SEEN:
                if obstacles is self.obstacles:
                    shared["raw_pieces"] = raw
                    return raw
            groups: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
            by_count: dict[int, list[int]] = {}
            for i, o in enumerate(self.obstacles):
                if isinstance(o, Prism):
                    by_count.setdefault(len(o.vertices_m), []).append(i)
            for n_v, ids in by_count.items():
                verts = np.array([self.obstacles[i].vertices_m for i in ids], dtype=float).reshape(len(ids), n_v, 2)
                tops = np.array([self.obstacles[i].top_m for i in ids], dtype=float)
                area = 0.5 * np.sum(verts[..., 0] * np.roll(verts[..., 1], -1, axis=1)
                                    - np.roll(verts[..., 0], -1, axis=1) * verts[..., 1], axis=1)
                verts = np.where((area < 0)[:, None, None], verts[:, ::-1], verts)
                edges = np.roll(verts, -1, axis=1) - verts
                nxt = np.roll(edges, -1, axis=1)
                turn = _cross(edges[..., 0], edges[..., 1], nxt[..., 0], nxt[..., 1])
                distinct = np.all(np.any(np.abs(edges) > 0, axis=2), axis=1)
                convex = np.all(turn >= -1e-12, axis=1) & distinct & (n_v >= 3)
                ids_arr = np.array(ids, dtype=int)
                groups.append((verts[convex], np.zeros((int(convex.sum()), n_v), bool), tops[convex], ids_arr[convex]))
                concave = np.nonzero(~convex)[0]
                rings = [_clean_ring(np.asarray(self.obstacles[ids[k]].vertices_m, dtype=float)) for k in concave]
                for k, ring, cut in zip(concave, rings, _triangulated(rings)):
                    i = ids[k]
                    if cut is not None:  # triangles, all at once
                        groups.append((cut[0], cut[1], np.full(len(cut[0]), tops[k]), np.full(len(cut[0]), i)))
                        continue
                    polygon = np.asarray(self.obstacles[i].vertices_m, dtype=float)
                    for piece in _convex_pieces(polygon):
                        groups.append((piece[None], _internal_edges(piece, polygon)[None], tops[k : k + 1],
                                       np.array([i])))
            width = max((g[0].shape[1] for g in groups if len(g[0])), default=3)
            padded = [np.concatenate([g[0], np.repeat(g[0][:, -1:], width - g[0].shape[1], axis=1)], axis=1)
                      for g in groups if len(g[0])]
            # The padding's zero-length edges repeat the closing edge's flag: whatever width a
            # test cuts the padding to (not below the real count), its last edge closes the piece.
            internal = [np.concatenate([g[1], np.repeat(g[1][:, -1:], width - g[1].shape[1], axis=1)], axis=1)
                        for g in groups if len(g[0])]
            if padded:
                owner = np.concatenate([g[3] for g in groups if len(g[0])])
                count = np.concatenate([np.full(len(g[0]), g[0].shape[1]) for g in groups if len(g[0])])
                order = np.argsort(owner, kind="stable")  # pieces in obstacle order
                raw = (np.concatenate(padded)[order], np.concatenate(internal)[order],
                       np.concatenate([g[2] for g in groups if len(g[0])])[order], owner[order], count[order])
            else:
                raw = (np.zeros((0, width, 2)), np.zeros((0, width), bool), np.zeros(0), np.zeros(0, int), np.zeros(0, int))
            shared["raw_pieces"] = raw
            _RAW_PIECES_SEEN.append((self.obstacles, raw))
            del _RAW_PIECES_SEEN[:-2]
        return shared["raw_pieces"]

    @property
    def _pieces(self) -> _Pieces:
        if "pieces" not in self._cache:
            vertices, internal, tops, owners, count = self._raw_pieces
            c = self.clearance.horizontal_m
            bbox = np.concatenate([vertices.min(axis=1) - c, vertices.max(axis=1) + c], axis=1) if len(vertices) else np.zeros((0, 4))
            self._cache["pieces"] = _Pieces(vertices, internal, tops + self.clearance.vertical_m, owners, bbox, count)
        return self._cache["pieces"]

    @property
    def bounds_xy(self) -> np.ndarray:
        """Per-obstacle grown bounding boxes ``(n_obstacles, 4)``: xmin, ymin, xmax, ymax."""
        if "bounds" not in self._cache:
            rows = []
            c = self.clearance.horizontal_m
            for obstacle in self.obstacles:
                if isinstance(obstacle, Cylinder):
                    (x, y), r = obstacle.center_m, obstacle.radius_m + c
                    rows.append((x - r, y - r, x + r, y + r))
                else:
                    v = np.asarray(obstacle.vertices_m, dtype=float)
                    rows.append((*(v.min(axis=0) - c), *(v.max(axis=0) + c)))
            self._cache["bounds"] = np.array(rows, dtype=float).reshape(-1, 4)
        return self._cache["bounds"]

    @property
    def tops_m(self) -> np.ndarray:
        """Per-obstacle blocking top (height + vertical clearance), ``(n_obstacles,)``."""
        return np.array([o.top_m for o in self.obstacles], dtype=float) + self.clearance.vertical_m

    # -- queries ---------------------------------------------------------------
    def points_blocked(self, points_enu: np.ndarray) -> np.ndarray:
        """Whether each point is inside a grown obstacle: ``(n, 3) -> (n,)`` bool."""
        points = np.asarray(points_enu, dtype=float).reshape(-1, 3)
        return self.segments_blocked(points, points)

    def points_in_area(self, points_enu: np.ndarray) -> np.ndarray:
        """Whether each point lies inside the planning area (closed): ``(n, 3) -> (n,)``."""
        points = np.asarray(points_enu, dtype=float).reshape(-1, 3)
        if self.area_m is None:
            return np.ones(len(points), dtype=bool)
        (x0, x1), (y0, y1) = self.area_m
        return (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)

    def segments_blocked(self, start_enu: np.ndarray, end_enu: np.ndarray) -> np.ndarray:
        """Whether each straight segment touches the inside of a grown obstacle.

        start_enu, end_enu: (n, 3). Returns (n,) bool. Exact, not sampled.
        """
        a = np.asarray(start_enu, dtype=float).reshape(-1, 3)
        b = np.asarray(end_enu, dtype=float).reshape(-1, 3)
        blocked = np.zeros(len(a), dtype=bool)
        for lo in range(0, len(a), SEGMENT_CHUNK):
            ca, cb = a[lo : lo + SEGMENT_CHUNK], b[lo : lo + SEGMENT_CHUNK]
            for _, si, t0, t1, top in self._segment_intervals(ca, cb):
                hit = _interval_below_top(t0, t1, ca[si, 2], cb[si, 2], top)
                blocked[lo + si[hit]] = True
        return blocked

    def segments_penetration_m(self, start_enu: np.ndarray, end_enu: np.ndarray) -> np.ndarray:
        """Length of each segment that lies inside grown obstacles, summed over obstacles.

        start_enu, end_enu: (n, 3). Returns (n,) metres; 0 exactly where
        :meth:`segments_blocked` is False (up to rounding). Planners use it as a
        graded collision penalty.
        """
        a = np.asarray(start_enu, dtype=float).reshape(-1, 3)
        b = np.asarray(end_enu, dtype=float).reshape(-1, 3)
        inside = np.zeros(len(a))
        for lo in range(0, len(a), SEGMENT_CHUNK):
            ca, cb = a[lo : lo + SEGMENT_CHUNK], b[lo : lo + SEGMENT_CHUNK]
            for _, si, t0, t1, top in self._segment_intervals(ca, cb):
                np.add.at(inside, lo + si, _fraction_below_top(t0, t1, ca[si, 2], cb[si, 2], top))
        return inside * np.linalg.norm(b - a, axis=1)

    def _segment_intervals(self, a: np.ndarray, b: np.ndarray):
        """Per obstacle kind: (owner obstacle (m,), segment index (m,), t0 (m,), t1 (m,), top (m,)),
        the open parameter intervals where segment ``a + t (b - a)`` is inside a grown footprint."""
        if len(a) == 0 or not (self.obstacles or self.terrain is not None):
            return
        seg_box = np.concatenate([np.minimum(a[:, :2], b[:, :2]), np.maximum(a[:, :2], b[:, :2])], axis=1)
        seg_zmin = np.minimum(a[:, 2], b[:, 2])

        centres, radii, tops, _ = self._cylinders
        if len(centres):
            box = np.concatenate([centres - radii[:, None], centres + radii[:, None]], axis=1)
            si, oi = _candidate_pairs(seg_box, seg_zmin, box, tops, self._index("cyl_index", box), a, b)
            if len(si):
                t0, t1 = _disc_interval(a[si, :2], b[si, :2] - a[si, :2], centres[oi], radii[oi])
                yield self._cylinders[3][oi], si, t0, t1, tops[oi]

        pieces = self._pieces
        if len(pieces.top_m):
            si, pi = _candidate_pairs(
                seg_box, seg_zmin, pieces.bbox, pieces.top_m, self._index("piece_index", pieces.bbox), a, b
            )
            if len(si):
                # By vertex count (the padding cut off): 4-sided blocks are not tested as 32-gons.
                t0, t1 = np.empty(len(si)), np.empty(len(si))
                width = pieces.vertices.shape[1]
                bounds = [w for w in (4, 8, 16) if w < width] + [width]
                group = np.searchsorted(np.array(bounds), pieces.count[pi])
                for g, w in enumerate(bounds):
                    k = np.nonzero(group == g)[0] if len(bounds) > 1 else np.arange(len(si))
                    if len(k):
                        p = pi[k]
                        t0[k], t1[k] = _piece_interval(a[si[k], :2], b[si[k], :2] - a[si[k], :2], pieces.vertices[p, :w],
                                                       pieces.internal[p, :w], self.clearance.horizontal_m)
                yield pieces.owner[pi], si, t0, t1, pieces.top_m[pi]

        if self.terrain is not None:
            yield from self._terrain_intervals(a, b, seg_box, seg_zmin)

    @property
    def _terrain_tops(self) -> np.ndarray:
        """(nx, ny) blocking top per terrain cell (:meth:`TerrainGrid.blocking_top_m` of the clearance)."""
        return self.terrain.blocking_top_m(self.clearance.horizontal_m, self.clearance.vertical_m)

    def _terrain_intervals(self, a, b, seg_box, seg_zmin):
        """(owner -1, segment, t0, t1, top) of the terrain: the floor, then each cell a segment crosses.

        Cells are found exactly by their grid lines (each crossing of x = x0 + i h or
        y = y0 + j h splits the segment), so a segment is tested against every cell it
        passes over and no other. The vertical take-off column at
        ``terrain.takeoff_xy_m`` is exempt: it starts on the ground; its top is the next
        segment's start, checked like any point.
        """
        terrain = self.terrain
        spot = np.asarray(terrain.takeoff_xy_m, dtype=float)
        column = (
            np.all(np.abs(a[:, :2] - spot) <= 1e-6, axis=1)
            & np.all(np.abs(b[:, :2] - spot) <= 1e-6, axis=1)
            & (a[:, 2] != b[:, 2])
        )
        tops = self._terrain_tops
        si = np.nonzero(~column & (seg_zmin < max(terrain.floor_m, float(tops.max()))))[0]
        if not len(si):
            return
        inf = np.full(len(si), np.inf)
        yield np.full(len(si), -1), si, -inf, inf, np.full(len(si), terrain.floor_m)
        si = si[seg_zmin[si] < tops.max()]
        if not len(si):
            return
        row, t0, t1, i, j = terrain.crossings(a[si, :2], b[si, :2])
        top = tops[i, j]
        # The interval's ends count: z is linear on it, so its lowest point is an end.
        eps = 1e-12
        yield np.full(len(row), -1), si[row], t0 - eps, t1 + eps, top

    def _index(self, key: str, boxes: np.ndarray) -> GridIndex | None:
        """A grid index over ``boxes`` once there are enough of them to pay off."""
        if len(boxes) < INDEX_MIN_OBJECTS:
            return None
        if key not in self._cache:
            self._cache[key] = GridIndex.build(boxes)
        return self._cache[key]

    def path_blocked(self, path_enu: np.ndarray) -> bool:
        """Whether any segment of a polyline ``(k, 3)`` is blocked."""
        path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
        if len(path) == 1:
            return bool(self.points_blocked(path)[0])
        return bool(np.any(self.segments_blocked(path[:-1], path[1:])))

    def blocking_obstacles(self, path_enu: np.ndarray) -> list[int]:
        """Indices of the obstacles a polyline ``(k, 3)`` (or one point) runs into, sorted."""
        path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
        a, b = (path, path) if len(path) == 1 else (path[:-1], path[1:])
        hits: set[int] = set()
        for lo in range(0, len(a), SEGMENT_CHUNK):
            ca, cb = a[lo : lo + SEGMENT_CHUNK], b[lo : lo + SEGMENT_CHUNK]
            for owner, si, t0, t1, top in self._segment_intervals(ca, cb):
                hit = _interval_below_top(t0, t1, ca[si, 2], cb[si, 2], top) & (owner >= 0)
                hits.update(int(i) for i in owner[hit])
        return sorted(hits)

    def terrain_blocked(self, path_enu: np.ndarray) -> bool:
        """Whether a polyline ``(k, 3)`` (or one point) comes within the clearance of the terrain."""
        if self.terrain is None:
            return False
        return World((), self.clearance, None, self.terrain).path_blocked(path_enu)


def _candidate_pairs(seg_box, seg_zmin, obj_box, obj_top, index=None, a=None, b=None):
    """Segment/object index pairs whose bounding boxes overlap and whose z may clash.

    With a :class:`GridIndex` (and the segments' ends ``a``, ``b`` (n, 3)) only the
    objects near each segment are tested; without, every pair is.
    """
    if index is not None and len(seg_box) * len(obj_box) > INDEX_MIN_PAIRS:
        si, oi = index.query_segments(a[:, :2], b[:, :2])
        keep = (
            (seg_box[si, 0] <= obj_box[oi, 2])
            & (seg_box[si, 2] >= obj_box[oi, 0])
            & (seg_box[si, 1] <= obj_box[oi, 3])
            & (seg_box[si, 3] >= obj_box[oi, 1])
            & (seg_zmin[si] < obj_top[oi])
        )
        return si[keep], oi[keep]
    overlap = (
        (seg_box[:, None, 0] <= obj_box[None, :, 2])
        & (seg_box[:, None, 2] >= obj_box[None, :, 0])
        & (seg_box[:, None, 1] <= obj_box[None, :, 3])
        & (seg_box[:, None, 3] >= obj_box[None, :, 1])
        & (seg_zmin[:, None] < obj_top[None, :])
    )
    return np.nonzero(overlap)


# The last two obstacle tuples compiled into pieces, with their pieces (identity, not equality).
_RAW_PIECES_SEEN: list[tuple[tuple, tuple]] = []

# Below these sizes the all-pairs bounding-box test is cheaper than the grid index.
INDEX_MIN_OBJECTS = 150
INDEX_MIN_PAIRS = 200_000
# Segments tested at once: the candidate pairs of one chunk bound the query's memory.
SEGMENT_CHUNK = 2048


def _interval_below_top(t0, t1, za, zb, top):
    """Whether the open interval (t0, t1) ∩ [0, 1] is non-empty with z < top somewhere on it."""
    nonempty = (t0 < t1) & (t0 < 1.0) & (t1 > 0.0)
    lo = np.clip(t0, 0.0, 1.0)
    hi = np.clip(t1, 0.0, 1.0)
    z_lo = za + (zb - za) * lo
    z_hi = za + (zb - za) * hi
    return nonempty & (np.minimum(z_lo, z_hi) < top)


def _fraction_below_top(t0, t1, za, zb, top):
    """Length of {t in (t0, t1) and [0, 1] : z(t) < top}, z linear from za to zb."""
    lo = np.clip(t0, 0.0, 1.0)
    hi = np.clip(t1, 0.0, 1.0)
    dz = zb - za
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = (top - za) / dz
    rising, falling = dz > 0, dz < 0
    hi = np.where(rising, np.minimum(hi, cross), hi)
    lo = np.where(falling, np.maximum(lo, cross), lo)
    flat_above = (dz == 0) & (za >= top)
    return np.where(flat_above, 0.0, np.maximum(hi - lo, 0.0))


def _disc_interval(a, d, centre, radius):
    """Open parameter interval where a + t d is strictly inside a disc. Shapes (m, 2)."""
    f = a - centre
    qa = np.einsum("ij,ij->i", d, d)
    qb = 2.0 * np.einsum("ij,ij->i", f, d)
    qc = np.einsum("ij,ij->i", f, f) - radius**2
    t0 = np.full(len(a), np.inf)
    t1 = np.full(len(a), -np.inf)
    moving = qa > 1e-18
    disc = qb**2 - 4 * qa * qc
    ok = moving & (disc > 0)
    root = np.sqrt(np.where(ok, disc, 0.0))
    denom = np.where(moving, 2 * qa, 1.0)
    t0 = np.where(ok, (-qb - root) / denom, t0)
    t1 = np.where(ok, (-qb + root) / denom, t1)
    still_inside = ~moving & (qc < 0)
    t0 = np.where(still_inside, -np.inf, t0)
    t1 = np.where(still_inside, np.inf, t1)
    return t0, t1


def _halfplane_interval(num, den, closed=False):
    """Interval of t with num + t den > 0 (>= 0 where ``closed``), elementwise, as (lo, hi)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -num / den
    lo = np.where(den > 0, root, -np.inf)
    hi = np.where(den < 0, root, np.inf)
    never = (den == 0) & np.where(closed, num < 0, num <= 0)
    lo = np.where(never, np.inf, lo)
    hi = np.where(never, -np.inf, hi)
    return lo, hi


def _piece_interval(a, d, vertices, internal, clearance_m):
    """Open interval where a + t d lies strictly within ``clearance_m`` of a convex piece.

    a, d: (m, 2); vertices: (m, V, 2) CCW with zero-length padding edges; internal:
    (m, V), edges that are diagonals of the original polygon (closed half-planes, so
    a segment running along a diagonal is still inside).
    """
    v0 = vertices
    v1 = np.roll(vertices, -1, axis=1)
    e = v1 - v0  # (m, V, 2)
    length = np.hypot(e[..., 0], e[..., 1])
    real = length > 1e-12
    rel = a[:, None, :] - v0  # (m, V, 2)
    num = _cross(e[..., 0], e[..., 1], rel[..., 0], rel[..., 1])
    den = _cross(e[..., 0], e[..., 1], d[:, None, 0], d[:, None, 1])
    lo, hi = _halfplane_interval(num, den, internal)
    lo = np.where(real, lo, -np.inf)
    hi = np.where(real, hi, np.inf)
    t0 = lo.max(axis=1)
    t1 = hi.min(axis=1)
    if clearance_m <= 0:
        return t0, t1

    m, n_v = length.shape
    # Capsules around edges: disc at each vertex plus the edge's rectangle.
    flat_a = np.repeat(a, n_v, axis=0)
    flat_d = np.repeat(d, n_v, axis=0)
    c0, c1 = _disc_interval(flat_a, flat_d, v0.reshape(-1, 2), np.full(m * n_v, clearance_m))
    c0 = c0.reshape(m, n_v)
    c1 = c1.reshape(m, n_v)
    safe_len = np.where(real, length, 1.0)
    u = e / safe_len[..., None]
    along_num = np.einsum("mvk,mvk->mv", rel, u)
    along_den = np.einsum("mk,mvk->mv", d, u)
    across_num = _cross(u[..., 0], u[..., 1], rel[..., 0], rel[..., 1])
    across_den = _cross(u[..., 0], u[..., 1], d[:, None, 0], d[:, None, 1])
    r_lo = np.full((m, n_v), -np.inf)
    r_hi = np.full((m, n_v), np.inf)
    for num_k, den_k in (
        (along_num, along_den),  # along > 0
        (length - along_num, -along_den),  # along < L
        (clearance_m - across_num, -across_den),  # across < c
        (clearance_m + across_num, across_den),  # across > -c
    ):
        lo_k, hi_k = _halfplane_interval(num_k, den_k)
        r_lo = np.maximum(r_lo, lo_k)
        r_hi = np.minimum(r_hi, hi_k)
    r_lo = np.where(real, r_lo, np.inf)
    r_hi = np.where(real, r_hi, -np.inf)
    starts = np.concatenate([t0[:, None], c0, r_lo], axis=1)
    ends = np.concatenate([t1[:, None], c1, r_hi], axis=1)
    nonempty = starts < ends
    start = np.where(nonempty, starts, np.inf).min(axis=1)
    end = np.where(nonempty, ends, -np.inf).max(axis=1)
    return start, end
