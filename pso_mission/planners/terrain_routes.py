"""Terrain in the visibility-graph seeds of the swarm planner (issue #13).

The seeds (:func:`pso_mission.planners.swarm._graph_seeds`) route in 2D among the
obstacles a path cannot fly over and lift the route by the taut profile over the rest.
With a DEM the ground is one more obstacle of each kind:

- at a *terrain level* ``T`` the cells whose blocking top (ground within the horizontal
  clearance plus the vertical clearance, :meth:`TerrainGrid.blocking_top_m`) rises
  above ``T`` are gone round: they join the polygons as boxes (runs of cells, their
  union exactly those cells, grown by a micrometre so that a leg along their edge
  stays in the free cells beside it);
- the cells the route passes over below ``T`` lift its profile: each crossing, found
  exactly by :meth:`TerrainGrid.crossings`, adds its two ends at the cell's top to the
  upper hull the profile is made of.

A level above every cell flies over the terrain (climbing within the climb limit over a
ridge); the level of the flight's own highest end goes round every rise above it; the
planner keeps whichever costs less energy (and refines it).
"""

from __future__ import annotations

import numpy as np

from ..model.world import World
from .visgraph import Polygons

__all__ = ["blocking_tops", "with_terrain_boxes", "terrain_corners", "upper_hull"]

_BOX_OUTSET_M = 1e-6


def blocking_tops(world: World) -> np.ndarray | None:
    """(nx, ny) the top a flight keeps above per terrain cell, or None without terrain."""
    if world.terrain is None:
        return None
    return world.terrain.blocking_top_m(world.clearance.horizontal_m, world.clearance.vertical_m)


def with_terrain_boxes(polys: Polygons, world: World, level_m: float | None) -> Polygons:
    """``polys`` followed by the boxes of the terrain cells whose blocking top exceeds
    ``level_m`` (owner -1, top the box's highest cell). None or no terrain: ``polys``."""
    tops = blocking_tops(world)
    if tops is None or level_m is None:
        return polys
    boxes, box_top = world.terrain.blocking_boxes(tops, level_m)
    if not len(boxes):
        return polys
    o = _BOX_OUTSET_M
    x0, y0, x1, y1 = (boxes[:, k] for k in range(4))
    quads = np.stack([np.column_stack([x0 - o, y0 - o]), np.column_stack([x1 + o, y0 - o]),
                      np.column_stack([x1 + o, y1 + o]), np.column_stack([x0 - o, y1 + o])], axis=1)
    width = max(polys.vertices.shape[1], 4)
    pad = lambda v: np.concatenate([v, np.repeat(v[:, -1:], width - v.shape[1], axis=1)], axis=1)  # noqa: E731
    vertices = np.concatenate([pad(polys.vertices), pad(quads)])
    return Polygons(
        vertices,
        np.concatenate([polys.count, np.full(len(boxes), 4)]),
        np.concatenate([polys.top_m, box_top]),
        np.concatenate([polys.owner, np.full(len(boxes), -1)]),
        np.concatenate([polys.bbox, np.column_stack([x0 - o, y0 - o, x1 + o, y1 + o])]),
    )


def terrain_corners(world: World, route_xy: np.ndarray, above_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The terrain crossings of a 2D route ``(k, 2)`` whose blocking top exceeds ``above_m``.

    Returns (s0 (m,), s1 (m,), top (m,)): the arc lengths where the route enters and
    leaves each such cell, and the cell's blocking top (plus a micrometre, so that a
    profile through the corners is strictly above it).
    """
    tops = blocking_tops(world)
    empty = np.zeros(0)
    if tops is None or len(route_xy) < 2 or float(tops.max()) <= above_m:
        return empty, empty, empty
    route = np.asarray(route_xy, dtype=float)
    seg_len = np.hypot(*np.diff(route, axis=0).T)
    s_at = np.concatenate([[0.0], np.cumsum(seg_len)])
    seg, t0, t1, i, j = world.terrain.crossings(route[:-1], route[1:])
    top = tops[i, j]
    keep = top > above_m
    seg, t0, t1, top = seg[keep], t0[keep], t1[keep], top[keep]
    return s_at[seg] + t0 * seg_len[seg], s_at[seg] + t1 * seg_len[seg], top + 1e-6


def upper_hull(s_m: np.ndarray, z_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The upper convex hull of points (s, z) ``(n,)`` each, from the lowest s to the highest
    (one point per s: the highest)."""
    pts = np.unique(np.column_stack([s_m, z_m]), axis=0)  # sorted by s, then z
    pts = pts[np.append(pts[1:, 0] != pts[:-1, 0], True)]
    hull: list[np.ndarray] = []
    for p in pts:
        while len(hull) >= 2 and (hull[-1][0] - hull[-2][0]) * (p[1] - hull[-2][1]) - (
                hull[-1][1] - hull[-2][1]) * (p[0] - hull[-2][0]) >= 0:
            hull.pop()
        hull.append(p)
    h = np.array(hull)
    return h[:, 0], h[:, 1]
