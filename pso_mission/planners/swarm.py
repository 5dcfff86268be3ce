"""The default planner: a whole-path particle swarm, then a deterministic refinement.

Method. Each particle encodes a whole path, ``n_waypoints`` interior waypoints
(x, y, and z unless the problem is flat) plus the endpoint inside the serving region
(angle and radius fraction around B, and its altitude when ``altitude_limits_m`` is a
range). The cost of the whole swarm is evaluated at once with numpy: the energy of
docs/model.md §4 (:func:`pso_mission.model.energy.batch_energy_j`) plus penalties for the length
flown inside obstacles (``World.segments_penetration_m``, exact), for climbing steeper
than ``climb_limit_deg`` and for leaving the area, plus a constant that makes every
infeasible path lose against every feasible one. The swarm is split into
``n_swarms`` independent sub-swarms (global best per sub-swarm, inertia 0.9 -> 0.4,
c1 = c2 = 1.5, as in Shi & Eberhart 1998), so that several routes around the
obstacles survive to the refinement.

Refinement (deterministic, after the swarm, for the best feasible path of each
sub-swarm): (1) shortcut: jump to the farthest waypoint in free line of sight, and end
early wherever a straight leg reaches a free point of the serving disc; (2) subdivide
every segment and pull the path taut by a pattern search that moves each waypoint (and
the endpoint, inside the disc) to the position of lowest local energy among a ring of
candidate steps, accepting only positions whose two segments are free and within the
climb limit, halving a waypoint's step when none improves; (3) repeat with finer
tolerances. Every accepted path is feasible by the same exact test the final check
uses, so the result touches obstacles at most (never enters them).

Options (``options`` mapping):

================  =======  ==========================================================
option            default  meaning
================  =======  ==========================================================
n_particles       48       particles in total (split evenly over the sub-swarms)
n_swarms          4        independent sub-swarms (routes kept for the refinement)
n_iterations      60       swarm iterations (fewer if ``time_budget_s`` runs out)
n_waypoints       6        interior waypoints per particle
time_budget_s     None     wall-time budget for the whole plan (None: problem's
                           ``time_limit_s`` or unlimited); the swarm gets 60 %
refine_tol_m      0.002    final pattern-search step, metres
refine_rounds     3        subdivide-and-pull rounds
grid_seed         True     also refine a coarse 200 x 200 grid route (exactly feasible)
max_routes        3        routes refined (the cheapest after shortcutting, within 25 %)
objective         energy   what to minimise: ``energy`` (the paper's, from distance),
                           ``time`` (predicted flight time) or ``profile-energy``
                           (energy along the predicted speed profile); issue #17,
                           :func:`pso_mission.mavlink.flighttime.batch_time_s`;
                           the swarm and the refinement use that fast estimate, and
                           the final choice among the refined routes and the
                           shortest one is the full model's (the trajectory a
                           mission flies, :func:`~pso_mission.mavlink.flighttime.predict_flight`)
autopilot         px4      whose default limits the predicted objectives use
limits            None     a FlightLimits to use instead (``plan --connect``: the vehicle's)
================  =======  ==========================================================

Same seed and no binding time budget -> bit-identical path. When a time budget binds,
the number of iterations depends on the machine's speed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..model.energy import batch_energy_j
from ..errors import InfeasibleError, InputError, PlanningTimeout
from . import pso, terrain_routes, visgraph
from .base import PlanProblem, PlanResult, merge_options

__all__ = ["swarm_planner", "DEFAULTS"]

DEFAULTS: dict[str, Any] = {
    "n_particles": 48,
    "n_swarms": 4,
    "n_iterations": 60,
    "n_waypoints": 6,
    "time_budget_s": None,
    "refine_tol_m": 0.002,
    "refine_rounds": 3,
    "grid_seed": True,
    "max_routes": 3,
    "graph_seed": True,
    "swarm_with_seed": False,
    "n_circle": 32,
    "max_thresholds": 8,
    "max_graph_nodes": 800,
    "objective": "energy",
    "autopilot": "px4",
    "limits": None,
    "refine_seed": False,
}

# A dense map (the local graph only, no exact-graph attempt): more blocking obstacles in the
# route's corridor than this many per corner the exact lazy graph may hold (``max_graph_nodes``).
# The corridor is the ellipse (foci the start and B) of every path at most CORRIDOR_DETOUR
# longer than the shortest conceivable one: the size of the problem the exact graph faces,
# not how many obstacles one straight line happens to cross (a few walls across it in an
# open map are an easy exact problem; a street along it in a dense one is not). Calibrated:
# the benchmark's dense and sparse districts (10k, 100k) have 1,300-19,000 there and the
# exact graph never completes; a 30 m-grid district's 750 m flight has 65 and completes.
DENSE_CORRIDOR_PER_NODE = 0.5
CORRIDOR_DETOUR = 0.01
# The first local route on a dense map under a time limit: a quarter of the default
# pass's work (dense 10k: 0.07 s instead of 0.26 s CPU; 2-5 % longer before the next passes).
QUICK_LOCAL = {"corridor_m": 150.0, "edge_m": 100.0}  # (doubled, 1.5 times: the full pass's 300 m, 150 m)

# Routes whose shortcut energy is more than this times the best one's are not refined.
ROUTE_KEEP_RATIO = 1.25

_INFEASIBLE_COST = 1e9  # added to every infeasible path's cost: it always loses
_PENALTY_PER_M = 10.0  # energy units per metre of violation, on top of the constant


def _options(options: Mapping[str, Any]) -> dict[str, Any]:
    merged = merge_options("swarm", options, DEFAULTS)
    for key in ("n_particles", "n_swarms", "n_iterations", "n_waypoints", "refine_rounds"):
        if not (isinstance(merged[key], (int, np.integer)) and merged[key] >= (0 if key == "n_iterations" else 1)):
            raise InputError(f"swarm option {key}={merged[key]!r} must be a positive integer")
    from ..mavlink.flighttime import OBJECTIVES

    if merged["objective"] not in OBJECTIVES:
        raise InputError(f"swarm option objective={merged['objective']!r} is unknown: use one of {', '.join(OBJECTIVES)}")
    if merged["autopilot"] not in ("ardupilot", "px4"):
        raise InputError(f"swarm option autopilot={merged['autopilot']!r} is unknown: use ardupilot or px4")
    from ..mavlink.flighttime import FlightLimits

    if merged["limits"] is not None and not isinstance(merged["limits"], FlightLimits):
        raise InputError(f"swarm option limits={merged['limits']!r} must be a FlightLimits (or None: the autopilot's defaults)")
    if merged["n_particles"] < merged["n_swarms"]:
        raise InputError("swarm option n_particles must be at least n_swarms")
    return merged


@dataclass(frozen=True)
class _Setup:
    """Everything the cost and the refinement need, precomputed once."""

    problem: PlanProblem
    start: np.ndarray  # (3,)
    b_xy: np.ndarray  # (2,)
    end_alt_m: tuple[float, float]
    alt_grid_m: np.ndarray  # (g,) endpoint altitudes with known disc radii
    radius_grid_m: np.ndarray  # (g,) disc radius per altitude, -1 where empty
    z_range_m: tuple[float, float]  # waypoint altitude bounds
    area: tuple[float, float, float, float]  # xmin, xmax, ymin, ymax
    tan_climb: float  # inf without a climb limit
    flat: bool  # fixed altitude equal to the start's: plan in 2D
    objective: str = "energy"  # what energy_j minimises (see the options)
    limits: Any = None  # the flight-time model's limits for the predicted objectives

    @staticmethod
    def of(problem: PlanProblem, objective: str = "energy", autopilot: str = "px4", limits: Any = None) -> "_Setup":
        start = problem.start
        lo, hi = problem.altitude_range_m
        grid = np.array([lo]) if hi <= lo else np.linspace(lo, hi, 33)
        radius = np.array([problem.region.radius_at(float(z)) for z in grid])
        if problem.world.area_m is None:
            span = 4 * max(1.0, float(np.hypot(*(start[:2] - problem.user[:2]))))
            area = (start[0] - span, start[0] + span, start[1] - span, start[1] + span)
        else:
            (x0, x1), (y0, y1) = problem.world.area_m
            area = (x0, x1, y0, y1)
        tan_climb = math.inf if problem.climb_limit_deg >= 90 else math.tan(math.radians(problem.climb_limit_deg))
        z_top = max(start[2], hi)
        ground = terrain_routes.blocking_tops(problem.world)
        if ground is not None and float(ground.max()) > z_top:
            # Waypoints may climb over the terrain (over a ridge higher than both ends).
            z_top = float(ground.max()) + 1.0
        flat = hi <= lo and abs(start[2] - lo) < 1e-9 and z_top == max(start[2], hi)
        if objective == "energy":
            limits = None
        elif limits is None:
            from ..mavlink.flighttime import autopilot_defaults

            limits = autopilot_defaults(autopilot)
        return _Setup(
            problem, start, problem.user[:2].copy(), (lo, hi), grid, radius,
            (min(start[2], lo), z_top), area, tan_climb, flat, objective, limits,
        )

    def radius_m(self, alt_m: np.ndarray) -> np.ndarray:
        """Disc radius at each endpoint altitude ``(n,) -> (n,)``, shrunk by 1e-9 relative."""
        if len(self.alt_grid_m) == 1:
            return np.full(np.shape(alt_m), self.radius_grid_m[0] * (1 - 1e-9))
        return np.interp(alt_m, self.alt_grid_m, self.radius_grid_m) * (1 - 1e-9)

    def project_endpoint(self, points: np.ndarray) -> np.ndarray:
        """Nearest points of the serving region (disc per altitude) ``(..., 3) -> (..., 3)``."""
        z = np.clip(points[..., 2], *self.end_alt_m)
        radius = np.maximum(self.radius_m(z), 0.0)
        offset = points[..., :2] - self.b_xy
        dist = np.hypot(offset[..., 0], offset[..., 1])
        scale = np.where(dist > radius, radius / np.maximum(dist, 1e-12), 1.0)
        xy = self.b_xy + offset * scale[..., None]
        return np.concatenate([xy, z[..., None]], axis=-1)

    def clip(self, points: np.ndarray) -> np.ndarray:
        """Points clipped into the area and the waypoint altitude range ``(..., 3)``."""
        x0, x1, y0, y1 = self.area
        lo = np.array([x0, y0, self.z_range_m[0]])
        hi = np.array([x1, y1, self.z_range_m[1]])
        return np.clip(points, lo, hi)

    def climb_excess_m(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """How much each segment's climb exceeds the limit, metres ``(..., 3) -> (...)``."""
        if math.isinf(self.tan_climb):
            return np.zeros(a.shape[:-1])
        d = b - a
        return np.maximum(np.abs(d[..., 2]) - self.tan_climb * np.hypot(d[..., 0], d[..., 1]), 0.0)

    def in_area(self, points: np.ndarray) -> np.ndarray:
        """Whether points ``(n, 3)`` lie in the (convex, closed) planning area, ``(n,)``."""
        x0, x1, y0, y1 = self.area
        return (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)

    def segments_ok(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether segments ``(n, 3) -> (n, 3)`` are free, in the area and within the climb limit."""
        ok = (self.climb_excess_m(a, b) <= 0.0) & self.in_area(a) & self.in_area(b)
        if np.any(ok):
            idx = np.nonzero(ok)[0]
            ok[idx] = ~self.problem.world.segments_blocked(a[idx], b[idx])
        return ok

    def energy_j(self, paths: np.ndarray) -> np.ndarray:
        """The cost minimised: the paper's energy, or the predicted time / profile energy (option ``objective``)."""
        if self.objective == "time":
            from ..mavlink.flighttime import batch_time_s

            return batch_time_s(paths, self.limits, self.problem.speed_m_s)
        if self.objective == "profile-energy":
            from ..mavlink.flighttime import batch_profile_energy_j

            return batch_profile_energy_j(paths, self.limits, self.problem.speed_m_s)
        return batch_energy_j(paths, self.problem.energy)


# -- the swarm -----------------------------------------------------------------------


def _dims(setup: _Setup, n_waypoints: int) -> tuple[int, int]:
    """(coordinates per waypoint, endpoint parameters)."""
    per_wp = 2 if setup.flat else 3
    end = 3 if setup.end_alt_m[1] > setup.end_alt_m[0] else 2
    return per_wp, end


def _bounds(setup: _Setup, n_waypoints: int) -> tuple[np.ndarray, np.ndarray]:
    per_wp, n_end = _dims(setup, n_waypoints)
    x0, x1, y0, y1 = setup.area
    wp_lo = [x0, y0, setup.z_range_m[0]][:per_wp]
    wp_hi = [x1, y1, setup.z_range_m[1]][:per_wp]
    end_lo = [-math.pi, 0.0, setup.end_alt_m[0]][:n_end]
    end_hi = [math.pi, 1.0, setup.end_alt_m[1]][:n_end]
    return np.array(wp_lo * n_waypoints + end_lo), np.array(wp_hi * n_waypoints + end_hi)


def _decode(setup: _Setup, x: np.ndarray, n_waypoints: int) -> np.ndarray:
    """Particles ``(n, d)`` to paths ``(n, n_waypoints + 2, 3)``: start, waypoints, endpoint."""
    per_wp, n_end = _dims(setup, n_waypoints)
    n = len(x)
    wp = x[:, : per_wp * n_waypoints].reshape(n, n_waypoints, per_wp)
    if setup.flat:
        wp = np.concatenate([wp, np.full((n, n_waypoints, 1), setup.start[2])], axis=2)
    end = x[:, per_wp * n_waypoints :]
    z_end = end[:, 2] if n_end == 3 else np.full(n, setup.end_alt_m[0])
    radius = np.maximum(setup.radius_m(z_end), 0.0) * end[:, 1]
    end_pt = np.column_stack([setup.b_xy[0] + radius * np.cos(end[:, 0]), setup.b_xy[1] + radius * np.sin(end[:, 0]), z_end])
    start = np.broadcast_to(setup.start, (n, 1, 3))
    return np.concatenate([start, wp, end_pt[:, None, :]], axis=1)


def _violation_m(setup: _Setup, paths: np.ndarray) -> np.ndarray:
    """Total violation per path, metres: inside obstacles, over the climb limit, off the area."""
    n, k, _ = paths.shape
    a = paths[:, :-1].reshape(-1, 3)
    b = paths[:, 1:].reshape(-1, 3)
    inside = setup.problem.world.segments_penetration_m(a, b).reshape(n, k - 1).sum(axis=1)
    climb = setup.climb_excess_m(paths[:, :-1], paths[:, 1:]).sum(axis=1)
    x0, x1, y0, y1 = setup.area
    off = (
        np.maximum(x0 - paths[..., 0], 0) + np.maximum(paths[..., 0] - x1, 0)
        + np.maximum(y0 - paths[..., 1], 0) + np.maximum(paths[..., 1] - y1, 0)
    ).sum(axis=1)
    empty = np.where(setup.radius_m(paths[:, -1, 2]) < 0, 1000.0, 0.0)
    # A segment grazing an obstacle for less than a micrometre still counts.
    blocked = setup.problem.world.segments_blocked(a, b).reshape(n, k - 1).any(axis=1)
    return inside + climb + off + empty + np.where(blocked, 1e-3, 0.0)


def _cost(setup: _Setup, paths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cost (n,), feasible (n,)) for paths ``(n, k, 3)``."""
    violation = _violation_m(setup, paths)
    feasible = violation <= 0.0
    energy = setup.energy_j(paths)
    return np.where(feasible, energy, energy + _INFEASIBLE_COST + _PENALTY_PER_M * violation), feasible


def _initial_swarm(setup: _Setup, rng: np.random.Generator, n: int, n_waypoints: int) -> np.ndarray:
    """Diverse whole paths: start -> random via point -> endpoint, waypoints spread by length."""
    lo, hi = _bounds(setup, n_waypoints)
    per_wp, n_end = _dims(setup, n_waypoints)
    toward = math.atan2(setup.start[1] - setup.b_xy[1], setup.start[0] - setup.b_xy[0])
    angle = np.where(rng.uniform(size=n) < 0.5, toward + rng.normal(0.0, 0.4, n), rng.uniform(-math.pi, math.pi, n))
    angle = (angle + math.pi) % (2 * math.pi) - math.pi
    end = np.column_stack([angle, np.ones(n), rng.uniform(*setup.end_alt_m, n)])[:, :n_end]
    z_end = end[:, 2] if n_end == 3 else np.full(n, setup.end_alt_m[0])
    radius = np.maximum(setup.radius_m(z_end), 0.0)
    end_pt = np.column_stack([setup.b_xy + radius[:, None] * np.column_stack([np.cos(angle), np.sin(angle)]), z_end])
    x0, x1, y0, y1 = setup.area
    via = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), rng.uniform(*setup.z_range_m, n)])
    # Half the particles bend only a little around the straight line.
    mid = 0.5 * (setup.start + end_pt)
    near = rng.uniform(size=n) < 0.5
    spread = np.hypot(*(end_pt[:, :2] - setup.start[:2]).T)[:, None] * 0.25
    via[near, :2] = mid[near, :2] + rng.normal(0.0, 1.0, (int(near.sum()), 2)) * spread[near]
    via[0] = mid[0]
    legs = np.stack([np.broadcast_to(setup.start, (n, 3)), via, end_pt], axis=1)
    seg = np.linalg.norm(np.diff(legs, axis=1), axis=2)
    total = np.maximum(seg.sum(axis=1), 1e-9)
    s = np.linspace(0.0, 1.0, n_waypoints + 2)[1:-1][None, :] * total[:, None]
    first = s <= seg[:, :1]
    t1 = np.clip(s / np.maximum(seg[:, :1], 1e-9), 0, 1)
    t2 = np.clip((s - seg[:, :1]) / np.maximum(seg[:, 1:2], 1e-9), 0, 1)
    p1 = legs[:, :1] + t1[..., None] * (legs[:, 1:2] - legs[:, :1])
    p2 = legs[:, 1:2] + t2[..., None] * (legs[:, 2:3] - legs[:, 1:2])
    wp = np.where(first[..., None], p1, p2)
    # A straight climb from the start's altitude to the endpoint's, in 3D problems.
    if not setup.flat:
        ramp = setup.start[2] + (s / total[:, None]) * (z_end[:, None] - setup.start[2])
        wp[..., 2] = np.where(rng.uniform(size=(n, 1)) < 0.7, ramp, wp[..., 2])
    x = np.concatenate([wp[..., :per_wp].reshape(n, -1), end], axis=1)
    return np.clip(x, lo, hi)


@dataclass(frozen=True)
class _SwarmOutcome:
    paths: np.ndarray  # (n_swarms, k, 3) best path per sub-swarm
    feasible: np.ndarray  # (n_swarms,)
    nit: int
    nfev: int


def _run_swarm(setup: _Setup, rng: np.random.Generator, opt: Mapping[str, Any], deadline: float) -> _SwarmOutcome:
    n_swarms = int(opt["n_swarms"])
    m = int(opt["n_particles"]) // n_swarms
    n = m * n_swarms
    k = int(opt["n_waypoints"])
    lo, hi = _bounds(setup, k)
    v_max = 0.2 * (hi - lo)
    x = _initial_swarm(setup, rng, n, k)
    v = rng.uniform(-1.0, 1.0, x.shape) * v_max * 0.1
    cost, _ = _cost(setup, _decode(setup, x, k))
    swarm = pso.Swarm.start(x, v, cost, n_groups=n_swarms)
    nfev = n
    n_iter = int(opt["n_iterations"])
    nit = 0
    # The endpoint angle wraps around: the operators steer it the short way round.
    angle_dims = [_dims(setup, k)[0] * k]
    for it in range(n_iter):
        if time.perf_counter() > deadline:
            break
        nit += 1
        w = 0.9 - 0.5 * it / max(n_iter - 1, 1)
        v = pso.compute_velocity(swarm, rng, w=w, c1=1.5, c2=1.5, v_max=v_max, angle_dims=angle_dims)
        x = pso.compute_position(swarm, v, lo, hi, angle_dims)
        cost, _ = _cost(setup, _decode(setup, x, k))
        nfev += n
        swarm = swarm.moved(x, v, cost)
    g_idx = swarm.best_index()
    paths = _decode(setup, swarm.pbest_pos[g_idx], k)
    return _SwarmOutcome(paths, swarm.pbest_cost[g_idx] < _INFEASIBLE_COST, nit, nfev)


# -- exact and near-exact seeds from the visibility graph -----------------------------


@dataclass(frozen=True)
class _Seeds:
    paths: list  # feasible 3D paths (k, 3), cheapest first
    lower_m: float  # a proven lower bound on the shortest path's length (-inf: none)
    exact: bool  # paths[0] is the shortest path (up to the polygon tolerance)
    info: dict
    dense: bool = False  # routes from the local graph of a dense map (pulled straight already)


def _graph_seeds(setup: _Setup, opt: Mapping[str, Any], deadline: float) -> _Seeds:
    """Routes from the lazy visibility graph (:mod:`.visgraph`), each checked exactly.

    Flat problems: the shortest path among the obstacles that block the flight
    altitude (circumscribed polygons: feasible), and a lower bound (inscribed ones).
    3D: for the highest altitude ``z_hi`` and then for each lower top among the
    obstacles the route flies over, the 2D route among the obstacles taller than that
    threshold, lifted by the taut profile over the rest (the climb limit permitting).
    """
    problem = setup.problem
    n_circle = int(opt["n_circle"])
    z_end = setup.end_alt_m[0]
    start = setup.start
    # A dense map (many blocking buildings across the straight line): the exact lazy
    # graph cannot fit, only the local graph among octagons is tried (and the finer
    # polygons are never built).
    limit = DENSE_CORRIDOR_PER_NODE * int(opt["max_graph_nodes"])
    skip_exact = False
    if len(problem.world.obstacles) > limit:  # (fewer in all: never dense; the octagons are not built)
        z_block = z_end if setup.flat else setup.z_range_m[1]
        skip_exact = _corridor_obstacles(setup, z_block) > limit
    polys = _octagons(problem.world) if skip_exact or n_circle == 8 else visgraph.obstacle_polygons(
        problem.world, outer=True, n_circle=n_circle)
    blockers = visgraph.Blockers(polys)
    radius = float(setup.radius_m(np.array(z_end)))
    info: dict[str, Any] = {}
    if setup.flat:
        allowed = polys.top_m > z_end
        # The one route: whatever the deadline.
        # (On a dense map, with a time limit, a quick local route first, bettered while time remains.)
        route, exact = _route(setup, opt, blockers, radius, allowed, skip_exact=skip_exact, dense_deadline=deadline)
        info.update(graph_obstacles=route.n_active, graph_rounds=route.n_rounds, graph_exact=exact)
        if route.path_xy is None:
            return _Seeds([], -math.inf, False, info)
        path = np.column_stack([route.path_xy, np.full(len(route.path_xy), start[2])])
        if not _feasible(setup, path):
            return _Seeds([], -math.inf, False, info)
        if not exact:
            return _Seeds([path], -math.inf, False, info, dense=True)
        lower = -math.inf
        for sides in (n_circle, 8):
            inner = visgraph.obstacle_polygons(problem.world, outer=False, n_circle=sides)
            low = visgraph.shortest_route(
                visgraph.Blockers(inner), start[:2], setup.b_xy, radius, setup.area, allowed=inner.top_m > z_end,
                initial_active=route.active, max_nodes=int(opt["max_graph_nodes"]),
            )
            if low.complete:
                lower = low.length_m
                break
        return _Seeds([path], lower, True, info)
    z_hi = setup.z_range_m[1]
    n_b = len(polys)
    forced = np.zeros(n_b, dtype=bool)  # low obstacles the climb limit cannot clear
    paths, tried, lower, hint = [], 0, -math.inf, None
    # Terrain levels (None: no terrain to go round): over every cell first, then round
    # every rise above the flight's higher end (see terrain_routes).
    levels: list = [None]
    if problem.world.terrain is not None and z_hi > max(start[2], setup.end_alt_m[1]):
        levels.append(max(start[2], setup.end_alt_m[1]))
    for level in levels:
        level_polys = terrain_routes.with_terrain_boxes(polys, problem.world, level)
        level_blockers = blockers if level_polys is polys else visgraph.Blockers(level_polys)
        n_extra = len(level_polys) - n_b
        # Over the terrain, the buildings on it may be flown over too (the tallest gone round
        # first, as lower thresholds follow): cheap exact routes among few obstacles.
        threshold = math.inf if level is None and len(levels) > 1 else z_hi
        level_tried = 0
        hint = None  # another level's obstacles lie along another way
        # The first route is computed whatever the deadline: an anytime plan needs one.
        while (tried == 0 or time.perf_counter() < deadline) and level_tried < int(opt["max_thresholds"]):
            tried += 1
            level_tried += 1
            avoid = (level_polys.top_m > threshold) | np.concatenate([forced, np.ones(n_extra, dtype=bool)])
            start_hint = None if hint is None else np.concatenate([hint[:n_b], np.zeros(n_extra, dtype=bool)])
            # With terrain, once a route is at hand a dense map's local route (seconds and
            # a hundred MiB each) is not tried for the alternatives.
            route, exact = _route(setup, opt, level_blockers, radius, avoid, start_hint,
                                  deadline=deadline if paths else math.inf, terrain_level=level,
                                  dense=not (problem.world.terrain is not None and paths), skip_exact=skip_exact,
                                  dense_deadline=deadline)
            if route.path_xy is None:
                break
            hint = route.active
            if tried == 1:
                # (With terrain, a bound among the buildings alone says little and its
                # inscribed polygons cost as much memory as the rest of the seeds.)
                if exact and problem.world.terrain is None:
                    lower = _lower_bound_3d(setup, opt, float(np.max(setup.radius_m(setup.alt_grid_m))),
                                            route.active[:n_b])
                info.update(graph_obstacles=route.n_active, graph_rounds=route.n_rounds, graph_exact=exact)
            s_prof, z_prof, crossed, s_in, s_out = visgraph.skyline_profile(
                level_blockers, ~avoid, route.path_xy, start[2], z_end)
            total = float(s_prof[-1])
            # The terrain the route passes over lifts the profile too.
            t_in, t_out, t_top = terrain_routes.terrain_corners(problem.world, route.path_xy, min(start[2], z_end))
            if len(t_top):
                s_prof, z_prof = terrain_routes.upper_hull(np.concatenate([s_prof, t_in, t_out]),
                                                           np.concatenate([z_prof, t_top, t_top]))
                if z_prof[0] != start[2] or z_prof[-1] != z_end:
                    break  # the terrain rises above an end of this route: it cannot start or end there
            slopes = np.abs(np.diff(z_prof)) / np.maximum(np.diff(s_prof), 1e-12)
            if not np.any(slopes > setup.tan_climb * (1 - 1e-9)):
                path = visgraph.lift(route.path_xy, s_prof, z_prof)
                if _feasible(setup, path):
                    paths.append(path)
                    if not exact:
                        break  # a dense map: one good route, not a search over thresholds
            elif math.isfinite(setup.tan_climb):
                # Obstacles above the climb cone from the start or the descent cone into the
                # end cannot be flown over on this route: go round them and try again.
                cone = np.minimum(start[2] + s_in * setup.tan_climb, z_end + (total - s_out) * setup.tan_climb)
                steep = crossed[level_polys.top_m[crossed] >= cone]
                if level is None and not exact and len(levels) > 1:
                    break  # over the terrain among dense buildings: going round costs a dense route each time
                if len(steep) and not np.all(forced[steep]):  # (boxes are never flown over)
                    forced[steep] = True
                    continue
                t_cone = np.minimum(start[2] + t_in * setup.tan_climb, z_end + (total - t_out) * setup.tan_climb)
                if np.any(t_top >= t_cone):
                    break  # the terrain is too steep to climb over on this route
            if len(crossed) == 0:
                break
            # Every lower threshold avoids more obstacles, so its horizontal length is at
            # least this route's: once a path is as short as that bound, stop.
            bound = math.hypot(route.length_m, abs(z_end - start[2]))
            if paths and min(_length_m(p) for p in paths) <= bound * (1 + 1e-9):
                break
            # Next: also go round the tallest obstacle this route flew over.
            threshold = float(np.max(level_polys.top_m[crossed])) - 1e-9
    info.update(graph_thresholds=tried)
    paths.sort(key=lambda p: float(setup.energy_j(p)))
    return _Seeds(paths, lower, False, info, dense=not info.get("graph_exact", True))


def _corridor_obstacles(setup: _Setup, z_block_m: float) -> int:
    """How many obstacles blocking ``z_block_m`` reach into the route's corridor.

    The corridor: every point p with |p - start| + |p - B| <= (1 + CORRIDOR_DETOUR) (d - r) + r
    (d the straight distance to B, r the serving disc's radius), where a path at most that
    much longer than the shortest conceivable one can run. An obstacle counts when the
    disc around its bounding box's centre reaches in (a centre moved by h changes the sum
    by at most 2 h).
    """
    octagons = _octagons(setup.problem.world)
    box = octagons.bbox
    centre = 0.5 * (box[:, :2] + box[:, 2:])
    size = np.hypot(box[:, 2] - box[:, 0], box[:, 3] - box[:, 1])
    a, b = setup.start[:2], setup.b_xy
    r = max(float(setup.radius_m(np.array(setup.end_alt_m[0]))), 0.0)
    d = float(np.hypot(*(b - a)))
    reach = (1.0 + CORRIDOR_DETOUR) * max(d - r, 0.0) + r
    total = np.hypot(centre[:, 0] - a[0], centre[:, 1] - a[1]) + np.hypot(centre[:, 0] - b[0], centre[:, 1] - b[1])
    return int(np.count_nonzero((total <= reach + size) & (octagons.top_m > z_block_m)))


def _octagons(world):
    """The world's obstacles as circumscribed octagons, built once per world."""
    if "octagons" not in world._cache:  # the same for every route of this plan
        world._cache["octagons"] = visgraph.obstacle_polygons(world, outer=True, n_circle=8)
    return world._cache["octagons"]


def _route(setup: _Setup, opt: Mapping[str, Any], blockers, radius: float, allowed: np.ndarray, hint=None,
           deadline: float = math.inf, terrain_level: float | None = None, dense: bool = True,
           skip_exact: bool = False, dense_deadline: float = math.inf):
    """The exact lazy route, or on a dense map (too many obstacles near the route, or
    ``skip_exact``: too many in its corridor to try) the local-graph route among octagons
    pulled straight (not tried without ``dense``); (route, exact?).

    The local route is found whatever the time (an anytime plan needs one); with a finite
    ``dense_deadline`` a quick one first (a narrow corridor, short legs: about a quarter
    of the work), then the full two passes as long as the deadline allows, each one kept
    only when it is shorter."""
    start = setup.start
    world = setup.problem.world
    if not skip_exact:
        route = visgraph.shortest_route(
            blockers, start[:2], setup.b_xy, radius, setup.area, allowed=allowed, initial_active=hint,
            max_nodes=int(opt["max_graph_nodes"]), deadline=deadline,
        )
        if route.complete:
            return route, True
    # Octagons (corners cut at 22.5 degrees) have a quarter of the corners: the exact
    # lazy graph may still fit, warm-started with the obstacles found so far.
    coarse = terrain_routes.with_terrain_boxes(_octagons(world), world, terrain_level)
    coarse_blockers = blockers if coarse is blockers.polys else visgraph.Blockers(coarse)  # same polygon order
    n_active = n_rounds = 0
    if not skip_exact:
        octagons = visgraph.shortest_route(
            coarse_blockers, start[:2], setup.b_xy, radius, setup.area, allowed=allowed, initial_active=route.active,
            max_nodes=int(opt["max_graph_nodes"]), deadline=deadline, max_rounds=2,
        )
        if octagons.complete and octagons.path_xy is not None:
            return octagons, True
        n_active, n_rounds = octagons.n_active, octagons.n_rounds
    if not dense:
        return visgraph.Route(math.inf, None, n_active, n_rounds, None, complete=False), False
    # Dense map: the local graph among octagons.
    def local_graph(**kw):
        return visgraph.local_route(coarse_blockers, start[:2], setup.b_xy, radius, setup.area, allowed=allowed, **kw)

    def pulled(route, until):
        return _shortcut_2d(coarse_blockers, allowed, route.path_xy, deadline=until)

    flat = local = None
    if math.isfinite(dense_deadline):
        local = local_graph(**QUICK_LOCAL)
        if local.path_xy is not None:
            flat = pulled(local, dense_deadline)
    # (A quick route that took a second round, the corridor and legs grown to the full
    # pass's, is that pass already.)
    if flat is None or (time.perf_counter() < dense_deadline and local.n_rounds < 2):
        wide = local_graph(deadline=dense_deadline if flat is not None else math.inf)
        if wide.path_xy is not None:
            better = pulled(wide, dense_deadline if flat is not None else math.inf)
            if flat is None or _length_2d(better) < _length_2d(flat):
                flat, local = better, wide
        elif flat is None:
            return wide, False
    if time.perf_counter() < dense_deadline:
        # Second pass: a narrow corridor around that route, with legs twice as long.
        again = local_graph(edge_m=300.0, corridor_m=80.0, axis_xy=flat, deadline=dense_deadline,
                            max_neighbours=4 * visgraph.LOCAL_MAX_NEIGHBOURS)
        if again.path_xy is not None:
            better = pulled(again, dense_deadline)
            if _length_2d(better) < _length_2d(flat):
                flat = better
    return visgraph.Route(_length_2d(flat), flat, local.n_active, local.n_rounds, None, complete=False), False


def _length_2d(path_xy: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path_xy, axis=0).T).sum())


def _shortcut_2d(blockers, allowed: np.ndarray, path_xy: np.ndarray, reach: int = 8, rounds: int = 3,
                 deadline: float = math.inf) -> np.ndarray:
    """The shortest chain of free legs between vertices of a 2D route, ``(k, 2) -> (k', 2)``.

    Every pair (i, j) with j - i <= ``reach`` is tested at once (exact), then the
    shortest path over those legs (a DAG) is taken; repeated ``rounds`` times, so legs
    can skip up to reach**rounds vertices. No further round once ``deadline``
    (``time.perf_counter()``) has passed (every round's chain is free).
    """
    path = np.asarray(path_xy, dtype=float)
    for _ in range(rounds):
        n = len(path)
        if n < 3 or time.perf_counter() > deadline:
            break
        i, d = np.meshgrid(np.arange(n), np.arange(1, reach + 1), indexing="ij")
        i, j = i.ravel(), (i + d).ravel()
        keep = j < n
        i, j = i[keep], j[keep]
        free = (j == i + 1) | ~blockers.blocked(path[i], path[j], allowed)
        i, j = i[free], j[free]
        w = np.maximum(np.hypot(*(path[j] - path[i]).T), 1e-12)
        graph = csr_matrix((w, (i, j)), shape=(n, n))
        _, pred = dijkstra(graph, directed=True, indices=0, return_predecessors=True)
        chain = [n - 1]
        while chain[-1] != 0:
            chain.append(int(pred[chain[-1]]))
        shorter = path[chain[::-1]]
        if len(shorter) == n:
            break
        path = shorter
    return path


def _lower_bound_3d(setup: _Setup, opt: Mapping[str, Any], radius: float, hint: np.ndarray | None) -> float:
    """A proven lower bound on any path's length inside the waypoint altitude range.

    No path flies above ``z_hi``, so its ground track avoids every obstacle taller than
    that: at least the 2D shortest route among their inscribed polygons, L. It climbs
    and descends at least V = (z_hi - z_start) + (z_hi - z_end) only if it reaches
    z_hi, so we use V = |z_end - z_start|, and with a climb limit its ground track is at
    least V / tan(limit): LB = hypot(max(L, V / tan), V).
    """
    problem = setup.problem
    inner = visgraph.obstacle_polygons(problem.world, outer=False, n_circle=int(opt["n_circle"]))
    z_hi = setup.z_range_m[1]
    allowed = inner.top_m > z_hi
    # The inner polygons are in the same order as the outer ones: the hint carries over.
    route = visgraph.shortest_route(
        visgraph.Blockers(inner), setup.start[:2], setup.b_xy, radius, setup.area,
        allowed=allowed, initial_active=hint if hint is not None and len(hint) == len(inner) else None,
        max_nodes=int(opt["max_graph_nodes"]),
    )
    if not route.complete:
        return -math.inf
    vertical = float(np.min(np.abs(np.asarray(setup.end_alt_m) - setup.start[2]))) if not (
        setup.end_alt_m[0] <= setup.start[2] <= setup.end_alt_m[1]) else 0.0
    horizontal = max(route.length_m, vertical / setup.tan_climb if math.isfinite(setup.tan_climb) else 0.0)
    return math.hypot(horizontal, vertical)


# -- a coarse grid route, one more candidate for the refinement -----------------------


def _grid_route(setup: _Setup, cells: int = 200) -> np.ndarray | None:
    """A feasible route on a ``cells`` x ``cells`` 8-connected grid, or None.

    A cell is free when its centre is clear of every obstacle grown by the cell's half
    diagonal, so the whole cell is free and so is every move between neighbouring free
    cells: the route is feasible exactly, not just at its vertices. In 3D the route
    avoids every obstacle that blocks the lowest altitude flown and climbs on a straight
    ramp; it is dropped when the ramp breaks the climb limit.
    """
    problem = setup.problem
    world = problem.world
    x0, x1, y0, y1 = setup.area
    h = max(x1 - x0, y1 - y0) / cells
    nx, ny = int(math.ceil((x1 - x0) / h)), int(math.ceil((y1 - y0) / h))
    gx = x0 + h * (np.arange(nx) + 0.5)
    gy = y0 + h * (np.arange(ny) + 0.5)
    cx, cy = np.meshgrid(gx, gy, indexing="ij")
    z_low = setup.z_range_m[0]
    grown = world.with_clearance(type(world.clearance)(world.clearance.horizontal_m + h * 0.7072, world.clearance.vertical_m))
    centres = np.column_stack([cx.ravel(), cy.ravel(), np.full(cx.size, z_low)])
    free = ~grown.points_blocked(centres)
    offset = np.hypot(cx.ravel() - setup.b_xy[0], cy.ravel() - setup.b_xy[1])
    z_end = setup.end_alt_m[0]
    goal = free & (offset <= max(setup.radius_m(np.array(z_end)).item(), 0.0) - h)
    if not np.any(goal):
        return None
    index = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, weights = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        j_lo, j_hi = (0, ny - dy) if dy >= 0 else (-dy, ny)
        a = index[: nx - dx, j_lo:j_hi].ravel()
        b = index[dx:, j_lo + dy : j_hi + dy].ravel()
        ok = free[a] & free[b]
        length = h * math.hypot(dx, dy)
        rows += [a[ok], b[ok]]
        cols += [b[ok], a[ok]]
        weights += [np.full(int(ok.sum()), length)] * 2
    start = setup.start
    # Link the start to the free cells around it by exact straight legs.
    si, sj = int((start[0] - x0) // h), int((start[1] - y0) // h)
    near = [(i, j) for i in range(si - 2, si + 3) for j in range(sj - 2, sj + 3) if 0 <= i < nx and 0 <= j < ny]
    near_idx = np.array([index[i, j] for i, j in near])
    near_idx = near_idx[free[near_idx]]
    if len(near_idx) == 0:
        return None
    leg_ok = setup.segments_ok(np.repeat(start[None], len(near_idx), axis=0), centres[near_idx] * [1, 1, 0] + [0, 0, start[2]])
    near_idx = near_idx[leg_ok]
    if len(near_idx) == 0:
        return None
    s_node = nx * ny
    rows.append(np.full(len(near_idx), s_node))
    cols.append(near_idx)
    weights.append(np.hypot(*(centres[near_idx, :2] - start[:2]).T))
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    graph = csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(s_node + 1,) * 2)
    dist, pred = dijkstra(graph, directed=True, indices=s_node, return_predecessors=True)
    goal_dist = np.where(goal, dist[:-1], np.inf)
    end = int(np.argmin(goal_dist))
    if not np.isfinite(goal_dist[end]):
        return None
    chain = [end]
    while chain[-1] != s_node:
        chain.append(int(pred[chain[-1]]))
    xy = np.vstack([start[:2], centres[chain[-2::-1], :2]])
    seg = np.hypot(*np.diff(xy, axis=0).T)
    frac = np.concatenate([[0.0], np.cumsum(seg)]) / max(seg.sum(), 1e-9)
    z = start[2] + frac * (z_end - start[2])
    route = np.column_stack([xy, z])
    return route if _feasible(setup, route) else None


# -- the refinement ------------------------------------------------------------------


def _unit_directions(flat: bool) -> np.ndarray:
    """Fixed candidate step directions: 24 in the plane, or 24 + 2 x 12 + 2 in 3D."""
    ring = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
    dirs = [np.column_stack([np.cos(ring), np.sin(ring), np.zeros(24)])]
    if not flat:
        tilt = np.linspace(0.0, 2 * math.pi, 12, endpoint=False)
        for elev in (-0.6, 0.6):
            dirs.append(np.column_stack([np.cos(tilt) * math.cos(elev), np.sin(tilt) * math.cos(elev), np.full(12, math.sin(elev))]))
        dirs.append(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    return np.concatenate(dirs)


def _padded(path: np.ndarray) -> np.ndarray:
    """The path with its first and last points doubled twice: every point has a 5-window."""
    return np.concatenate([path[:1], path[:1], path, path[-1:], path[-1:]])


def _pull(setup: _Setup, path: np.ndarray, tol_m: float, deadline: float, max_sweeps: int = 400) -> tuple[np.ndarray, int]:
    """Pattern search pulling each waypoint (and the endpoint) to lower local energy.

    Waypoints are updated in three interleaved classes (index mod 3), so the 5-point
    energy windows of points updated together never share a moving point.
    """
    path = path.copy()
    n = len(path)
    if n < 2:
        return path, 0
    dirs = _unit_directions(setup.flat)
    seg_len = np.linalg.norm(np.diff(path, axis=0), axis=1)
    step = np.full(n, 0.0)
    step[1:] = 0.25 * np.minimum(seg_len, np.concatenate([seg_len[1:], seg_len[-1:]]))
    step = np.clip(step, 10 * tol_m, 50.0)
    step[0] = 0.0
    nfev = 0
    scales = np.array([1.0, 0.25])
    for _ in range(max_sweeps):
        if np.all(step[1:] < tol_m) or time.perf_counter() > deadline:
            break
        for colour in range(3):
            idx = np.array([i for i in range(1, n) if i % 3 == colour and step[i] >= tol_m], dtype=int)
            if len(idx) == 0:
                continue
            p = path[idx]
            prev, nxt = path[idx - 1], path[np.minimum(idx + 1, n - 1)]
            grad = _unit((p - prev)) + np.where((idx == n - 1)[:, None], 0.0, _unit(p - nxt))
            descent = -_unit(grad)
            if setup.flat:
                descent[:, 2] = 0.0
            cand_dirs = np.concatenate([np.broadcast_to(dirs, (len(idx),) + dirs.shape), descent[:, None, :]], axis=1)
            offsets = (step[idx, None, None, None] * scales[None, :, None, None]) * cand_dirs[:, None, :, :]
            cand = p[:, None, None, :] + offsets
            cand = cand.reshape(len(idx), -1, 3)
            cand = setup.clip(cand)
            is_end = idx == n - 1
            if np.any(is_end):
                cand[is_end] = setup.project_endpoint(cand[is_end])
            c = cand.shape[1]
            # Local energy: the 5-window around each point, padded path indices +2.
            padded = _padded(path)
            windows = np.stack([padded[idx + j] for j in range(5)], axis=1)  # (m, 5, 3)
            current_e = setup.energy_j(windows)
            cand_windows = np.repeat(windows[:, None], c, axis=1)
            cand_windows[:, :, 2] = cand
            if np.any(is_end):
                # The endpoint's padding copies move with it.
                cand_windows[is_end, :, 3] = cand[is_end]
                cand_windows[is_end, :, 4] = cand[is_end]
            cand_e = setup.energy_j(cand_windows)
            nfev += cand_e.size
            improving = cand_e < current_e[:, None] - 1e-12
            ok = np.zeros_like(improving)
            mi, ci = np.nonzero(improving)
            if len(mi):
                # Both segments of every improving candidate in one exact test.
                inner = ~is_end[mi]
                seg_a = np.concatenate([prev[mi], cand[mi[inner], ci[inner]]])
                seg_b = np.concatenate([cand[mi, ci], nxt[mi[inner]]])
                seg_ok = setup.segments_ok(seg_a, seg_b)
                both = seg_ok[: len(mi)].copy()
                both[inner] &= seg_ok[len(mi) :]
                ok[mi, ci] = both
            score = np.where(ok, cand_e, np.inf)
            best = np.argmin(score, axis=1)
            moved = np.isfinite(score[np.arange(len(idx)), best])
            path[idx[moved]] = cand[np.arange(len(idx))[moved], best[moved]]
            step[idx[moved]] = np.minimum(step[idx[moved]] * 1.5, 50.0)
            step[idx[~moved]] *= 0.5
    return path, nfev


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(norm > 1e-12, v / np.where(norm > 1e-12, norm, 1.0), 0.0)


def _shortcut(setup: _Setup, path: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight shortcuts, kept only where they lower the energy."""
    out = [path[0]]
    i = 0
    n = len(path)
    while i < n - 1:
        js = np.arange(n - 1, i + 1, -1)
        ok = setup.segments_ok(np.repeat(path[i][None], len(js), axis=0), path[js]) if len(js) else np.zeros(0, bool)
        j = int(js[np.argmax(ok)]) if np.any(ok) else i + 1
        out.append(path[j])
        i = j
    short = np.array(out)
    return short if setup.energy_j(short) <= setup.energy_j(path) else path


def _end_early(setup: _Setup, path: np.ndarray) -> np.ndarray:
    """End at the first vertex whose straight leg into the serving disc is free, if cheaper."""
    best, best_e = path, float(setup.energy_j(path))
    target = setup.project_endpoint(np.column_stack([path[:, :2], np.full(len(path), path[-1, 2])]))
    ok = setup.segments_ok(path, target)
    for i in np.nonzero(ok)[0]:
        candidate = np.concatenate([path[: i + 1], target[i : i + 1]])
        if np.allclose(candidate[-1], candidate[-2]):
            candidate = candidate[:-1]
        if len(candidate) < 2:
            continue
        e = float(setup.energy_j(candidate))
        if e < best_e - 1e-9:
            best, best_e = candidate, e
    return best


def _subdivide(path: np.ndarray, min_len_m: float = 1.0) -> np.ndarray:
    """Insert the midpoint of every segment longer than ``min_len_m``."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        if np.linalg.norm(b - a) > min_len_m:
            out.append(0.5 * (a + b))
        out.append(b)
    return np.array(out)


def _refine(setup: _Setup, path: np.ndarray, opt: Mapping[str, Any], deadline: float, rounds: int) -> tuple[np.ndarray, int]:
    path = _end_early(setup, _shortcut(setup, path))
    final_tol = float(opt["refine_tol_m"])
    tols = np.geomspace(1.0, final_tol, rounds) if rounds > 1 else np.array([final_tol])
    nfev = 0
    for tol in tols:
        path, used = _pull(setup, _subdivide(path), float(tol), deadline)
        nfev += used
        path = _end_early(setup, _shortcut(setup, path))
    return path, nfev


def _feasible(setup: _Setup, path: np.ndarray) -> bool:
    if len(path) < 2:
        return True
    return bool(np.all(setup.segments_ok(path[:-1], path[1:])) and np.all(setup.problem.world.points_in_area(path)))


def _length_m(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def _model_choice(setup: _Setup, paths: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """(the path, its cost) of ``paths`` with the least predicted time or profile energy by the full model.

    Each is judged as a mission flies it: the trajectory built from it (take-off, climb
    ramp, corners; :func:`~pso_mission.planning.trajectory.build_trajectory`) and the
    flight predicted along it with the setup's limits (issue #17).
    """
    from ..mavlink.flighttime import predict_flight
    from ..planning.trajectory import TrajectoryOptions, build_trajectory

    problem = setup.problem
    best, best_cost = paths[0], math.inf
    seen: list[np.ndarray] = []
    for path in paths:
        if (any(p.shape == path.shape and np.allclose(p, path) for p in seen) or not _feasible(setup, path)
                or not problem.region.satisfied(path[-1:])[0]):
            continue
        seen.append(path)
        flown = build_trajectory(path, problem.world, TrajectoryOptions(climb_limit_deg=problem.climb_limit_deg)).path_enu
        p = predict_flight(flown, setup.limits, speed_m_s=problem.speed_m_s)
        cost = p.time_to_serving_s if setup.objective == "time" else p.energy_j
        if cost < best_cost:
            best, best_cost = path, cost
    return best, float(best_cost)


def swarm_planner(problem: PlanProblem, rng: np.random.Generator, options: Mapping[str, Any]) -> PlanResult:
    """Visibility-graph seed, whole-path swarm, taut-path refinement (see module docstring)."""
    opt = _options(options)
    t0 = time.perf_counter()
    budget = opt["time_budget_s"] if opt["time_budget_s"] is not None else problem.time_limit_s
    deadline = t0 + float(budget) if budget is not None else math.inf
    setup = _Setup.of(problem, opt["objective"], opt["autopilot"], opt["limits"])
    if problem.region.satisfied(problem.start[None])[0]:
        return PlanResult(problem.start[None].copy(), "swarm", True, "the start already meets the requirement")
    seeds = _graph_seeds(setup, opt, deadline) if opt["graph_seed"] else _Seeds([], -math.inf, False, {})
    info: dict[str, Any] = {"graph_routes": len(seeds.paths), **seeds.info}
    energy = problem.energy
    length_only = energy.e1_j == 0 and energy.e2_j_per_m == 0 and setup.objective == "energy"
    if seeds.exact and length_only and setup.end_alt_m[0] == setup.end_alt_m[1]:
        # Energy is proportional to length: the shortest path is the optimum.
        best = seeds.paths[0]
        length = _length_m(best)
        gap = (length - seeds.lower_m) / seeds.lower_m if seeds.lower_m > 0 else 0.0
        info.update(lower_bound_m=seeds.lower_m, gap=gap)
        return PlanResult(
            best, "swarm", True,
            f"shortest path (visibility graph), {100 * gap:.4f} % above the lower bound {seeds.lower_m:.2f} m",
            info=info,
        )
    nit = nfev = 0
    candidates = list(seeds.paths)
    run_swarm = not candidates or opt["swarm_with_seed"]
    if run_swarm and time.perf_counter() < deadline:
        swarm_deadline = t0 + 0.6 * (deadline - t0) if math.isfinite(deadline) else math.inf
        outcome = _run_swarm(setup, rng, opt, swarm_deadline)
        nit, nfev = outcome.nit, outcome.nfev
        order = np.argsort(setup.energy_j(outcome.paths) + np.where(outcome.feasible, 0.0, _INFEASIBLE_COST))
        candidates += [outcome.paths[i] for i in order if outcome.feasible[i]]
    grid = _grid_route(setup) if opt["grid_seed"] and not seeds.paths and time.perf_counter() < deadline else None
    if grid is not None:
        candidates.append(grid)
    info.update(grid_route=grid is not None)
    if not candidates:
        if time.perf_counter() > deadline:
            raise PlanningTimeout(f"no feasible path within the {budget:g} s budget: raise the time limit")
        raise InfeasibleError(
            f"no feasible path found by the visibility graph, the swarm or the grid ({nit} iterations): "
            "the serving region may be unreachable; lower the clearance or check the obstacles"
        )
    if length_only and seeds.paths and len(seeds.paths[0]) == 2 and setup.end_alt_m[0] == setup.end_alt_m[1]:
        # A straight leg from the start to the nearest free point of the disc: nothing to refine.
        return PlanResult(seeds.paths[0], "swarm", True, "straight leg into the serving region", info=info)
    if seeds.dense and seeds.paths and not run_swarm:
        # A dense map: the local-graph route is pulled straight and checked; the
        # pattern search would cost seconds per kilometre for a fraction of a metre.
        best = seeds.paths[0]
        how = f"local visibility graph of a dense map ({info.get('graph_obstacles')} obstacles near the route), pulled straight"
        if time.perf_counter() > deadline:
            info.update(stopped_by_time_limit=True)
            return PlanResult(best, "swarm", False, f"time limit reached: the best checked plan so far ({how})", info=info)
        return PlanResult(best, "swarm", True, how, info=info)
    # Anytime: from here on the best checked path so far is always at hand.
    seeds_only = seeds.paths and not run_swarm and length_only and not opt["refine_seed"]
    # Graph routes are taut already (shortcuts cannot shorten them).
    shortened = candidates if seeds_only else [_end_early(setup, _shortcut(setup, path)) for path in candidates]
    energies = np.array([float(setup.energy_j(p)) for p in shortened])
    best = shortened[int(np.argmin(energies))]
    keep = np.argsort(energies)[: 1 if seeds.paths and not run_swarm else int(opt["max_routes"])]
    keep = [i for i in keep if energies[i] <= ROUTE_KEEP_RATIO * energies.min()]
    if seeds_only:
        # Energy is length only and the graph routes are taut with taut profiles: the
        # pull would trade ~100 ms for a few hundredths of a per cent in 3D.
        keep = []
    coarse = []
    for i in keep:
        if time.perf_counter() > deadline:
            break
        refined, used = _refine(setup, shortened[i], {**opt, "refine_tol_m": 0.5}, deadline, 1)
        nfev += used
        if _feasible(setup, refined):
            coarse.append(refined)
    coarse.sort(key=lambda p: float(setup.energy_j(p)))
    if coarse and float(setup.energy_j(coarse[0])) < float(setup.energy_j(best)):
        best = coarse[0]
    if time.perf_counter() < deadline and run_swarm:
        # A graph seed is taut already: the coarse pull above weighs turning and climbing energy.
        fine, used = _refine(setup, best, opt, deadline, int(opt["refine_rounds"]))
        nfev += used
        if _feasible(setup, fine) and float(setup.energy_j(fine)) <= float(setup.energy_j(best)):
            best = fine
    if setup.objective != "energy":
        # The fast estimate ranks roughly: the full model picks among the refined routes and the
        # shortest (the paper objective's choice), so the predicted objective is never worse by the model.
        shortest = [min(shortened, key=_length_m)] + ([seeds.paths[0]] if seeds.paths else [])
        best, info["model_cost"] = _model_choice(setup, [best, *coarse, *shortest])
    # The disc radius is shrunk by 1e-9 relative, so rounding cannot put the endpoint outside.
    if not problem.region.satisfied(best[-1:])[0]:
        raise InfeasibleError("the swarm's endpoint misses the serving region: report this as a bug")
    stopped = time.perf_counter() > deadline
    info.update(routes_feasible=len(candidates), routes_refined=len(keep), stopped_by_time_limit=stopped)
    how = f"{len(candidates)} routes ({len(seeds.paths)} from the visibility graph), {nit} swarm iterations"
    if math.isfinite(seeds.lower_m) and seeds.lower_m > 0:
        gap = (_length_m(best) - seeds.lower_m) / seeds.lower_m
        info.update(lower_bound_m=seeds.lower_m, gap=gap)
        how += f"; {100 * gap:.3f} % above the lower bound {seeds.lower_m:.1f} m"
    if stopped:
        return PlanResult(best, "swarm", False, f"time limit reached: the best checked plan so far ({how})",
                          nit=nit, nfev=nfev, info=info)
    verb = "refined the best of" if keep else "kept the shortest of"
    return PlanResult(best, "swarm", True, f"{verb} {how}", nit=nit, nfev=nfev, info=info)
