"""The seeded random city generator."""

import numpy as np

from pso_mission.model.citygen import random_city
from pso_mission.model.world import Cylinder, Prism


def test_same_seed_same_city_and_mixed_shapes():
    a = random_city(np.random.default_rng(7), 80)
    b = random_city(np.random.default_rng(7), 80)
    c = random_city(np.random.default_rng(8), 80)
    assert a.obstacles == b.obstacles
    assert a.obstacles != c.obstacles
    kinds = {type(o) for o in a.obstacles}
    assert kinds == {Cylinder, Prism}
    assert len(a.obstacles) == 80


def test_keep_clear_discs_and_area_respected():
    keep = [(50.0, 50.0, 80.0), (1950.0, 1950.0, 120.0)]
    world = random_city(np.random.default_rng(1), 200, keep_clear_m=keep)
    probe = np.array([[x, y, 0.0] for x, y, r in keep])
    assert not np.any(world.points_blocked(probe))
    box = world.bounds_xy
    assert np.all(box[:, :2] >= -1e-9) and np.all(box[:, 2:] <= 2000 + 1e-9)
    for x, y, r in keep:
        nearest = np.maximum(np.maximum(box[:, 0] - x, x - box[:, 2]), 0) ** 2 + np.maximum(np.maximum(box[:, 1] - y, y - box[:, 3]), 0) ** 2
        # bounding boxes may reach into the disc only by their corner slack
        assert np.all(np.sqrt(nearest) >= r * 0.29)


def test_dense_district_valid_disjoint_clear_and_as_tall_as_asked():
    import shapely
    from shapely.geometry import Polygon

    from pso_mission.model.citygen import dense_district

    keep = [(30.0, 30.0, 40.0), (570.0, 570.0, 40.0)]
    world = dense_district(np.random.default_rng(3), 100, 600.0, keep_clear_m=keep)
    again = dense_district(np.random.default_rng(3), 100, 600.0, keep_clear_m=keep)
    assert world.obstacles == again.obstacles
    polys = [Polygon(o.vertices_m) for o in world.obstacles]
    assert all(p.is_valid and p.area > 0 for p in polys)  # what Prism's validation would check
    tree = shapely.STRtree(polys)
    left, right = tree.query(polys, predicate="intersects")
    assert np.all(left == right)  # no two buildings touch
    assert all(0.0 <= v <= 600.0 for o in world.obstacles for xy in o.vertices_m for v in xy)
    for x, y, r in keep:
        assert not any(p.distance(shapely.Point(x, y)) < r for p in polys)
    heights = np.array([o.height_m for o in world.obstacles])
    assert np.all((heights >= 15.0) & (heights <= 140.0))


def test_random_city_footprints_valid_and_apart_by_shapely():
    """The hashed overlap test keeps every footprint at least 2 m from every other (checked
    by shapely), and the prisms it builds without re-validation are valid polygons."""
    import shapely
    from shapely.geometry import Point, Polygon

    world = random_city(np.random.default_rng(5), 1500, 3000.0, coverage=0.3)
    shapes = [Point(o.center_m).buffer(o.radius_m, 64) if isinstance(o, Cylinder) else Polygon(o.vertices_m)
              for o in world.obstacles]
    assert len(shapes) > 1000
    assert all(s.is_valid and s.area > 0 for s in shapes)
    tree = shapely.STRtree(shapes)
    left, right = tree.query(shapes, predicate="dwithin", distance=1.99)
    assert np.all(left == right)
