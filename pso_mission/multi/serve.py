"""Serve several users with one UAV: at one hover point for all, or in turn.

- :func:`common_hover_point`: the cheapest point that serves every user at once, the
  exact nearest point of the intersection of their serving discs
  (:mod:`pso_mission.multi.discs`). When the intersection is empty at the serving
  altitude, the altitude within ``altitude_limits_m`` is searched: every altitude on a
  0.5 m grid is tested exactly, the cheapest feasible one (3-D distance from the start
  to its nearest common point) is kept and, when it is the edge of the feasible range,
  refined by bisection to 1 cm. The choice says why.
- :func:`plan_tour`: one serving point per user, order and points chosen together
  (:mod:`pso_mission.multi.tour`), each leg collision-free (:mod:`pso_mission.multi.legs`),
  a hold at each user, then optionally back above home (``then="rtl"``) or land at the
  last point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping

import numpy as np

from ..model import channel as ch
from ..model.endpoint import Requirement, ServingRegion
from ..model.energy import PathMetrics, path_metrics
from ..errors import InfeasibleError, InputError
from ..planning.contract import PlanProblem
from ..planning.trajectory import TrajectoryOptions, build_trajectory, corner_radii, smooth_leg
from ..model.world import World
from .discs import nearest_point_of_discs
from .legs import plan_leg, straight_leg_ok
from .tour import TourProblem, TourResult, optimise_points, polish, solve_tour
from .users import GroundUser, hold_times_s

__all__ = ["ServeProblem", "HoverChoice", "common_hover_point", "TourPlan", "UserService", "plan_tour", "route_path",
           "tour_corner_radii", "leg_room_m"]

ALTITUDE_STEP_M = 0.5
_FREE_SAMPLES = 4096
_PROBLEM_FIELDS = frozenset(f.name for f in fields(PlanProblem))


@dataclass(frozen=True)
class ServeProblem:
    """Several users to serve from one start: the plan contract's problem and how to serve them.

    problem: a :class:`~pso_mission.planning.contract.PlanProblem` whose ``users`` are the
    ground users (local ENU; the first at ``user_enu``); a user without its own
    requirement gets ``problem.requirement``. Its ``altitude_m`` is the serving altitude
    (local z, B is there above each user), ``altitude_limits_m`` the (low, high) local z
    within which the altitude may be searched (None: only ``altitude_m``), and
    ``start_enu`` the top of the vertical take-off above home. hold_s: the hold per user
    (times its weight) unless the user has its own. then: None, "rtl" or "land".
    The problem's fields read through (``serve.world`` is ``serve.problem.world``).
    """

    problem: PlanProblem
    hold_s: float | None = None
    then: str | None = None
    takeoff_alt_m: float = 10.0

    def __post_init__(self) -> None:
        if not self.problem.users:
            raise InputError("no users to serve: give at least one user")
        if self.then not in (None, "rtl", "land"):
            raise InputError(f"then {self.then!r} is unknown: use rtl or land", field="then")

    @staticmethod
    def of(world: World, start_enu, users, channel: ch.ChannelParams, requirement: Requirement, altitude_m: float, *,
           hold_s: float | None = None, then: str | None = None, takeoff_alt_m: float = 10.0, **problem_fields) -> "ServeProblem":
        """The problem for ``users`` (the first one is the contract's ``user_enu``); ``problem_fields``: other PlanProblem fields."""
        users = tuple(users)
        if not users:
            raise InputError("no users to serve: give at least one user")
        problem = PlanProblem(world=world, start_enu=start_enu, user_enu=users[0].position_enu, channel=channel,
                              requirement=requirement, altitude_m=altitude_m, users=users, **problem_fields)
        return ServeProblem(problem, hold_s=hold_s, then=then, takeoff_alt_m=takeoff_alt_m)

    def __getattr__(self, name: str) -> Any:
        # Only for names not found on the ServeProblem itself: the problem's fields.
        if name in _PROBLEM_FIELDS:
            return getattr(self.problem, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def with_problem(self, **changes: Any) -> "ServeProblem":
        """The same serving with some of the problem's fields changed (``dataclasses.replace`` on the problem)."""
        return replace(self, problem=replace(self.problem, **changes))

    @property
    def start(self) -> np.ndarray:
        return np.asarray(self.start_enu, dtype=float)

    @property
    def names(self) -> list[str]:
        return [u.name for u in self.users]

    def region(self, index: int) -> ServingRegion:
        user = self.users[index]
        return ServingRegion(user.position_enu, self.channel, user.requirement or self.requirement, self.altitude_m,
                             self.serving_margin_m)

    def discs(self, alt_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Serving discs at local altitude ``alt_m``: centres (K, 2), radii (K,) (-1: empty)."""
        centres = np.array([u.position_enu[:2] for u in self.users], dtype=float)
        radii = np.array([self.region(i).radius_at(alt_m) for i in range(len(self.users))])
        return centres, radii

    def holds(self) -> np.ndarray:
        """Hold per user (K,), seconds."""
        return hold_times_s(self.users, self.hold_s)

    def link(self, index: int, point_enu: np.ndarray) -> ch.LinkQuality:
        return ch.link_quality(np.asarray(point_enu, dtype=float), np.asarray(self.users[index].position_enu),
                               self.channel, self.altitude_m)


def _free(world: World, points: np.ndarray) -> np.ndarray:
    return ~world.points_blocked(points) & world.points_in_area(points)


def _sunflower(n: int) -> np.ndarray:
    """``n`` evenly spread points of the unit disc, (n, 2); deterministic."""
    k = np.arange(n)
    rho = np.sqrt((k + 0.5) / n)
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])


@dataclass(frozen=True)
class HoverChoice:
    """Where one UAV serves every user at once, or None, and why.

    point_enu: (3,) or None; alt_m: its altitude (local z); reason: one sentence.
    """

    point_enu: np.ndarray | None
    alt_m: float
    reason: str
    searched: bool = False


def _apart(centres: np.ndarray, radii: np.ndarray, names: list[str]) -> str:
    for i in range(len(radii)):
        if radii[i] < 0:
            return f"{names[i]}'s requirement cannot be met at that altitude"
    for i in range(len(radii)):
        for j in range(i + 1, len(radii)):
            if math.hypot(*(centres[i] - centres[j])) > radii[i] + radii[j]:
                return f"the regions of {names[i]} and {names[j]} do not overlap"
    return "the regions have no point in common"


def _common_at(problem: ServeProblem, alt_m: float) -> np.ndarray | None:
    """The nearest free point serving every user at ``alt_m`` (3,), or None."""
    centres, radii = problem.discs(alt_m)
    start = problem.start
    xy = nearest_point_of_discs(start[:2], centres, radii)
    if xy is None:
        return None
    point = np.array([xy[0], xy[1], alt_m])
    if _free(problem.world, point[None])[0]:
        return point
    # An obstacle (or the area's edge) covers the nearest point: the nearest free point
    # of the intersection, from dense samples of its smallest disc.
    i = int(np.argmin(radii))
    samples = centres[i] + radii[i] * _sunflower(_FREE_SAMPLES)
    inside = np.all(np.hypot(samples[:, None, 0] - centres[None, :, 0], samples[:, None, 1] - centres[None, :, 1])
                    <= radii[None, :], axis=1)
    samples = samples[inside]
    points = np.column_stack([samples, np.full(len(samples), alt_m)])
    points = points[_free(problem.world, points)] if len(points) else points
    if len(points) == 0:
        return None
    return points[int(np.argmin(np.linalg.norm(points - start, axis=1)))]


def common_hover_point(problem: ServeProblem) -> HoverChoice:
    """The cheapest point serving every user at the requirement; see the module docstring."""
    names = problem.names
    k = len(problem.users)
    point = _common_at(problem, problem.altitude_m)
    if point is not None:
        what = (f"the serving regions of all {k} users overlap at {problem.altitude_m:g} m: the nearest point of their "
                "intersection" if k > 1 else f"one user: the nearest point of its serving region at {problem.altitude_m:g} m")
        return HoverChoice(point, problem.altitude_m, what)
    centres, radii = problem.discs(problem.altitude_m)
    why = _apart(centres, radii, names)
    if problem.altitude_limits_m is None:
        return HoverChoice(None, problem.altitude_m, f"no point at {problem.altitude_m:g} m serves all {k} users ({why})")
    low, high = problem.altitude_limits_m
    grid = np.arange(low, high + 1e-9, ALTITUDE_STEP_M)
    grid = np.unique(np.append(grid, high))
    feasible = []
    for z in grid:
        p = _common_at(problem, float(z))
        if p is not None:
            feasible.append((float(np.linalg.norm(p - problem.start)), float(z), p))
    if not feasible:
        return HoverChoice(None, problem.altitude_m,
                           f"no point at {problem.altitude_m:g} m serves all {k} users ({why}), nor at any altitude "
                           f"within {low:g}-{high:g} m: serve them in turn (--serve sequential) or with a fleet (--uavs N)",
                           searched=True)
    cost, z_best, p_best = min(feasible)
    # The cheapest grid altitude next to an infeasible one: bisect that edge to 1 cm.
    step = ALTITUDE_STEP_M
    for neighbour in (z_best - step, z_best + step):
        if low - 1e-9 <= neighbour <= high + 1e-9 and _common_at(problem, neighbour) is None:
            good, bad = z_best, neighbour
            while abs(good - bad) > 0.01:
                mid = 0.5 * (good + bad)
                p = _common_at(problem, mid)
                if p is None:
                    bad = mid
                else:
                    good = mid
            p = _common_at(problem, good)
            if p is not None and np.linalg.norm(p - problem.start) < cost:
                cost, z_best, p_best = float(np.linalg.norm(p - problem.start)), good, p
    lowest = min(z for _, z, _ in feasible)
    rel = "the lowest altitude" if abs(z_best - lowest) < step else "the altitude"
    return HoverChoice(
        p_best, z_best,
        f"no point at {problem.altitude_m:g} m serves all {k} users ({why}); at {z_best:.2f} m, {rel} within "
        f"{low:g}-{high:g} m whose common point is cheapest to reach from the start ({cost:.0f} m), they all are",
        searched=True,
    )


@dataclass(frozen=True)
class UserService:
    """What one user gets on a tour: serving point (3,), link there, arrival and hold."""

    name: str
    point_enu: np.ndarray
    plos: float
    rate_mbps: float
    arrival_s: float
    hold_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "point_enu": [float(v) for v in self.point_enu], "plos": self.plos,
                "rate_mbps": self.rate_mbps, "arrival_s": self.arrival_s, "hold_s": self.hold_s}


@dataclass(frozen=True)
class TourPlan:
    """A flown tour.

    path_enu: (k, 3) from the ground at home through every serving point (and back
    above home with ``then="rtl"``); hold_index: path index of each stop, in visiting
    order; order: (K,) user indices in visiting order; services: per user, in the
    users' order; metrics of the whole path; tour: the TSPN solution behind it.
    """

    path_enu: np.ndarray
    hold_index: tuple[int, ...]
    order: np.ndarray
    services: tuple[UserService, ...]
    metrics: PathMetrics
    tour: TourResult | None
    total_time_s: float
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def holds_by_path_index(self) -> dict[int, float]:
        return {index: service.hold_s for index, service in zip(self.hold_index, self.services)}


def _fix_blocked(problem: ServeProblem, tour_problem: TourProblem, tour: TourResult) -> TourResult:
    """Move serving points that lie in an obstacle (or out of the area) to free points of their disc."""
    order = tour.order
    points = tour.points_enu[:, :2].copy()
    alt = tour_problem.alt_m
    centres = tour_problem.centres_xy.copy()
    radii = tour_problem.radii_m.copy()
    for _ in range(len(order) + 1):
        pts3 = np.column_stack([points, np.full(len(points), alt)])
        bad = np.nonzero(~_free(problem.world, pts3))[0]
        if len(bad) == 0:
            break
        pos = int(bad[0])
        user = int(order[pos])
        prev = tour_problem.start if pos == 0 else pts3[pos - 1]
        nxt = pts3[pos + 1] if pos + 1 < len(order) else (
            None if tour_problem.return_enu is None else np.asarray(tour_problem.return_enu))
        samples = centres[user] + radii[user] * _sunflower(_FREE_SAMPLES)
        cand = np.column_stack([samples, np.full(len(samples), alt)])
        cand = cand[_free(problem.world, cand)]
        if len(cand) == 0:
            raise InfeasibleError(
                f"every point that serves {problem.users[user].name} at {alt:g} m is inside an obstacle or outside the area: "
                "raise the altitude, relax the requirement or lower the clearance")
        cost = np.linalg.norm(cand - prev, axis=1) + (0.0 if nxt is None else np.linalg.norm(cand - nxt, axis=1))
        fixed = cand[int(np.argmin(cost))]
        centres[user], radii[user] = fixed[:2], 0.0  # pinned from now on
        pinned = replace(tour_problem, centres_xy=centres, radii_m=radii)
        new, _ = optimise_points(pinned, order[None], points[None])
        points = polish(pinned, order, new[0])
        tour_problem = pinned
    lengths = float(np.sum(np.linalg.norm(np.diff(np.vstack([tour_problem.start, np.column_stack(
        [points, np.full(len(points), alt)])]), axis=0), axis=1)))
    return replace(tour, points_enu=np.column_stack([points, np.full(len(points), alt)]), length_m=lengths)


def route_path(problem: ServeProblem, stops_enu: np.ndarray, *, rng: np.random.Generator,
               end_enu: np.ndarray | None = None, tolerance_m: float = 1.0) -> tuple[np.ndarray, list[int]]:
    """The flown path through ``stops_enu`` (K, 3) in order: (path (k, 3), path index of each stop).

    The first leg gets the vertical take-off and the climb ramp (:func:`build_trajectory`);
    the others are the legs of :func:`plan_leg`, smoothed like a single user's path
    (:func:`smooth_leg`: the same spline, tolerance and re-check, from stop to stop).
    ``end_enu`` (3,): a last point after the stops.
    """
    stops = np.asarray(stops_enu, dtype=float).reshape(-1, 3)
    options = TrajectoryOptions(tolerance_m=tolerance_m, takeoff_alt_m=problem.takeoff_alt_m,
                                climb_limit_deg=min(problem.climb_limit_deg, 90.0))
    # Planned legs keep the room their smoothing and the corner cuts need from the clearance.
    common = dict(channel=problem.channel, energy=problem.energy, speed_m_s=problem.speed_m_s,
                  climb_limit_deg=problem.climb_limit_deg, rng=rng, room_m=leg_room_m(options))
    start = problem.start
    first = plan_leg(problem.world, start, stops[0], **common)
    path = [build_trajectory(first, problem.world, options).path_enu]
    index = [len(path[0]) - 1]
    targets = list(stops[1:]) + ([] if end_enu is None else [np.asarray(end_enu, dtype=float)])
    here = stops[0]
    count = len(path[0])
    for target in targets:
        leg = plan_leg(problem.world, here, target, **common)
        if len(leg) > 2:  # a planner's leg round obstacles: its corners smoothed, as for one user
            leg = smooth_leg(leg, problem.world, options).path_enu
        path.append(leg[1:])
        count += len(leg) - 1
        index.append(count - 1)
        here = target
    full = np.vstack(path)
    return full, index[: len(stops)]


def leg_room_m(options: TrajectoryOptions) -> float:
    """How much further than the clearance a planned leg keeps from the obstacles, metres: the
    waypoints' tolerance plus the acceptance radius the autopilot cuts corners within."""
    return float(options.tolerance_m + options.corner_radius_m)


def tour_corner_radii(world: World, path_enu: np.ndarray, stop_index, radius_m: float) -> np.ndarray:
    """(k,) corner radius per point of a tour's path (k, 3), the single-user trajectory's rule
    (:func:`pso_mission.planning.trajectory.corner_radii`): ``radius_m`` where the corner the
    autopilot cuts within its acceptance radius stays clear, 0 where it would enter the
    clearance (the mission stops on that waypoint), NaN at the stops (a hold: the vehicle
    stops there anyway), the ground start, the take-off top and the end."""
    radii = corner_radii(world, path_enu, radius_m)
    radii[np.asarray(list(stop_index), dtype=int)] = np.nan
    return radii


def turn_length_m(energy) -> float:
    """The energy's turn term as a length: metres per unit of ``1 - cos(turn)`` (``E1 mu0 / E0``)."""
    return float(energy.e1_j * energy.mu0 / energy.e0_j_per_m) if energy.e0_j_per_m > 0 else 0.0


def plan_tour(problem: ServeProblem, *, rng: np.random.Generator, options: Mapping[str, Any] | None = None,
              user_indices: np.ndarray | None = None, alt_m: float | None = None, turns: bool = True) -> TourPlan:
    """Serve every user (or those of ``user_indices``) in turn, at ``alt_m`` (default the
    problem's altitude); see the module docstring. ``turns``: the energy's turn term at the
    stops counts in choosing the order and the points (False: the length only)."""
    alt = problem.altitude_m if alt_m is None else float(alt_m)
    centres, radii = problem.discs(alt)
    names = problem.names
    for i in np.nonzero(radii < 0)[0]:
        raise InfeasibleError(f"no point at {alt:g} m meets user {names[i]}'s requirement: raise --altitude or relax it")
    holds = problem.holds()
    chosen = np.arange(len(problem.users)) if user_indices is None else np.asarray(user_indices, dtype=int)
    start = problem.start
    home_above = np.array([start[0], start[1], alt])
    tour_problem = TourProblem(tuple(start), centres[chosen], radii[chosen], alt,
                               return_enu=tuple(home_above) if problem.then == "rtl" else None,
                               turn_m=turn_length_m(problem.energy) if turns else 0.0)
    tour = solve_tour(tour_problem, rng=rng, options=options)
    tour = _fix_blocked(problem, tour_problem, tour)
    order = chosen[tour.order]
    path, stop_index = route_path(problem, tour.points_enu, rng=rng, end_enu=home_above if problem.then == "rtl" else None)
    return _tour_plan(problem, path, stop_index, order, tour.points_enu, holds, tour)


def _tour_plan(problem, path, stop_index, order, points, holds, tour) -> TourPlan:
    metrics = path_metrics(path, problem.energy, problem.speed_m_s)
    legs = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arrive = np.concatenate([[0.0], np.cumsum(legs)]) / problem.speed_m_s
    services: dict[int, UserService] = {}
    waited = 0.0
    for stop, (user, index) in enumerate(zip(order, stop_index)):
        link = problem.link(int(user), path[index])
        services[int(user)] = UserService(problem.users[user].name, path[index].copy(), float(link.plos[0]),
                                          float(link.rate_mbps[0]), float(arrive[index] + waited), float(holds[user]))
        waited += float(holds[user])
    total = metrics.time_s + waited
    ordered = tuple(services[int(i)] for i in order)
    return TourPlan(path, tuple(stop_index), np.asarray(order, dtype=int), ordered, metrics, tour, total)
