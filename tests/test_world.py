"""The world's exact point/segment tests against shapely, an independent geometry engine."""

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st
from shapely.geometry import LineString, Point, Polygon

from pso_mission.errors import InputError
from pso_mission.model.world import Clearance, Cylinder, Prism, World, rectangle, square

from independent import footprints

L_SHAPE = Prism(((0, 0), (40, 0), (40, 15), (15, 15), (15, 40), (0, 40)), 50.0)
STAR = Prism(((0, -30), (8, -8), (30, 0), (8, 8), (0, 30), (-8, 8), (-30, 0), (-8, -8)), 70.0)


def worlds():
    for c in (0.0, 3.0):
        yield World.of([square((100, 100), 20, 60), Cylinder((-50, 40), 12, 30), L_SHAPE, STAR], Clearance(c, c / 2))
    # A clearance copy of a compiled world: it shares the compiled pieces, not the clearance.
    bare = World.of([square((100, 100), 20, 60), Cylinder((-50, 40), 12, 30), L_SHAPE, STAR])
    bare.points_blocked(np.zeros((1, 3)))
    yield bare.with_clearance(Clearance(3.0, 1.5))


def shapely_point_blocked(world, points):
    out = np.zeros(len(points), dtype=bool)
    for geom, top in footprints(world):
        low = points[:, 2] < top
        out |= low & shapely.contains_xy(geom, points[:, 0], points[:, 1])
    return out


@pytest.mark.parametrize("world", list(worlds()), ids=["c0", "c3", "c3-copy"])
def test_points_agree_with_shapely(world):
    rng = np.random.default_rng(7)
    pts = np.column_stack([rng.uniform(-90, 140, 20000), rng.uniform(-60, 140, 20000), rng.uniform(0, 80, 20000)])
    ours = world.points_blocked(pts)
    theirs = shapely_point_blocked(world, pts)
    # shapely's buffer is a 256-gon inscribed in the true rounded footprint: allow
    # disagreement only within a hair of a rounded corner.
    disagree = np.nonzero(ours != theirs)[0]
    for i in disagree:
        d = min(g.exterior.distance(Point(pts[i, :2])) for g, _ in footprints(world))
        assert d < 0.01, (pts[i], ours[i], theirs[i])
    assert ours.sum() > 1000


@pytest.mark.parametrize("world", list(worlds()), ids=["c0", "c3", "c3-copy"])
def test_segments_agree_with_shapely_2d(world):
    rng = np.random.default_rng(11)
    n = 3000
    a = np.column_stack([rng.uniform(-90, 140, n), rng.uniform(-60, 140, n), np.full(n, 10.0)])
    b = np.column_stack([rng.uniform(-90, 140, n), rng.uniform(-60, 140, n), np.full(n, 10.0)])
    ours = world.segments_blocked(a, b)
    geoms = [g for g, top in footprints(world) if top > 10.0]
    union = shapely.union_all(geoms)
    lines = shapely.linestrings(np.stack([a[:, :2], b[:, :2]], axis=1))
    theirs = shapely.intersects(lines, union) & ~shapely.touches(lines, union)
    disagree = np.nonzero(ours != theirs)[0]
    for i in disagree:  # only grazing contacts with shapely's polygonised arcs
        assert shapely.distance(lines[i], union.boundary) < 0.01
    assert 200 < ours.sum() < n - 200


def test_vertical_and_3d_segments():
    world = World.of([square((0, 0), 10, 100)], Clearance(0, 5))
    # climbing over: goes above 105 before reaching the footprint
    a, b = np.array([[-30, 0, 0.0]]), np.array([[30, 0, 240.0]])
    # at x=-10 z=80 (< 105): blocked
    assert world.segments_blocked(a, b)[0]
    a, b = np.array([[-30, 0, 120.0]]), np.array([[30, 0, 106.0]])
    assert not world.segments_blocked(a, b)[0]
    # vertical segment inside the footprint, ending above the top
    assert world.segments_blocked(np.array([[0, 0, 200.0]]), np.array([[0, 0, 0.0]]))[0]
    assert not world.segments_blocked(np.array([[0, 0, 200.0]]), np.array([[0, 0, 105.0]]))[0]


def test_exactly_as_tall_does_not_block_without_clearance():
    world = World.of([square((0, 0), 10, 800)])
    assert not world.points_blocked(np.array([[0, 0, 800.0]]))[0]
    assert world.points_blocked(np.array([[0, 0, 799.999]]))[0]
    assert not world.segments_blocked(np.array([[-50, 0, 800.0]]), np.array([[50, 0, 800.0]]))[0]


def test_diagonal_through_corners_is_blocked_and_tangent_is_not():
    world = World.of([square((0, 0), 10, 50)])
    assert world.segments_blocked(np.array([[-10, -10, 1.0]]), np.array([[10, 10, 1.0]]))[0]
    assert not world.segments_blocked(np.array([[-20, 10, 1.0]]), np.array([[20, 10, 1.0]]))[0]
    assert not world.segments_blocked(np.array([[-20, 0, 1.0]]), np.array([[0, 20, 1.0]]))[0]


def test_segment_along_internal_diagonal_of_concave_polygon():
    world = World.of([L_SHAPE])
    # (0, 40) -> (15, 15) runs inside the L along a diagonal of its triangulation.
    assert world.segments_blocked(np.array([[0.1, 39.8, 1.0]]), np.array([[14.9, 15.1, 1.0]]))[0]
    assert world.points_blocked(np.array([[7.5, 27.5, 1.0]]))[0]
    assert not world.points_blocked(np.array([[30.0, 30.0, 1.0]]))[0]


@settings(max_examples=60, deadline=None)
@given(
    cx=st.floats(-50, 50), cy=st.floats(-50, 50), r=st.floats(1, 30), c=st.floats(0, 10),
    ax=st.floats(-100, 100), ay=st.floats(-100, 100), bx=st.floats(-100, 100), by=st.floats(-100, 100),
)
def test_cylinder_segment_distance_property(cx, cy, r, c, ax, ay, bx, by):
    world = World.of([Cylinder((cx, cy), r, 100)], Clearance(c, 0))
    blocked = world.segments_blocked(np.array([[ax, ay, 5.0]]), np.array([[bx, by, 5.0]]))[0]
    short = np.hypot(bx - ax, by - ay) < 1e-6  # shapely returns inf for vanishing segments
    distance = Point(ax, ay).distance(Point(cx, cy)) if short else LineString([(ax, ay), (bx, by)]).distance(Point(cx, cy))
    if distance < r + c - 1e-6:
        assert blocked
    elif distance > r + c + 1e-6:
        assert not blocked


def test_bad_obstacles():
    with pytest.raises(InputError):
        Cylinder((0, 0), -1, 10)
    with pytest.raises(InputError):
        Prism(((0, 0), (1, 1), (2, 2)), 10)
    with pytest.raises(InputError):
        square((float("nan"), 0), 5, 10)
    with pytest.raises(InputError, match="self-intersecting"):
        World.of([Prism(((0, 0), (10, 10), (10, 0), (0, 10)), 5)]).points_blocked(np.zeros((1, 3)))
    with pytest.raises(InputError):
        Clearance(-1, 0)


def test_rectangle_matches_shapely_box():
    rect = rectangle((5, 5), (10, 4), 10)
    assert Polygon(rect.vertices_m).equals(shapely.box(0, 3, 10, 7))


@pytest.mark.parametrize("shape", [L_SHAPE, STAR], ids=["L", "star"])
def test_chords_inside_a_concave_footprint_block_whatever_the_padding(shape):
    """Every chord between two corners that shapely finds inside the footprint (along a
    diagonal of our convex split or not) is blocked, also when a 12-sided building
    elsewhere pads the pieces to twelve vertices."""
    twelve = Prism(tuple((500 + 20 * np.cos(a), 500 + 20 * np.sin(a)) for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)), 80.0)
    polygon = Polygon(shape.vertices_m)
    for world in (World.of([shape]), World.of([twelve, shape])):
        corners = np.asarray(shape.vertices_m, dtype=float)
        pairs = [(i, j) for i in range(len(corners)) for j in range(i + 1, len(corners))]
        inside = [i_j for i_j in pairs if polygon.covers(LineString(corners[list(i_j)]))
                  and not polygon.boundary.covers(LineString(corners[list(i_j)]))]
        assert inside
        a = np.array([[*corners[i], 1.0] for i, _ in inside])
        b = np.array([[*corners[j], 1.0] for _, j in inside])
        assert np.all(world.segments_blocked(a, b))
