"""Path planners. Each takes a :class:`PlanProblem` and returns a :class:`PlanResult`.

``plan(problem, planner=NAME, rng=..., options=...)`` dispatches by name and checks
the returned path against the world before handing it back.
"""

from .base import PLANNERS, PlanProblem, PlanResult, plan, planner_names, problem_from_scenario, register

__all__ = ["PLANNERS", "PlanProblem", "PlanResult", "plan", "planner_names", "problem_from_scenario", "register"]
