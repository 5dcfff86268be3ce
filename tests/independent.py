"""An independent collision checker: shapely footprints, paths sampled densely.

It shares no code with pso_mission.model.world, so it can judge the planners' paths.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from pso_mission.model.world import Cylinder


def footprints(world):
    """(shapely geometry grown by the horizontal clearance, blocking top) per obstacle."""
    c = world.clearance.horizontal_m
    out = []
    for obstacle in world.obstacles:
        if isinstance(obstacle, Cylinder):
            geom = Point(obstacle.center_m).buffer(obstacle.radius_m + c, quad_segs=64)
        else:
            geom = Polygon(obstacle.vertices_m)
            if c > 0:
                geom = geom.buffer(c, quad_segs=64)
        out.append((geom, obstacle.height_m + world.clearance.vertical_m))
    return out


def sample_path(path_enu, spacing_m=0.5):
    """Points along a polyline (k, 3), at most ``spacing_m`` apart, ends included."""
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    pieces = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / spacing_m)), 1)
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pieces.append(a + t * (b - a))
    return np.concatenate(pieces)


def collisions(world, path_enu, spacing_m=0.5, tolerance_m=1e-6):
    """Indices of obstacles whose interior (strictly, minus a tolerance) a path enters."""
    pts = sample_path(path_enu, spacing_m)
    hits = []
    for index, (geom, top) in enumerate(footprints(world)):
        low = pts[:, 2] < top - tolerance_m
        if not np.any(low):
            continue
        inner = geom.buffer(-tolerance_m) if tolerance_m > 0 else geom
        inside = shapely.contains_xy(inner, pts[low, 0], pts[low, 1])
        if np.any(inside):
            hits.append(index)
    return hits


def corner_hits(world, path, radii):
    """Corners (index) whose cut triangle enters a footprint below its top; shapely only.

    The autopilot cuts the corner at point i within radius ``radii[i]``: inside the
    triangle of the points ``r`` before and after it on its legs and the point itself.
    """
    from shapely.geometry import Polygon

    hits = []
    for i in range(2, len(path) - 1):
        r = radii[i]
        if not (np.isfinite(r) and r > 0):
            continue
        a, w, b = path[i - 1], path[i], path[i + 1]
        p_in = w + (a - w) * min(1.0, r / np.linalg.norm(a - w))
        p_out = w + (b - w) * min(1.0, r / np.linalg.norm(b - w))
        tri = Polygon([p_in[:2], w[:2], p_out[:2]])
        low = min(p_in[2], w[2], p_out[2])
        for geom, top in footprints(world):
            if low < top and tri.intersection(geom.buffer(-1e-6)).area > 1e-9:
                hits.append(i)
    return hits


def flown_way(track_enu, track_items, waypoints_enu):
    """The way a logged track flew (m, 3): between two samples, through the waypoints the
    vehicle reached in between (sample heading for item a, then for item b: waypoints
    a..b-1), as an autopilot flies from waypoint to waypoint; the chord across a corner
    passed between two sparse samples is not where the vehicle went.

    ``track_items`` (n,): each sample's current mission item; ``waypoints_enu``: the
    positional items' positions by sequence number (a dict).
    """
    track = np.asarray(track_enu, dtype=float).reshape(-1, 3)
    points = [track[0]]
    for i in range(1, len(track)):
        a, b = int(track_items[i - 1]), int(track_items[i])
        points += [np.asarray(waypoints_enu[seq], dtype=float) for seq in range(a, b) if seq in waypoints_enu]
        points.append(track[i])
    return np.array(points)
