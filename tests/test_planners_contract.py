"""The planner contract: one random source, a meaningful result, one default, no import circle."""

import ast
import inspect
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import pso_mission.planners as planners
from pso_mission.errors import PlanningTimeout
from pso_mission.planners import DEFAULT_PLANNER, plan
from pso_mission.planners import pso
from pso_mission.planning.scenario import load_scenario
from pso_mission.model.world import Clearance

from independent import collisions


def _problem(name="paper-1", clearance=0.0, **overrides):
    scenario = load_scenario(name)
    return replace(scenario.problem, world=scenario.problem.world.with_clearance(Clearance(clearance, clearance)), **overrides)


def test_one_random_source_int_seed_recorded_generator_not():
    assert "seed" not in inspect.signature(plan).parameters
    problem = _problem()
    assert plan(problem, rng=7).seed == 7
    assert plan(problem, rng=np.random.default_rng(7)).seed is None
    with pytest.raises(TypeError):
        plan(problem, rng=1, seed=1)


def test_default_planner_is_named_once_and_used():
    from pso_mission.cli.plan import DEFAULT_PLANNER as cli_default

    assert cli_default is DEFAULT_PLANNER
    assert plan(_problem()).planner == DEFAULT_PLANNER


def test_no_import_circle_between_base_and_the_planners():
    """Every planners module imports only modules below it; base imports no planner."""
    root = Path(planners.__file__).parent
    imports = {}
    for path in root.glob("*.py"):
        tree = ast.parse(path.read_text())
        names = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                if node.module:
                    names.add(node.module.split(".")[0])
                else:
                    names.update(alias.name for alias in node.names)
        imports[path.stem] = names - {path.stem}
    assert imports["base"] == set()
    seen, stack = set(), []

    def visit(module):
        assert module not in stack, f"import circle: {stack + [module]}"
        if module in seen:
            return
        stack.append(module)
        for dep in imports.get(module, ()):
            visit(dep)
        stack.pop()
        seen.add(module)

    for module in imports:
        visit(module)


def test_exact_plan_reports_success_and_its_gap():
    problem = _problem("paper-1", 10.0)
    result = plan(problem, rng=0)
    assert result.success
    assert 0.0 <= result.info["gap"] < 1e-3
    assert result.info["lower_bound_m"] <= result.metrics(problem).distance_m
    assert collisions(problem.world, result.path_enu) == []


def test_time_limit_returns_a_checked_plan_marked_unfinished():
    problem = _problem("paper-3", 10.0, time_limit_s=1e-6)
    result = plan(problem, rng=0)
    assert not result.success and "time limit" in result.message
    assert collisions(problem.world, result.path_enu) == []
    assert problem.region.satisfied(result.path_enu[-1:])[0]


def test_time_limit_without_any_plan_raises_timeout():
    problem = _problem("paper-3", 10.0, time_limit_s=1e-6)
    with pytest.raises(PlanningTimeout):
        plan(problem, rng=0, options={"graph_seed": False})


# -- the shared PSO operators ------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    n_groups=st.integers(1, 3),
    per_group=st.integers(1, 5),
    d=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
)
def test_operators_are_pure_and_keep_their_bounds(n_groups, per_group, d, seed):
    rng = np.random.default_rng(seed)
    n = n_groups * per_group
    x = rng.uniform(-5, 5, (n, d))
    swarm = pso.Swarm.start(x, rng.uniform(-1, 1, (n, d)), rng.uniform(size=n), n_groups=n_groups)
    before = [a.copy() for a in (swarm.position, swarm.velocity, swarm.pbest_pos, swarm.pbest_cost)]
    v = pso.compute_velocity(swarm, rng, w=0.7, c1=1.5, c2=1.5, v_max=0.5, angle_dims=[0])
    x2 = pso.compute_position(swarm, v, np.full(d, -1.0), np.full(d, 1.0), angle_dims=[0])
    cost = rng.uniform(size=n)
    moved = swarm.moved(x2, v, cost)
    for a, b in zip(before, (swarm.position, swarm.velocity, swarm.pbest_pos, swarm.pbest_cost)):
        assert np.array_equal(a, b)  # nothing mutated
    assert v.shape == x.shape and np.all(np.abs(v) <= 0.5)
    assert np.all((x2 >= -1.0) & (x2 <= 1.0))
    assert np.all(moved.pbest_cost == np.minimum(swarm.pbest_cost, cost))
    # The group best is the group's lowest personal best.
    best = moved.best_index()
    for g in range(n_groups):
        group = slice(g * per_group, (g + 1) * per_group)
        assert moved.pbest_cost[best[g]] == moved.pbest_cost[group].min()
    assert np.array_equal(pso.global_best(moved)[0], moved.pbest_pos[best[0]])
