"""The benchmark's reference solver: analytic cases, bounds, feasibility by shapely."""

from dataclasses import replace

import math

import numpy as np
import pytest

from pso_mission.planners.reference import reference_solution, shortest_path_2d
from pso_mission.planning.scenario import load_scenario
from pso_mission.model.world import Clearance, Cylinder, World, rectangle, square

from independent import collisions


def _around_circle(d, r):
    """Geodesic between two points at distance d on opposite sides of a disc of radius r."""
    return 2 * math.sqrt(d * d - r * r) + r * (math.pi - 2 * math.acos(r / d))


@pytest.mark.parametrize("clearance", [0.0, 5.0])
def test_wrapping_a_cylinder_matches_the_analytic_geodesic(clearance):
    world = World.of([Cylinder((100.0, 0.0), 30.0, 500.0)], Clearance(clearance, 0.0))
    r = 30.0 + clearance
    exact = _around_circle(100.0, r)
    hi, path = shortest_path_2d(world, (0.0, 0.0), (200.0, 0.0), 1e-6, 100.0, outer=True)
    lo, _ = shortest_path_2d(world, (0.0, 0.0), (200.0, 0.0), 1e-6, 100.0, outer=False)
    assert lo <= exact + 1e-6 <= hi + 2e-6
    assert (hi - lo) / exact < 2e-3
    path3 = np.column_stack([path, np.full(len(path), 100.0)])
    assert collisions(world, path3) == []
    assert not world.path_blocked(path3)


def test_square_corner_path_is_exact_and_disc_endpoint_is_nearest():
    world = World.of([square((100.0, 0.0), 20.0, 500.0)])
    # Goal disc of radius 30 around (200, 0): the optimum touches two corners.
    hi, path = shortest_path_2d(world, (0.0, 0.0), (200.0, 0.0), 30.0, 100.0)
    lo, _ = shortest_path_2d(world, (0.0, 0.0), (200.0, 0.0), 30.0, 100.0, outer=False)
    assert abs(hi - lo) < 1e-4
    assert np.isclose(np.hypot(*(path[-1] - [200.0, 0.0])), 30.0, atol=1e-6)
    # Brute force over disc points with the corner route: S -> (80, 20) -> (120, 20) -> e.
    angles = np.linspace(math.pi / 2, math.pi, 20001)
    e = np.column_stack([200 + 30 * np.cos(angles), 30 * np.sin(angles)])
    brute = np.hypot(80, 20) + 40 + np.hypot(*(e - [120.0, 20.0]).T)
    assert hi <= brute.min() + 1e-3


def test_low_obstacles_do_not_block_and_no_path_is_reported():
    low = World.of([square((100.0, 0.0), 20.0, 50.0)])
    assert np.isclose(shortest_path_2d(low, (0, 0), (200, 0), 10.0, 100.0)[0], 190.0)
    walls = World.of(
        [
            rectangle((0.0, 30.0), (80.0, 10.0), 500.0),
            rectangle((0.0, -30.0), (80.0, 10.0), 500.0),
            rectangle((30.0, 0.0), (10.0, 80.0), 500.0),
            rectangle((-30.0, 0.0), (10.0, 80.0), 500.0),
        ]
    )
    length, path = shortest_path_2d(walls, (0.0, 0.0), (300.0, 0.0), 10.0, 100.0)
    assert math.isinf(length) and path is None


@pytest.mark.parametrize("name", ["paper-1", "paper-2", "paper-3"])
@pytest.mark.parametrize("clearance", [0.0, 10.0])
def test_paper_references_are_feasible_and_bracketed(name, clearance):
    scenario = load_scenario(name)
    problem = replace(scenario.problem, world=scenario.problem.world.with_clearance(Clearance(clearance, clearance)))
    ref = reference_solution(problem)
    assert ref.feasible
    assert ref.lower_m <= ref.upper_m + 1e-6
    assert collisions(problem.world, ref.path_enu) == []
    assert problem.region.satisfied(ref.path_enu[-1:])[0]
    length = np.linalg.norm(np.diff(ref.path_enu, axis=0), axis=1).sum()
    assert np.isclose(length, ref.upper_m)
    # No path can beat the straight line into the region.
    straight = np.linalg.norm(problem.region.nearest_point(problem.start, problem.altitude_m) - problem.start)
    assert ref.lower_m >= straight - 1e-6
    if ref.exact:
        assert (ref.upper_m - ref.lower_m) / ref.upper_m < 1e-3


def test_size_guard_refuses_a_map_too_large_with_one_line():
    from pso_mission.model.citygen import random_city
    from pso_mission.errors import InputError

    world = random_city(np.random.default_rng(0), 300, keep_clear_m=[(50, 50, 30), (1950, 1950, 30)],
                        height_range_m=(500.0, 600.0), clearance=Clearance(5.0, 5.0))
    with pytest.raises(InputError) as info:
        shortest_path_2d(world, (50.0, 50.0), (1950.0, 1950.0), 50.0, 100.0)
    assert "at most" in str(info.value) and "\n" not in str(info.value)
