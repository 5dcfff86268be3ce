"""The paper's node-by-node modified PSO (Algorithms 1–3) and the "direct" baseline.

Reference: "Autonomous UAV Path Planning using Modified PSO for UAV-Assisted Wireless
Networks" (see docs/model.md §5). For each next path node a swarm searches (x, y) within
``step_m`` of the current node, minimising the distance to the goal B; a candidate
inside an obstacle (or whose leg from the current node is blocked) is never accepted
as the global best. The altitude rises by ``climb_step_m`` per node until the serving
altitude. The ``paper`` planner stops as soon as the global best meets the
requirement (that node is the endpoint D); ``direct`` flies on to B.

Parameters the paper does not give, and our choices:

================  =======  ============================================================
option            default  why
================  =======  ============================================================
n_particles (M)   30       enough to cover a 100 m disc; the paper's Table 6 runs use 30
n_iterations (K)  40       the swarm has converged on the disc edge by then
step_m            100      one node per 100 m: ~25 nodes across the 2 km map, as in Figs 4–6
climb_step_m      50       reaches 800 m in 16 nodes (1.6 km), inside the map
w, c1, c2         0.72, 2  Table 3
v_max             step_m   the paper's 1000 m is half the map; per node the disc is the space
min_step_frac     0.25     a node must move at least 25 m: no standing still, no cycles
max_nodes         400      then the planner reports that it is stuck
================  =======  ============================================================
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping

import numpy as np

from ..errors import InfeasibleError, PlanningTimeout
from . import pso
from .base import PlanProblem, PlanResult, merge_options

__all__ = ["paper_planner", "direct_planner", "DEFAULTS"]

DEFAULTS: dict[str, float] = {
    "n_particles": 30,
    "n_iterations": 40,
    "step_m": 100.0,
    "climb_step_m": 50.0,
    "w": 0.72,
    "c1": 2.0,
    "c2": 2.0,
    "min_step_frac": 0.25,
    "max_nodes": 400,
}


def _next_altitudes(problem: PlanProblem, current: np.ndarray, xy: np.ndarray, climb_step_m: float) -> np.ndarray:
    """Altitude of a candidate next node: one climb step nearer the serving altitude, ``(n,)``."""
    target_z = problem.altitude_m
    horizontal = np.hypot(xy[:, 0] - current[0], xy[:, 1] - current[1])
    step = np.full(len(xy), climb_step_m)
    if problem.climb_limit_deg < 90:
        step = np.minimum(step, horizontal * math.tan(math.radians(problem.climb_limit_deg)))
    delta = np.clip(target_z - current[2], -step, step)
    return current[2] + delta


def _run(problem: PlanProblem, rng: np.random.Generator, options: Mapping[str, Any], early_stop: bool, name: str) -> PlanResult:
    opt = merge_options("paper", options, DEFAULTS)
    world, region = problem.world, problem.region
    goal = region.point_b
    m = int(opt["n_particles"])
    step_m = float(opt["step_m"])
    v_max = step_m
    min_step = float(opt["min_step_frac"]) * step_m
    nodes = [problem.start.copy()]
    nfev = 0
    nit = 0

    def fitness(current: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = _next_altitudes(problem, current, xy, float(opt["climb_step_m"]))
        points = np.column_stack([xy, z])
        f = np.linalg.norm(points - goal, axis=1)
        moved = np.hypot(xy[:, 0] - current[0], xy[:, 1] - current[1])
        visited = np.array(nodes)[:, :2]
        near_visited = np.min(np.linalg.norm(xy[:, None, :] - visited[None, :, :], axis=2), axis=1) < min_step
        bad = (
            near_visited
            | (moved < min_step)
            | world.points_blocked(points)
            | ~world.points_in_area(points)
            | world.segments_blocked(np.repeat(current[None, :], len(points), axis=0), points)
        )
        return np.where(bad, np.inf, f), points

    if early_stop and region.satisfied(nodes[0])[0]:
        return PlanResult(np.array(nodes), name, True, "the start already meets the requirement")

    deadline = None if problem.time_limit_s is None else time.perf_counter() + problem.time_limit_s
    while len(nodes) <= int(opt["max_nodes"]):
        if deadline is not None and time.perf_counter() > deadline:
            raise PlanningTimeout(
                f"{name} planner hit the {problem.time_limit_s:g} s time limit after {len(nodes)} nodes: "
                "raise --time-limit or use the swarm planner"
            )
        current = nodes[-1]
        # Direct: the last leg goes straight to B once it is within one step and clear.
        if not early_stop and np.hypot(*(goal[:2] - current[:2])) <= step_m:
            climb_ok = problem.climb_limit_deg >= 90 or abs(goal[2] - current[2]) <= np.hypot(
                *(goal[:2] - current[:2])
            ) * math.tan(math.radians(problem.climb_limit_deg)) + 1e-9
            if climb_ok and not world.segments_blocked(current[None, :], goal[None, :])[0]:
                nodes.append(goal.copy())
                return PlanResult(np.array(nodes), name, True, "reached B", nit=nit, nfev=nfev)

        radius = step_m * np.sqrt(rng.uniform(0.0, 1.0, m))
        angle = rng.uniform(0.0, 2 * np.pi, m)
        x = current[:2] + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
        v = rng.uniform(-v_max, v_max, (m, 2)) * 0.1
        f, points = fitness(current, x)
        nfev += m
        swarm = pso.Swarm.start(x, v, f)
        best_pt = points[int(np.argmin(f))]
        reached = False
        for _ in range(int(opt["n_iterations"])):
            nit += 1
            v = pso.compute_velocity(swarm, rng, w=opt["w"], c1=opt["c1"], c2=opt["c2"], v_max=v_max)
            x = pso.compute_position(swarm, v)
            # A node lies within one step of the current node.
            offset = x - current[:2]
            dist = np.hypot(offset[:, 0], offset[:, 1])
            x = np.where((dist > step_m)[:, None], current[:2] + offset * (step_m / np.maximum(dist, 1e-12))[:, None], x)
            f, points = fitness(current, x)
            nfev += m
            improved = f < swarm.pbest_cost[swarm.best_index()[0]]
            swarm = swarm.moved(x, v, f)
            if np.any(improved):
                best_pt = points[int(np.argmin(np.where(improved, f, np.inf)))]
                if early_stop and region.satisfied(best_pt)[0]:
                    reached = True
                    break
        gbest_f = float(swarm.pbest_cost[swarm.best_index()[0]])
        gbest_pt = best_pt
        if not math.isfinite(gbest_f):
            raise InfeasibleError(
                f"{name} planner is stuck at node {len(nodes)} ({current[0]:.0f}, {current[1]:.0f}, {current[2]:.0f}) m: "
                "no safe next node; try another seed, a lower clearance or the swarm planner"
            )
        nodes.append(gbest_pt)
        if reached or (early_stop and region.satisfied(gbest_pt)[0]):
            return PlanResult(np.array(nodes), name, True, "endpoint meets the requirement", nit=nit, nfev=nfev)
    raise InfeasibleError(
        f"{name} planner gave up after {int(opt['max_nodes'])} nodes without reaching the serving region: "
        "try the swarm planner"
    )


def paper_planner(problem: PlanProblem, rng: np.random.Generator, options: Mapping[str, Any]) -> PlanResult:
    """Node-by-node PSO that stops at the first node meeting the requirement (docs/model.md §5)."""
    return _run(problem, rng, options, early_stop=True, name="paper")


def direct_planner(problem: PlanProblem, rng: np.random.Generator, options: Mapping[str, Any]) -> PlanResult:
    """The conventional planner: the same swarm, goal B, no early stop."""
    return _run(problem, rng, options, early_stop=False, name="direct")
