"""Path planners: ``plan(problem, planner, *, rng, options) -> PlanResult``.

Like ``scipy.optimize.minimize(..., method=...)``: one entry point, the planner chosen
by name (:data:`DEFAULT_PLANNER` when not given), one random source ``rng`` (a
``numpy.random.Generator`` or an int seed), planner options checked against the
planner's defaults. Every path is checked exactly (collision with the clearance, the
planning area, the climb limit) before it is returned.

Anytime: ``problem.time_limit_s`` bounds the whole call (validation, planning, the
check). A planner returns its best checked plan when the limit comes; the first checked
plan is always completed, so when even that one comes later the call returns it, with
``info["time_limit_overshoot_s"]`` and the message saying by how much (on the
benchmark's dense 100,000-building city a first plan takes about 0.6 s CPU).

Planners (each a function ``(problem, rng, options) -> PlanResult``):

- ``swarm`` (default): exact visibility-graph seed, whole-path swarm, taut refinement
  (:mod:`.swarm`, ``docs/planner-swarm.md``).
- ``paper``: the paper's node-by-node PSO, stopping at the first serving node (:mod:`.paper`).
- ``direct``: the same swarm flown on to B (the paper's conventional baseline).
"""

from __future__ import annotations

import time
from dataclasses import replace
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

#: The least planning time a planner is given when validation used up the time limit
#: (the limit itself when that is shorter).
MIN_PLANNER_BUDGET_S = 1e-3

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
    entered = time.perf_counter()
    problem.validate()
    limit = problem.time_limit_s
    # The time limit bounds this whole call: the planner gets what validation left of it.
    # (At least MIN_PLANNER_BUDGET_S, never more than the limit itself: a limit of 1 us given
    # 1 ms would let a fast run find a plan that a slow one cannot, a race, not a limit.)
    budgeted = problem if limit is None else replace(
        problem, time_limit_s=max(limit - (time.perf_counter() - entered), min(MIN_PLANNER_BUDGET_S, limit)))
    t0 = time.perf_counter()
    result = PLANNERS[planner](budgeted, generator, dict(options or {}))
    elapsed = time.perf_counter() - t0
    check_path(problem, result.path_enu)
    info, message = dict(result.info), result.message
    if limit is not None:
        # Anytime contract: the best checked plan by the limit; when even the first checked
        # plan came later, that plan is returned (never an unchecked one) and the overshoot said.
        over_s = time.perf_counter() - entered - limit
        if over_s > 0:
            info["time_limit_overshoot_s"] = round(over_s, 3)
            message += f" (the first checked plan took {over_s:.2f} s past the {limit:g} s time limit)"
    return PlanResult(
        path_enu=np.asarray(result.path_enu, dtype=float),
        planner=planner,
        success=result.success,
        message=message,
        nit=result.nit,
        nfev=result.nfev,
        seed=seed,
        planning_time_s=elapsed,
        info=info,
    )
