"""What every planner shares: the contract's problem and result types, the path check, the options merge.

Planners import this module; the registry and :func:`pso_mission.planners.plan` live
in the package (``planners/__init__.py``), which imports the planners: one direction.
:class:`PlanProblem` and :class:`PlanResult` are defined in :mod:`pso_mission.planning.contract`.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..planning.contract import PlanProblem, PlanResult
from ..errors import InfeasibleError, InputError

__all__ = ["PlanProblem", "PlanResult", "check_path", "merge_options"]


def merge_options(planner: str, options: Mapping[str, Any], defaults: Mapping[str, Any]) -> dict[str, Any]:
    """``defaults`` updated by ``options``; an unknown option name is an InputError listing the valid ones."""
    unknown = set(options) - set(defaults)
    if unknown:
        raise InputError(f"unknown {planner}-planner option(s) {sorted(unknown)}: valid are {sorted(defaults)}")
    return {**defaults, **options}


def check_path(problem: PlanProblem, path_enu: np.ndarray) -> None:
    """Refuse a path that collides, leaves the area, or climbs too steeply."""
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(path)):
        raise InfeasibleError("the planner returned a path with non-finite coordinates")
    if problem.world.path_blocked(path):
        hits = problem.world.blocking_obstacles(path)
        raise InfeasibleError(f"the planned path runs into obstacle(s) {hits}: no safe path was found")
    if not np.all(problem.world.points_in_area(path)):
        raise InfeasibleError("the planned path leaves the planning area")
    if problem.climb_limit_deg < 90 and len(path) > 1:
        seg = np.diff(path, axis=0)
        horizontal = np.hypot(seg[:, 0], seg[:, 1])
        limit = math.tan(math.radians(problem.climb_limit_deg))
        if np.any(np.abs(seg[:, 2]) > horizontal * limit + 1e-6):
            raise InfeasibleError(f"the planned path climbs steeper than {problem.climb_limit_deg:g} degrees")
