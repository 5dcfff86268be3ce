"""The lazy visibility graph: feasible by shapely, bracketing the reference's shortest path."""

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from pso_mission.model.citygen import random_city
from pso_mission.planners import visgraph
from pso_mission.planners.reference import shortest_path_2d
from pso_mission.model.world import Clearance, Cylinder, World

from independent import collisions


def _route(world, start, b, radius, alt, outer, n_circle=32):
    polys = visgraph.obstacle_polygons(world, outer=outer, n_circle=n_circle)
    (x0, x1), (y0, y1) = world.area_m
    return visgraph.shortest_route(
        visgraph.Blockers(polys), np.array(start), np.array(b), radius, (x0, x1, y0, y1), allowed=polys.top_m > alt
    )


def test_around_one_cylinder_matches_the_geodesic():
    world = World.of([Cylinder((100.0, 0.0), 30.0, 500.0)], Clearance(5.0, 0.0), ((-50.0, 250.0), (-100.0, 100.0)))
    r, d = 35.0, 100.0
    exact = 2 * math.sqrt(d * d - r * r) + r * (math.pi - 2 * math.acos(r / d))
    hi = _route(world, (0.0, 0.0), (200.0, 0.0), 1e-6, 100.0, True)
    lo = _route(world, (0.0, 0.0), (200.0, 0.0), 1e-6, 100.0, False)
    assert lo.length_m <= exact <= hi.length_m
    assert (hi.length_m - lo.length_m) / exact < 3e-3


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(0, 25), clearance=st.sampled_from([0.0, 5.0]))
def test_random_maps_feasible_and_within_the_reference_bracket(seed, n, clearance):
    rng = np.random.default_rng(seed)
    start, user = (60.0, 60.0), tuple(rng.uniform(1200, 1900, 2))
    world = random_city(rng, n, keep_clear_m=[(*start, 40.0), (*user, 40.0)], height_range_m=(50.0, 400.0),
                        clearance=Clearance(clearance, clearance))
    radius, alt = float(rng.uniform(20, 120)), 200.0
    hi = _route(world, start, user, radius, alt, True)
    lo = _route(world, start, user, radius, alt, False)
    ref_hi, _ = shortest_path_2d(world, start, user, radius, alt, outer=True)
    ref_lo, _ = shortest_path_2d(world, start, user, radius, alt, outer=False)
    assert math.isfinite(hi.length_m) == math.isfinite(ref_hi)
    if not math.isfinite(hi.length_m):
        return
    path = np.column_stack([hi.path_xy, np.full(len(hi.path_xy), alt)])
    assert collisions(world, path) == []
    assert not world.path_blocked(path)
    assert np.hypot(*(hi.path_xy[-1] - np.array(user))) <= radius
    assert lo.length_m <= ref_hi + 1e-6 and hi.length_m >= ref_lo - 1e-6
    assert hi.length_m <= ref_hi * 1.003 + 1e-6
    # Lazy: never more obstacles in the graph than the map has.
    assert hi.n_active <= len(world.obstacles) * 8


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 25))
def test_bounded_lower_bound_brackets_the_reference_and_grows_with_rounds(seed, n):
    """Inscribed polygons pruned by a feasible incumbent: the bound never exceeds the
    shapely reference's shortest feasible path, and a bound cut short after one round
    never exceeds the finished one."""
    rng = np.random.default_rng(seed)
    start, user = (60.0, 60.0), tuple(rng.uniform(1200, 1900, 2))
    world = random_city(rng, n, keep_clear_m=[(*start, 40.0), (*user, 40.0)], height_range_m=(50.0, 400.0),
                        clearance=Clearance(5.0, 5.0))
    radius, alt = float(rng.uniform(20, 120)), 200.0
    ref_hi, ref_path = shortest_path_2d(world, start, user, radius, alt, outer=True)
    ref_lo, _ = shortest_path_2d(world, start, user, radius, alt, outer=False)
    if not math.isfinite(ref_hi):
        return
    inner = visgraph.obstacle_polygons(world, outer=False, n_circle=32)
    args = (visgraph.Blockers(inner), np.array(start), np.array(user), radius, (0.0, 2000.0, 0.0, 2000.0))
    full = visgraph.bounded_route(*args, allowed=inner.top_m > alt, upper_m=ref_hi)
    once = visgraph.bounded_route(*args, allowed=inner.top_m > alt, upper_m=ref_hi, max_rounds=1)
    assert full.complete
    assert once.length_m <= full.length_m + 1e-6 <= ref_hi + 2e-6
    # Exact among the inscribed polygons: the reference's inscribed shortest path (same polygons up to n-gon phase).
    assert abs(full.length_m - ref_lo) <= 3e-3 * ref_lo
