"""The grid spatial index and the world's use of it."""

import numpy as np
from hypothesis import given, settings, strategies as st

import pso_mission.model.world as world_mod
from pso_mission.model.citygen import random_city
from pso_mission.model.spatial import GridIndex
from pso_mission.model.world import Clearance, World

from independent import collisions


def _brute_pairs(boxes, a, b):
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    out = set()
    for i in range(len(a)):
        for j, (x0, y0, x1, y1) in enumerate(boxes):
            if lo[i, 0] <= x1 and hi[i, 0] >= x0 and lo[i, 1] <= y1 and hi[i, 1] >= y0:
                # the segment's box meets the obstacle's box; check the segment itself by sampling
                t = np.linspace(0, 1, 2001)[:, None]
                p = a[i] + t * (b[i] - a[i])
                if np.any((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)):
                    out.add((i, j))
    return out


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_query_is_a_superset_of_true_overlaps(seed):
    rng = np.random.default_rng(seed)
    centre = rng.uniform(0, 100, (40, 2))
    half = rng.uniform(0.5, 6, (40, 2))
    boxes = np.hstack([centre - half, centre + half])
    a = rng.uniform(-10, 110, (25, 2))
    b = a + rng.normal(0, rng.choice([2.0, 30.0, 150.0]), (25, 2))
    index = GridIndex.build(boxes)
    si, bi = index.query_segments(a, b)
    found = set(zip(si.tolist(), bi.tolist()))
    assert _brute_pairs(boxes, a, b) <= found
    assert len(found) == len(si)  # each pair once


def test_empty_index_and_empty_query():
    index = GridIndex.build(np.zeros((0, 4)))
    si, bi = index.query_segments(np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]]))
    assert len(si) == 0 and len(bi) == 0
    index = GridIndex.build(np.array([[0.0, 0.0, 1.0, 1.0]]))
    assert len(index.query_segments(np.zeros((0, 2)), np.zeros((0, 2)))[0]) == 0


def test_world_with_index_matches_all_pairs(monkeypatch):
    city = random_city(np.random.default_rng(3), 300, clearance=Clearance(4.0, 2.0))
    rng = np.random.default_rng(4)
    a = np.column_stack([rng.uniform(0, 2000, (3000, 2)), rng.uniform(0, 300, 3000)])
    b = a + np.column_stack([rng.normal(0, 80, (3000, 2)), rng.normal(0, 20, 3000)])
    with_index = city.segments_blocked(a, b)
    assert "piece_index" in city._cache or "cyl_index" in city._cache
    monkeypatch.setattr(world_mod, "INDEX_MIN_OBJECTS", 10**9)
    plain = World(city.obstacles, city.clearance, city.area_m)
    assert np.array_equal(with_index, plain.segments_blocked(a, b))
    assert 0 < with_index.sum() < len(a)


def test_penetration_is_zero_exactly_where_free():
    city = random_city(np.random.default_rng(5), 60)
    rng = np.random.default_rng(6)
    a = np.column_stack([rng.uniform(0, 2000, (400, 2)), rng.uniform(0, 300, 400)])
    b = a + np.column_stack([rng.normal(0, 200, (400, 2)), rng.normal(0, 30, 400)])
    blocked = city.segments_blocked(a, b)
    inside = city.segments_penetration_m(a, b)
    assert np.all(inside[~blocked] == 0)
    assert np.all(inside[blocked] > 0)
    assert np.all(inside <= np.linalg.norm(b - a, axis=1) * 3 + 1e-9)
    # Independent check on a few blocked segments: shapely sees a hit.
    for i in np.nonzero(blocked)[0][:5]:
        assert collisions(city, np.stack([a[i], b[i]]), spacing_m=0.05, tolerance_m=0.0)


def test_penetration_of_a_segment_through_a_cylinder():
    from pso_mission.model.world import Cylinder

    world = World.of([Cylinder((0.0, 0.0), 10.0, 100.0)])
    inside = world.segments_penetration_m(np.array([[-50.0, 0.0, 50.0]]), np.array([[50.0, 0.0, 50.0]]))
    assert np.isclose(inside[0], 20.0)
    # climbing out over the top halfway through the disc
    inside = world.segments_penetration_m(np.array([[-10.0, 0.0, 90.0]]), np.array([[10.0, 0.0, 110.0]]))
    assert np.isclose(inside[0], np.hypot(10.0, 10.0))
