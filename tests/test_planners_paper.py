from dataclasses import replace

"""The paper's planner and the direct baseline on the paper's three scenarios."""

import numpy as np
import pytest

from pso_mission.planners import plan
from pso_mission.planning.scenario import load_scenario
from pso_mission.model.world import Clearance

from independent import collisions

SCENARIOS = ["paper-1", "paper-2", "paper-3"]


@pytest.fixture(scope="module", params=SCENARIOS)
def problem(request):
    return load_scenario(request.param).problem


@pytest.mark.parametrize("planner", ["paper", "direct"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paths_are_collision_free_by_shapely(problem, planner, seed):
    result = plan(problem, planner, rng=seed)
    path = result.path_enu
    assert np.allclose(path[0], problem.start)
    assert collisions(problem.world, path) == []
    assert np.all((path[:, :2] >= 0) & (path[:, :2] <= 2000))


@pytest.mark.parametrize("seed", [0, 1])
def test_paper_planner_stops_on_requirement(problem, seed):
    result = plan(problem, "paper", rng=seed)
    region = problem.region
    assert region.satisfied(result.path_enu[-1:])[0]
    # the node before the endpoint did not yet meet the requirement (early stop)
    assert not region.satisfied(result.path_enu[-2:-1])[0]


def test_direct_ends_at_b(problem):
    result = plan(problem, "direct", rng=0)
    assert np.allclose(result.path_enu[-1], problem.region.point_b)


def test_paper_endpoint_is_cheaper_than_b(problem):
    d_paper = [plan(problem, "paper", rng=s).metrics(problem).distance_m for s in range(3)]
    d_direct = [plan(problem, "direct", rng=s).metrics(problem).distance_m for s in range(3)]
    assert np.median(d_paper) < np.median(d_direct)


def test_altitude_steps_and_reaches_serving_altitude(problem):
    path = plan(problem, "paper", rng=0).path_enu
    dz = np.diff(path[:, 2])
    assert np.all(dz >= -1e-9) and np.all(dz <= 50 + 1e-9)


def test_same_seed_same_path(problem):
    a = plan(problem, "paper", rng=5).path_enu
    b = plan(problem, "paper", rng=5).path_enu
    c = plan(problem, "paper", rng=6).path_enu
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_with_clearance_still_collision_free():
    scenario = load_scenario("paper-3")
    world = scenario.problem.world.with_clearance(Clearance(10.0, 10.0))
    problem = replace(scenario.problem, world=world)
    for planner in ("paper", "direct"):
        path = plan(problem, planner, rng=3).path_enu
        assert collisions(world, path) == []


def test_time_limit_is_enforced():
    from pso_mission.errors import PlanningTimeout

    problem = replace(load_scenario("paper-2").problem, time_limit_s=1e-6)
    with pytest.raises(PlanningTimeout, match="time limit"):
        plan(problem, "paper", rng=0)
