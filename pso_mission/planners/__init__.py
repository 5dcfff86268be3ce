"""Path planners: ``plan(problem, planner, *, rng, options) -> PlanResult``.

Like ``scipy.optimize.minimize(..., method=...)``: one entry point, the planner chosen
by name (:data:`DEFAULT_PLANNER` when not given), one random source ``rng`` (a
``numpy.random.Generator`` or an int seed), planner options checked against the
planner's defaults. Every path is checked exactly (collision with the clearance, the
planning area, the climb limit) before it is returned.

Planners (each a function ``(problem, rng, options) -> PlanResult``):

- ``swarm`` (default): exact visibility-graph seed, whole-path swarm, taut refinement
  (:mod:`.swarm`, ``docs/planner-swarm.md``).
- ``paper``: the paper's node-by-node PSO, stopping at the first serving node (:mod:`.paper`).
- ``direct``: the same swarm flown on to B (the paper's conventional baseline).
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import InputError
from .base import PlanProblem, PlanResult, check_path
from .paper import direct_planner, paper_planner
from .swarm import swarm_planner

__all__ = [
    "DEFAULT_PLANNER", "PLANNERS", "PlanProblem", "PlanResult", "plan", "planner_names", "register",
]

PlannerFn = Callable[[PlanProblem, np.random.Generator, Mapping[str, Any]], PlanResult]

#: The planner used when none is named (the CLI's ``--planner`` default too).
DEFAULT_PLANNER = "swarm"

PLANNERS: dict[str, PlannerFn] = {"swarm": swarm_planner, "paper": paper_planner, "direct": direct_planner}


def register(name: str, planner: PlannerFn | None = None):
    """Make ``planner`` available to :func:`plan` as ``name``; without ``planner``, a decorator."""
    if planner is None:
        def deco(fn: PlannerFn) -> PlannerFn:
            PLANNERS[name] = fn
            return fn

        return deco
    PLANNERS[name] = planner
    return planner


def planner_names() -> list[str]:
    """The registered planners' names, sorted."""
    return sorted(PLANNERS)


def plan(
    problem: PlanProblem,
    planner: str = DEFAULT_PLANNER,
    *,
    rng: np.random.Generator | int | None = None,
    options: Mapping[str, Any] | None = None,
) -> PlanResult:
    """Plan with the named planner, then check the path (collision, area, climb limit).

    rng: a ``numpy.random.Generator``, or an int seed (recorded in ``result.seed``);
    None means seed 0, so a plan is reproducible by default.
    Raises InputError (bad problem or option), InfeasibleError (no safe path), or
    PlanningTimeout (the time limit ran out before any checked path was found).
    """
    if planner not in PLANNERS:
        raise InputError(f"unknown planner {planner!r}: use one of {', '.join(planner_names())}")
    if rng is None or isinstance(rng, (int, np.integer)):
        seed = 0 if rng is None else int(rng)
        generator = np.random.default_rng(seed)
    elif isinstance(rng, np.random.Generator):
        seed, generator = None, rng
    else:
        raise InputError(f"rng must be a numpy.random.Generator or an int seed, not {type(rng).__name__}")
    problem.validate()
    t0 = time.perf_counter()
    result = PLANNERS[planner](problem, generator, dict(options or {}))
    elapsed = time.perf_counter() - t0
    check_path(problem, result.path_enu)
    return PlanResult(
        path_enu=np.asarray(result.path_enu, dtype=float),
        planner=planner,
        success=result.success,
        message=result.message,
        nit=result.nit,
        nfev=result.nfev,
        seed=seed,
        planning_time_s=elapsed,
        info=result.info,
    )
