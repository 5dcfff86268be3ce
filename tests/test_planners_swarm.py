from dataclasses import replace

"""The whole-path swarm planner: feasibility (shapely), near-optimality, determinism."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pso_mission.model.citygen import random_city
from pso_mission.errors import InfeasibleError, InputError
from pso_mission.planners import plan, planner_names
from pso_mission.planners.base import PlanProblem
from pso_mission.planners.reference import reference_solution
from pso_mission.planning.scenario import load_scenario
from pso_mission.model.world import Clearance

from independent import collisions


def _problem(name, clearance=0.0, **overrides):
    scenario = load_scenario(name)
    world = scenario.problem.world.with_clearance(Clearance(clearance, clearance))
    return replace(scenario.problem, world=world, **overrides)


def test_registered():
    assert "swarm" in planner_names()


@pytest.mark.parametrize("name", ["paper-1", "paper-2", "paper-3"])
@pytest.mark.parametrize("clearance", [0.0, 10.0])
def test_paper_paths_are_feasible_and_near_the_reference(name, clearance):
    problem = _problem(name, clearance)
    result = plan(problem, "swarm", rng=0)
    path = result.path_enu
    assert np.allclose(path[0], problem.start)
    assert collisions(problem.world, path) == []
    assert problem.region.satisfied(path[-1:])[0]
    ref = reference_solution(problem)
    distance = result.metrics(problem).distance_m
    assert distance >= ref.lower_m - 1e-6
    assert distance <= ref.upper_m * 1.005


def test_same_seed_same_path():
    problem = _problem("paper-3")
    a = plan(problem, "swarm", rng=4).path_enu
    b = plan(problem, "swarm", rng=4).path_enu
    assert np.array_equal(a, b)


@pytest.mark.parametrize("limit_deg", [10.0, 25.0])
def test_climb_limit_holds_on_every_segment(limit_deg):
    problem = _problem("paper-3", climb_limit_deg=limit_deg)
    path = plan(problem, "swarm", rng=1).path_enu
    seg = np.diff(path, axis=0)
    angle = np.degrees(np.arctan2(np.abs(seg[:, 2]), np.hypot(seg[:, 0], seg[:, 1])))
    assert np.all(angle <= limit_deg + 1e-6)
    assert collisions(problem.world, path) == []
    assert np.isclose(path[-1, 2], 800.0)


def test_endpoint_altitude_searched_within_limits():
    problem = _problem("paper-1", altitude_limits_m=(600.0, 900.0))
    path = plan(problem, "swarm", rng=0, options={"n_iterations": 30}).path_enu
    assert 600.0 - 1e-9 <= path[-1, 2] <= 900.0 + 1e-9
    assert problem.region.satisfied(path[-1:])[0]
    assert collisions(problem.world, path) == []


def test_start_already_served():
    problem = _problem("paper-1", start_enu=(1900.0, 1900.0, 800.0))
    assert len(plan(problem, "swarm", rng=0).path_enu) == 1


def test_unknown_option_is_refused():
    with pytest.raises(InputError, match="n_particle"):
        plan(_problem("paper-1"), "swarm", rng=0, options={"n_particle": 3})


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_random_cities_feasible_or_clear_error(seed):
    rng = np.random.default_rng(seed)
    world = random_city(rng, 40, keep_clear_m=[(100, 100, 40), (1800, 1800, 40)], height_range_m=(50.0, 400.0))
    base = _problem("paper-1")
    problem = PlanProblem(
        world=world, start_enu=(100.0, 100.0, 200.0), user_enu=(1800.0, 1800.0, 0.0), channel=base.channel,
        requirement=base.requirement, altitude_m=200.0, energy=base.energy, speed_m_s=base.speed_m_s,
    )
    ref = reference_solution(problem)
    try:
        result = plan(problem, "swarm", rng=seed, options={"n_iterations": 30})
    except InfeasibleError:
        assert not ref.feasible
        return
    assert ref.feasible
    assert collisions(world, result.path_enu) == []
    assert result.metrics(problem).distance_m <= ref.upper_m * 1.02


def test_endpoint_stays_in_the_area_when_the_disc_crosses_its_edge():
    # The disc around (2200, 1000) reaches into the area only up to x = 2000, and the
    # radial point nearest the start lies outside it.
    problem = _problem("paper-1", start_enu=(1990.0, 100.0, 800.0), user_enu=(2200.0, 1000.0, 0.0))
    result = plan(problem, "swarm", rng=0)
    path = result.path_enu
    assert np.all(problem.world.points_in_area(path))
    assert problem.region.satisfied(path[-1:])[0]
    ref = reference_solution(problem)
    assert result.metrics(problem).distance_m <= ref.upper_m * 1.005


def test_dense_district_plan_feasible_by_shapely_and_no_longer_than_a_grid_route():
    """A dense map takes the local-graph branch; its path is checked independently."""
    from pso_mission.model import channel as ch
    from pso_mission.model.citygen import dense_district
    from pso_mission.model.endpoint import Requirement

    start, user = (20.0, 20.0, 10.0), (880.0, 860.0, 0.0)
    world = dense_district(np.random.default_rng(5), 400, 900.0, keep_clear_m=[(20, 20, 20), (880, 860, 20)],
                           clearance=Clearance(5.0, 5.0))
    problem = PlanProblem(world=world, start_enu=start, user_enu=user, channel=ch.preset("default"),
                          requirement=Requirement("min_plos", 0.75), altitude_m=60.0, climb_limit_deg=30.0,
                          serving_margin_m=3.0)
    result = plan(problem, "swarm", rng=0, options={"max_graph_nodes": 40})
    assert result.info["graph_exact"] is False
    path = result.path_enu
    assert collisions(world, path) == []
    assert problem.region.satisfied(path[-1:])[0]
    seg = np.diff(path, axis=0)
    assert np.all(np.abs(seg[:, 2]) <= np.hypot(seg[:, 0], seg[:, 1]) * math.tan(math.radians(30.0)) + 1e-6)
    # Never longer than the exactly feasible coarse grid route on the same map.
    from pso_mission.planners.swarm import _grid_route, _Setup

    grid = _grid_route(_Setup.of(problem))
    if grid is not None:
        assert result.metrics(problem).distance_m <= float(np.linalg.norm(np.diff(grid, axis=0), axis=1).sum())


def _walls_problem():
    """A flat flight of 2 km whose straight line crosses 20 posts, in an otherwise open
    map padded with 450 posts far off to the side: many hits on the line, a small corridor."""
    from pso_mission.model import channel as ch
    from pso_mission.model.endpoint import Requirement
    from pso_mission.model.world import Cylinder, World

    posts = [Cylinder((100.0 + 90.0 * k, 1.5 * (-1) ** k), 4.0, 100.0) for k in range(20)]
    rng = np.random.default_rng(3)
    far = [Cylinder((float(x), float(y)), 3.0, 100.0)
           for x, y in zip(rng.uniform(0, 2000, 450), rng.uniform(550, 950, 450))]
    world = World(tuple(posts + far), Clearance(5.0, 5.0), ((-100.0, 2100.0), (-1000.0, 1000.0)))
    return PlanProblem(world=world, start_enu=(0.0, 0.0, 60.0), user_enu=(2000.0, 0.0, 0.0),
                       channel=ch.preset("default"), requirement=Requirement("min_plos", 0.75), altitude_m=60.0,
                       serving_margin_m=3.0)


def test_many_obstacles_across_the_line_in_a_small_corridor_get_the_exact_graph():
    """Issue #16: the dense-map shortcut is decided by the corridor's size, not by crossings of
    the straight line (cd5eb19 sent a map like this one to the local graph)."""
    from pso_mission.planners.swarm import _corridor_obstacles, _Setup

    problem = _walls_problem()
    setup = _Setup.of(problem)
    # Independently (shapely): the posts on the line cross it, the padding lies far outside the corridor.
    from shapely.geometry import LineString, Point

    line = LineString([problem.start[:2], problem.user[:2]])
    crossing = [o for o in problem.world.obstacles if Point(o.center_m).distance(line) < o.radius_m + 5.0]
    assert len(crossing) == 20
    assert _corridor_obstacles(setup, 60.0) == 20
    result = plan(problem, "swarm", rng=0)
    assert result.info["graph_exact"] is True
    assert collisions(problem.world, result.path_enu) == []
    # The exact route: within 0.05 % of the lower bound among the inscribed polygons.
    assert result.info["gap"] <= 5e-4


def test_local_graph_edges_are_capped_where_corners_are_dense():
    """The local graph's work is nodes x neighbours: on a close grid of corners the legs are
    shortened so that a node has at most the cap within them (counted here by brute force)."""
    from scipy.spatial import cKDTree

    from pso_mission.planners.visgraph import _capped_edge_m

    xy = np.stack(np.meshgrid(np.arange(0.0, 600.0, 4.0), np.arange(0.0, 300.0, 4.0)), axis=-1).reshape(-1, 2)
    edge = _capped_edge_m(cKDTree(xy), 150.0, 100)
    assert edge < 150.0
    sample = xy[:: 97]
    within = np.hypot(*(sample[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) <= edge
    assert within.sum(axis=1).mean() - 1 <= 100
    sparse = xy[::50]  # 50 times fewer corners: the legs keep their length
    assert _capped_edge_m(cKDTree(sparse), 150.0, 100) == 150.0


def _small_district(time_limit_s=None):
    from pso_mission.model import channel as ch
    from pso_mission.model.citygen import dense_district
    from pso_mission.model.endpoint import Requirement

    world = dense_district(np.random.default_rng(5), 400, 900.0, keep_clear_m=[(20, 20, 20), (880, 860, 20)],
                           clearance=Clearance(5.0, 5.0))
    return PlanProblem(world=world, start_enu=(20.0, 20.0, 60.0), user_enu=(880.0, 860.0, 0.0),
                       channel=ch.preset("default"), requirement=Requirement("min_plos", 0.75), altitude_m=60.0,
                       serving_margin_m=3.0, time_limit_s=time_limit_s)


def test_time_limit_too_short_for_any_plan_returns_the_first_checked_one_and_says_by_how_much():
    """Anytime contract (issue #16): never an unchecked plan; when the first checked plan comes
    after the limit, it is returned, not successful, with the overshoot in the info and message."""
    problem = _small_district(time_limit_s=1e-4)
    result = plan(problem, "swarm", rng=0, options={"max_graph_nodes": 40})
    assert result.info["graph_exact"] is False  # the dense branch
    assert result.success is False and result.info["stopped_by_time_limit"] is True
    assert result.info["time_limit_overshoot_s"] > 0
    assert "past the 0.0001 s time limit" in result.message
    assert collisions(problem.world, result.path_enu) == []
    assert problem.region.satisfied(result.path_enu[-1:])[0]


def test_time_limit_that_does_not_bind_loses_nothing():
    unlimited = plan(_small_district(), "swarm", rng=0, options={"max_graph_nodes": 40})
    generous = plan(_small_district(time_limit_s=600.0), "swarm", rng=0, options={"max_graph_nodes": 40})
    assert generous.success and "time_limit_overshoot_s" not in generous.info
    length = [r.metrics(_small_district()).distance_m for r in (unlimited, generous)]
    assert length[1] <= length[0] + 1e-6
    assert collisions(_small_district().world, generous.path_enu) == []
