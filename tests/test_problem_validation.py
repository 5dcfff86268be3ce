import pytest

from pso_mission.errors import InfeasibleError, InputError
from pso_mission.planners import plan, problem_from_scenario
from pso_mission.scenario import load_scenario
from pso_mission.world import World


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("paper-2")


def test_start_inside_obstacle(scenario):
    problem = problem_from_scenario(scenario, start_enu=(275.0, 575.0, 10.0))
    with pytest.raises(InputError, match="start point is inside an obstacle"):
        plan(problem, "paper")


def test_user_inside_obstacle(scenario):
    problem = problem_from_scenario(scenario, user_enu=(1700.0, 1600.0, 0.0))
    with pytest.raises(InputError, match="user position is inside obstacle 7"):
        plan(problem, "paper")


def test_unreachable_requirement(scenario):
    from pso_mission.endpoint import Requirement

    problem = problem_from_scenario(scenario, requirement=Requirement("min_plos", 0.95))
    with pytest.raises(InfeasibleError, match="raise the altitude or relax"):
        plan(problem, "paper")


def test_region_outside_area(scenario):
    problem = problem_from_scenario(
        scenario, user_enu=(3000.0, 3000.0, 0.0), world=World.of([], area_m=((0, 2000), (0, 2000)))
    )
    with pytest.raises(InfeasibleError, match="outside"):
        plan(problem, "paper")
