"""The certified lower bound (visgraph.bounded_route among inscribed polygons): checked by shapely.

The shadow filter in front of the exact segment test may only drop legs that really
cross a polygon; the bound never exceeds a feasible path's length and, converged,
equals the exact shortest path of an independent shapely visibility graph.
"""

import math

import numpy as np
import shapely
from hypothesis import given, settings, strategies as st

from independent import collisions
from pso_mission.model.citygen import dense_district
from pso_mission.model.world import Clearance
from pso_mission.planners import visgraph
from pso_mission.planners.reference import shortest_path_2d


def _convex(rng, centre, size):
    pts = centre + rng.uniform(-size, size, (8, 2))
    return shapely.MultiPoint(pts).convex_hull


def test_shadows_only_drop_legs_that_cross_a_polygon():
    rng = np.random.default_rng(3)
    rings = []
    for c in rng.uniform(0, 600, (40, 2)):
        ring = shapely.geometry.polygon.orient(_convex(rng, c, 25.0), 1.0)  # CCW
        rings.append(np.asarray(ring.exterior.coords)[:-1])
    width = max(len(r) for r in rings)
    verts = np.stack([np.vstack([r, np.repeat(r[-1:], width - len(r), axis=0)]) for r in rings])
    count = np.array([len(r) for r in rings])
    bbox = np.concatenate([verts.min(axis=1), verts.max(axis=1)], axis=1)
    polys = visgraph.Polygons(verts, count, np.full(len(rings), 100.0), np.arange(len(rings)), bbox)
    shapes = [shapely.geometry.Polygon(r) for r in rings]
    union = shapely.unary_union(shapes)
    # Nodes: the polygons' corners (outside every other polygon) and free random points.
    pts = np.vstack([np.vstack(rings), rng.uniform(0, 600, (120, 2))])
    pts = pts[~shapely.contains_xy(union, pts[:, 0], pts[:, 1])]
    shadows = visgraph._Shadows(reach_m=(30.0, 90.0), bins=360)
    shadows.grow(len(pts))
    half = len(polys) // 2  # marked in two rounds, as the lazy graph does
    shadows.mark(pts, np.arange(len(pts)), polys, np.arange(half))
    shadows.mark(pts, np.arange(len(pts)), polys, np.arange(half, len(polys)))
    u, v = np.triu_indices(len(pts), 1)
    blocked = shadows.blocked(pts, u, v)
    assert blocked.sum() > 1000  # the filter does drop legs here
    inner = shapely.unary_union([s.buffer(-1e-6) for s in shapes])
    shapely.prepare(inner)
    lines = shapely.linestrings(np.stack([pts[u[blocked]], pts[v[blocked]]], axis=1))
    crossing = shapely.length(shapely.intersection(lines, inner))
    assert np.all(crossing > 1e-6)
    # Non-tangent directions at corners join the dark ones; the cells' view keeps
    # every pair that the per-pair test keeps.
    prv = np.vstack([np.roll(r, 1, axis=0) for r in rings] + [pts[:0]])
    nxt = np.vstack([np.roll(r, -1, axis=0) for r in rings] + [pts[:0]])
    corners = np.vstack(rings)
    free_corner = ~shapely.contains_xy(union, corners[:, 0], corners[:, 1])
    xy = np.vstack([pts[-1:], corners[free_corner]])  # node 0: a free point, no corner
    prv, nxt = np.vstack([pts[-1:], prv[free_corner]]), np.vstack([pts[-1:], nxt[free_corner]])
    dark = visgraph._Shadows(reach_m=(0.0, 30.0, 90.0), bins=360)
    dark.grow(len(xy))
    dark.mark(xy, np.arange(len(xy)), polys, np.arange(len(polys)))
    dark.mark_corners(xy, prv, nxt, np.arange(len(xy)))
    u, v = np.triu_indices(len(xy), 1)
    u, v = v, u  # v < u
    lit = ~dark.blocked(xy, u, v)
    tangent = visgraph._tangent_pairs(xy, prv, nxt, u, v)
    # A dropped leg is not tangent at a corner end or crosses a polygon (shapely).
    gone = ~lit & tangent
    lines = shapely.linestrings(np.stack([xy[u[gone]], xy[v[gone]]], axis=1))
    assert np.all(shapely.length(shapely.intersection(lines, inner)) > 1e-6)
    assert (~lit & ~tangent).sum() > 1000  # non-tangent legs are dropped too
    cells = dark.cells(xy, np.arange(len(xy)), cell_m=40.0)
    vu, vv = dark.pairs_in_view(xy, np.arange(len(xy)), cells)
    kept = set(zip(vu.tolist(), vv.tolist()))
    assert set(zip(u[lit].tolist(), v[lit].tolist())) <= kept
    assert len(kept) < 0.7 * len(u)  # and the view does drop pairs


def _district(seed, n, side, clearance):
    rng = np.random.default_rng(seed)
    start, user = (15.0, 15.0), (side - 40.0, side - 40.0)
    world = dense_district(rng, n, side, keep_clear_m=[(*start, 12.0), (*user, 12.0)],
                           clearance=Clearance(clearance, clearance))
    return world, start, user


def _bound(world, start, user, radius, alt, **options):
    inner = visgraph.obstacle_polygons(world, outer=False, n_circle=32)
    (x0, x1), (y0, y1) = world.area_m
    return visgraph.bounded_route(visgraph.Blockers(inner), np.array(start), np.array(user), radius,
                                  (x0, x1, y0, y1), allowed=inner.top_m > alt, **options)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), clearance=st.sampled_from([0.0, 3.0]))
def test_converged_bound_is_shapelys_shortest_path_on_a_district(seed, clearance):
    """Rotated blocks 100 m apart: legs longer than the shadows' reach, in the dark and not."""
    world, start, user = _district(seed, 36, 600.0, clearance)
    radius, alt = 20.0, 60.0
    ref, _ = shortest_path_2d(world, start, user, radius, alt, outer=False)
    feasible, _ = shortest_path_2d(world, start, user, radius, alt, outer=True)
    low = _bound(world, start, user, radius, alt, upper_m=feasible)
    assert low.complete
    # Rectangles without clearance are the same polygons on both sides; grown ones
    # are 32-gons here and shapely's 64-gons there.
    tol = 1e-6 if clearance == 0 else 3e-3 * ref
    assert abs(low.length_m - ref) <= tol
    assert low.length_m <= feasible + 1e-6


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), rounds=st.integers(1, 6))
def test_bound_never_exceeds_a_feasible_path(seed, rounds):
    """Cut short after any number of rounds (a subset of the obstacles), or run to the
    end: never longer than a path the independent checker finds collision-free."""
    world, start, user = _district(seed, 64, 800.0, 5.0)
    radius, alt = 25.0, 60.0
    outer = visgraph.obstacle_polygons(world, outer=True, n_circle=32)
    (x0, x1), (y0, y1) = world.area_m
    hi = visgraph.shortest_route(visgraph.Blockers(outer), np.array(start), np.array(user), radius,
                                 (x0, x1, y0, y1), allowed=outer.top_m > alt)
    path = np.column_stack([hi.path_xy, np.full(len(hi.path_xy), alt)])
    assert collisions(world, path) == []
    assert np.hypot(*(hi.path_xy[-1] - np.array(user))) <= radius
    feasible = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    partial = _bound(world, start, user, radius, alt, max_rounds=rounds)
    full = _bound(world, start, user, radius, alt, upper_m=feasible)
    assert partial.length_m <= full.length_m + 1e-6 <= feasible + 2e-6
    assert math.isfinite(partial.length_m)
