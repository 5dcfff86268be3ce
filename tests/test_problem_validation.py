from dataclasses import replace

import numpy as np
import pytest

from pso_mission.errors import InfeasibleError, InputError
from pso_mission.planners import plan
from pso_mission.planning.scenario import load_scenario
from pso_mission.model.world import World


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("paper-2")


def test_start_inside_obstacle(scenario):
    problem = replace(scenario.problem, start_enu=(275.0, 575.0, 10.0))
    with pytest.raises(InputError, match="start_enu is inside obstacle"):
        plan(problem, "paper")


def test_user_inside_obstacle(scenario):
    problem = replace(scenario.problem, user_enu=(1700.0, 1600.0, 0.0))
    with pytest.raises(InputError, match="user_enu is inside obstacle 7: give"):
        plan(problem, "paper")


def test_unreachable_requirement(scenario):
    from pso_mission.model.endpoint import Requirement

    problem = replace(scenario.problem, requirement=Requirement("min_plos", 0.95))
    with pytest.raises(InfeasibleError, match="raise the altitude or relax"):
        plan(problem, "paper")


def test_a_user_whose_serving_region_cannot_reach_the_area_is_bad_input(scenario):
    """Like a start outside the area: not "infeasible". A user just outside, whose region reaches in, is fine."""
    world = World.of([], area_m=((0, 2000), (0, 2000)))
    low, high = scenario.problem.altitude_range_m
    reach_m = max(scenario.problem.region.radius_at(z) for z in np.linspace(low, high, 5))
    for user in [(2000.0 + reach_m + 1.0, 1000.0, 0.0), (1000.0, -reach_m - 50.0, 0.0)]:
        problem = replace(scenario.problem, user_enu=user, world=world)
        with pytest.raises(InputError, match=r"user_enu .* lies outside the planning area .*widen area_m") as info:
            plan(problem, "paper")
        assert info.value.field == "user_enu" and not isinstance(info.value, InfeasibleError)
    for user in [(2000.0, 0.0, 0.0), (1000.0, -0.5, 0.0), (2000.0 + 0.5 * reach_m, 1000.0, 0.0)]:
        replace(scenario.problem, user_enu=user, world=world).validate()


def test_user_beside_a_wall_within_the_uav_clearance_is_fine(scenario):
    from pso_mission.model.world import Clearance

    world = scenario.problem.world.with_clearance(Clearance(10.0, 10.0))
    # obstacle 7 spans x 1500..1900; the user stands 3 m east of its wall
    problem = replace(scenario.problem, world=world, user_enu=(1903.0, 1600.0, 0.0))
    problem.validate()


def test_serving_altitude_is_local_z_when_the_user_is_raised(scenario):
    """B sits at the serving altitude, whatever the user's own height (a rooftop user)."""
    import numpy as np

    problem = replace(scenario.problem, user_enu=(1950.0, 1950.0, 100.0), world=World.of([]))
    assert np.allclose(problem.region.point_b, [1950.0, 1950.0, 800.0])
    result = plan(problem, "direct", rng=0)
    assert np.allclose(result.path_enu[-1], [1950.0, 1950.0, 800.0])
    assert abs(problem.region.radius_at(800.0) - 700.0 / np.tan(np.radians(15 + (0.83 / 0.36) ** (1 / 0.21)))) < 1e-6
