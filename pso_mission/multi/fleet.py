"""A fleet: assign the users to N UAVs, plan each tour, keep the vehicles apart.

Objective ``makespan`` (default): the time until every user has been served (the last
hold ends; the way home does not count), the largest over the UAVs. ``energy``: the
total flown energy of the fleet (a UAV may then stay idle).

Method (route first, cluster second, then improve). One tour through every user
(:func:`pso_mission.multi.tour.solve_tour`) is cut into N consecutive runs by dynamic
programming (exactly optimal cuts for that order and its points); each run becomes a
UAV's users and gets its own tour; then, while it helps, a user of the worst UAV moves
to the UAV where its tour grows least (every tour re-solved).

Separation. ``layers`` (default): UAV k flies at ``altitude_m + k * separation_m``, and
take-offs from a shared home are delayed until the whole fleet passes the check.
``time``: every UAV at the serving altitude, launches delayed the same way. The check
(:func:`min_separation_m`) is exact for the model's motion: each vehicle flies its path
at constant speed, holds at each stop, and (``then``) descends vertically at the end;
between two vehicles' breakpoints both move linearly, so the closest approach on each
interval is the minimum of a quadratic. Vehicles on the ground (before their launch,
after touchdown) are not in the airspace and are not checked: a shared landing pad is
the pilot's to sequence.

Lower bound on the makespan (stated by the bench): every user i must be reached and
held, so ``T >= max_i (g(home, D_i) / v + h_i)``, with ``g`` the horizontal gap to its
widest disc over the layers; and the UAVs' served paths together span home and all
discs, so ``N T >= MST / v + sum_i h_i`` with MST the minimum spanning tree over home and
the discs under the gap metric ``max(0, |c_i - c_j| - r_i - r_j)`` (each real leg is at
least that long).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.sparse.csgraph import minimum_spanning_tree

from ..errors import InfeasibleError, InputError
from .serve import ServeProblem, TourPlan, plan_tour
from .tour import TourProblem, solve_tour

__all__ = ["FleetPlan", "plan_fleet", "timeline", "path_timeline", "min_separation_m", "makespan_lower_bound_s", "OBJECTIVES", "SEPARATIONS"]

OBJECTIVES = ("makespan", "energy")
SEPARATIONS = ("layers", "time")
LAUNCH_STEP_S = 1.0
#: How early or late a launch may come (arming and take-off latency) with the separation kept, s.
LAUNCH_JITTER_S = 2.0
MAX_LAUNCH_DELAY_S = 3600.0


@dataclass(frozen=True)
class FleetPlan:
    """One :class:`TourPlan` per UAV (an idle UAV has None), and the fleet's figures.

    assignment: user indices per UAV; altitudes_m (N,), launch_delay_s (N,);
    makespan_s: when the last user's hold ends; lower_bound_s: see the module
    docstring; min_separation_m: closest approach of any two airborne vehicles.
    """

    plans: tuple[TourPlan | None, ...]
    assignment: tuple[tuple[int, ...], ...]
    homes_enu: np.ndarray
    altitudes_m: np.ndarray
    launch_delay_s: np.ndarray
    makespan_s: float
    energy_j: float
    lower_bound_s: float
    min_separation_m: float
    separation_m: float
    objective: str
    separation: str


def timeline(plan: TourPlan, speed_m_s: float, launch_delay_s: float, then: str | None,
             limits=None) -> tuple[np.ndarray, np.ndarray]:
    """A tour's :func:`path_timeline`."""
    return path_timeline(plan.path_enu, plan.holds_by_path_index, speed_m_s, launch_delay_s, then, limits)


def path_timeline(path_enu: np.ndarray, holds_by_path_index: Mapping[int, float], speed_m_s: float, launch_delay_s: float,
                  then: str | None, limits=None) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints of a vehicle's motion along ``path_enu`` (k, 3), holding ``holds_by_path_index``
    {path index: s}: times (m,) s and positions (m, 3).

    A stop of ``hold_s`` at each serving point, and a vertical descent to the ground at
    the end with ``then`` (rtl: above home; land: at the last point); it starts on the
    ground at ``launch_delay_s``. Between stops: with ``limits`` (a
    :class:`~pso_mission.mavlink.flighttime.FlightLimits`), the autopilot's predicted
    track (take-off at its take-off speed, climbs and descents within its limits,
    accelerations and corners; :func:`~pso_mission.mavlink.flighttime.predict_flight`, rest
    to rest between stops); without, constant ``speed_m_s`` along the path.
    """
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    holds = dict(holds_by_path_index)
    sections, begin = [], 0
    for i in sorted(holds):
        sections.append((begin, i, holds[i]))
        begin = i
    if begin < len(path) - 1:
        sections.append((begin, len(path) - 1, 0.0))
    times, points = [launch_delay_s], [path[0]]
    t = launch_delay_s
    tracks = [(path[a: b + 1], a == 0, hold) for a, b, hold in sections]
    if then in ("rtl", "land"):
        end = path[-1]
        tracks.append((np.array([end, [end[0], end[1], 0.0]]), False, 0.0))
    for piece, first, hold in tracks:
        if limits is None:
            step = np.linalg.norm(np.diff(piece, axis=0), axis=1) / speed_m_s
            t_rel, pts = np.cumsum(step)[:], piece[1:]
        else:
            from ..mavlink.flighttime import predict_flight

            predicted = predict_flight(piece, limits, speed_m_s=speed_m_s, tolerance_m=0.1, vertical_takeoff=first,
                                       airborne=not first)
            t_rel, pts = predicted.t_s[1:], predicted.position_enu[1:]
            if len(t_rel) == 0 or np.linalg.norm(pts[-1] - piece[-1]) > 1e-6:  # ends on the point itself
                t_rel = np.append(t_rel, (t_rel[-1] if len(t_rel) else 0.0) + 1e-3)
                pts = np.vstack([pts.reshape(-1, 3), piece[-1]])
        times.extend((t + t_rel).tolist())
        points.extend(np.asarray(pts).reshape(-1, 3))
        t = times[-1]
        if hold > 0:
            t += hold
            times.append(t)
            points.append(points[-1])
    return np.array(times), np.array(points)


def _position(times: np.ndarray, points: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, times, points[:, axis]) for axis in range(3)])


def min_separation_m(lines: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[float, tuple[int, int, float]]:
    """Closest approach of any two airborne vehicles, exactly: (distance, (i, j, time)).

    lines: one :func:`timeline` per vehicle. Each pair is compared over the time both
    are airborne (from the first to the last breakpoint of each).
    """
    best = (math.inf, (-1, -1, 0.0))
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            (ti, pi), (tj, pj) = lines[i], lines[j]
            lo, hi = max(ti[0], tj[0]), min(ti[-1], tj[-1])
            if hi < lo:
                continue
            knots = np.unique(np.concatenate([[lo, hi], ti[(ti > lo) & (ti < hi)], tj[(tj > lo) & (tj < hi)]]))
            d = _position(ti, pi, knots) - _position(tj, pj, knots)
            d0, d1 = d[:-1], d[1:]
            dd = d1 - d0
            a = (dd**2).sum(axis=1)
            s = np.where(a > 0, np.clip(-(d0 * dd).sum(axis=1) / np.where(a > 0, a, 1.0), 0.0, 1.0), 0.0)
            closest = np.linalg.norm(d0 + s[:, None] * dd, axis=1)
            k = int(np.argmin(closest))
            if closest[k] < best[0]:
                best = (float(closest[k]), (i, j, float(knots[k] + s[k] * (knots[k + 1] - knots[k]))))
    return best


def makespan_lower_bound_s(problem: ServeProblem, n_uavs: int, homes_enu: np.ndarray, altitudes_m: Sequence[float]) -> float:
    """The lower bound of the module docstring, seconds."""
    centres, _ = problem.discs(problem.altitude_m)
    radii = np.max([problem.discs(float(z))[1] for z in altitudes_m], axis=0)
    holds = problem.holds()
    homes = np.asarray(homes_enu, dtype=float).reshape(-1, 3)
    gap_home = np.min(np.maximum(np.hypot(centres[None, :, 0] - homes[:, None, 0], centres[None, :, 1] - homes[:, None, 1])
                                 - radii[None, :], 0.0), axis=0)
    reach = float(np.max(gap_home / problem.speed_m_s + holds))
    k = len(centres)
    gaps = np.maximum(np.hypot(centres[:, None, 0] - centres[None, :, 0], centres[:, None, 1] - centres[None, :, 1])
                      - radii[:, None] - radii[None, :], 0.0)
    graph = np.zeros((k + 1, k + 1))
    graph[0, 1:] = gap_home
    graph[1:, 0] = gap_home
    graph[1:, 1:] = gaps
    # csgraph treats 0 as "no edge": a tiny positive weight keeps touching discs connected.
    graph = np.where(graph > 0, graph, 1e-12)
    np.fill_diagonal(graph, 0.0)
    mst = float(minimum_spanning_tree(graph).sum())
    share = (mst / problem.speed_m_s + float(holds.sum())) / n_uavs
    return max(reach, share)


def _served_time(problem: ServeProblem, plan: TourPlan | None) -> float:
    if plan is None:
        return 0.0
    return max(s.arrival_s + s.hold_s for s in plan.services if s is not None)


def _estimate_runs(problem: ServeProblem, order: np.ndarray, points: np.ndarray, n_uavs: int, objective: str) -> list[np.ndarray]:
    """Cut the visiting order into <= N consecutive runs (DP), on the giant tour's points."""
    holds = problem.holds()[order]
    start = problem.start
    k = len(order)
    v = problem.speed_m_s
    step = np.concatenate([[0.0], np.linalg.norm(np.diff(points, axis=0), axis=1)])  # step[i]: i-1 -> i
    reach = np.linalg.norm(points - start, axis=1)
    back = np.linalg.norm(points[:, :2] - start[:2], axis=1)
    prefix_step = np.cumsum(step)
    prefix_hold = np.concatenate([[0.0], np.cumsum(holds)])

    def cost(i, j):  # users order[i..j] on one UAV
        served = (reach[i] + prefix_step[j] - prefix_step[i]) / v + prefix_hold[j + 1] - prefix_hold[i]
        if objective == "makespan":
            return served
        length = reach[i] + prefix_step[j] - prefix_step[i] + (back[j] if problem.then == "rtl" else 0.0)
        return length

    inf = math.inf
    best = np.full((n_uavs + 1, k + 1), inf)
    cut = np.zeros((n_uavs + 1, k + 1), dtype=int)
    best[0, 0] = 0.0
    for m in range(1, n_uavs + 1):
        best[m, 0] = 0.0
        for j in range(1, k + 1):
            for i in range(0, j):
                c = cost(i, j - 1)
                value = max(best[m - 1, i], c) if objective == "makespan" else best[m - 1, i] + c
                if value < best[m, j]:
                    best[m, j], cut[m, j] = value, i
            if best[m - 1, j] <= best[m, j]:  # leave this UAV idle
                best[m, j], cut[m, j] = best[m - 1, j], -1 - j
    runs, j, m = [], k, n_uavs
    while m > 0:
        i = cut[m, j]
        if i < 0:
            runs.append(np.zeros(0, dtype=int))
        else:
            runs.append(order[i:j])
            j = i
        m -= 1
    runs.reverse()
    return runs


def plan_fleet(
    problem: ServeProblem,
    n_uavs: int,
    *,
    rng: np.random.Generator,
    objective: str = "makespan",
    separation: str = "layers",
    separation_m: float = 10.0,
    homes_enu: np.ndarray | None = None,
    options: Mapping[str, Any] | None = None,
    max_moves: int = 30,
    limits=None,
    launch_jitter_s: float = LAUNCH_JITTER_S,
) -> FleetPlan:
    """Plan the fleet; see the module docstring. ``homes_enu`` (N, 3): a take-off top per UAV
    (default: every UAV from ``problem.start_enu``). ``limits``: the autopilot's
    :class:`~pso_mission.mavlink.flighttime.FlightLimits` the separation is checked with
    (:func:`timeline`; None: constant speed). ``launch_jitter_s``: how early or late a
    launch may come without breaking the separation."""
    if not (isinstance(n_uavs, (int, np.integer)) and n_uavs >= 1):
        raise InputError(f"--uavs {n_uavs!r} must be a positive whole number")
    if objective not in OBJECTIVES:
        raise InputError(f"fleet objective {objective!r} is unknown: use one of {', '.join(OBJECTIVES)}")
    if separation not in SEPARATIONS:
        raise InputError(f"separation {separation!r} is unknown: use one of {', '.join(SEPARATIONS)}")
    if not (math.isfinite(separation_m) and separation_m > 0):
        raise InputError(f"--separation {separation_m!r} m must be a positive number of metres")
    homes = np.tile(problem.start, (n_uavs, 1)) if homes_enu is None else np.asarray(homes_enu, dtype=float).reshape(-1, 3)
    if len(homes) != n_uavs:
        raise InputError(f"{len(homes)} homes for {n_uavs} UAVs: give one home for all or one per UAV")
    base = problem.altitude_m
    altitudes = base + separation_m * np.arange(n_uavs) if separation == "layers" else np.full(n_uavs, base)
    if problem.altitude_limits_m is not None and altitudes[-1] > problem.altitude_limits_m[1] + 1e-9:
        raise InputError(
            f"{n_uavs} altitude layers {separation_m:g} m apart from {base:g} m reach {altitudes[-1]:g} m, above the limit "
            f"{problem.altitude_limits_m[1]:g} m: lower --separation, the altitude or use --fleet-separation time")
    for z in altitudes:
        _, radii = problem.discs(float(z))
        bad = np.nonzero(radii < 0)[0]
        if len(bad):
            raise InfeasibleError(f"no point at {z:g} m meets user {problem.users[bad[0]].name}'s requirement: "
                                  "lower the altitude layers (--separation) or relax the requirement")
    k = len(problem.users)
    centres, radii = problem.discs(base)
    giant = solve_tour(TourProblem(tuple(problem.start), centres, radii, base), rng=rng, options=options)
    order = giant.order
    runs = _estimate_runs(problem, order, giant.points_enu, n_uavs, objective)
    uav_problems = [problem.with_problem(start_enu=tuple(float(v) for v in homes[u])) for u in range(n_uavs)]

    holds = problem.holds()
    cache: dict[tuple[int, tuple[int, ...]], tuple[float, float]] = {}

    def estimate(u: int, users: np.ndarray) -> tuple[float, float]:
        """(served time s, length m) of UAV u's tour through ``users`` (straight legs)."""
        key = (u, tuple(sorted(int(i) for i in users)))
        if key not in cache:
            if not key[1]:
                cache[key] = (0.0, 0.0)
            else:
                chosen = np.array(key[1])
                c, r = problem.discs(float(altitudes[u]))
                home = homes[u]
                ret = (home[0], home[1], float(altitudes[u])) if problem.then == "rtl" else None
                tp = TourProblem(tuple(home), c[chosen], r[chosen], float(altitudes[u]), return_enu=ret)
                tour = solve_tour(tp, rng=np.random.default_rng(seed), options=options)
                pts = np.vstack([home, tour.points_enu])
                legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
                served = legs.sum() / problem.speed_m_s + holds[chosen].sum()
                cache[key] = (float(served), tour.length_m)
        return cache[key]

    def score(groups) -> float:
        values = [estimate(u, g) for u, g in enumerate(groups)]
        if objective == "makespan":
            return max(v[0] for v in values) + 1e-9 * sum(v[1] for v in values)
        return sum(v[1] for v in values)

    seed = int(rng.integers(2**32))
    groups = [np.asarray(r, dtype=int) for r in runs]
    current = score(groups)
    for _ in range(max_moves):
        times = [estimate(u, g)[0] for u, g in enumerate(groups)]
        donors = [int(np.argmax(times))] if objective == "makespan" else [u for u in range(n_uavs) if len(groups[u])]
        improved = False
        for donor in donors:
            for user in groups[donor]:
                for receiver in range(n_uavs):
                    if receiver == donor:
                        continue
                    trial = list(groups)
                    trial[donor] = groups[donor][groups[donor] != user]
                    trial[receiver] = np.append(groups[receiver], user)
                    value = score(trial)
                    if value < current - 1e-6:
                        groups, current, improved = trial, value, True
                        break
                if improved:
                    break
            if improved:
                break
        if not improved:
            break
    plans = [
        None if len(g) == 0 else plan_tour(uav_problems[u], rng=np.random.default_rng(seed + u), options=options,
                                           user_indices=np.sort(g), alt_m=float(altitudes[u]))
        for u, g in enumerate(groups)
    ]
    delays = np.zeros(n_uavs)
    lines = [None] * n_uavs
    flying = [u for u in range(n_uavs) if plans[u] is not None]
    for index, u in enumerate(flying):
        base_t, base_p = timeline(plans[u], problem.speed_m_s, 0.0, problem.then, limits)
        placed = [lines[w] for w in flying[:index]]

        def apart(delay: float) -> bool:
            return not placed or min_separation_m(placed + [(base_t + delay, base_p)])[0] >= separation_m - 1e-6

        # The smallest delay on the step grid that keeps the separation even when this launch
        # is ``launch_jitter_s`` early or late (a vehicle's arming and take-off latency vary).
        while not all(apart(float(delays[u]) + dt) for dt in (0.0, -launch_jitter_s, launch_jitter_s)):
            delays[u] += LAUNCH_STEP_S
            if delays[u] > MAX_LAUNCH_DELAY_S:
                raise InfeasibleError(f"UAV {u + 1} cannot be kept {separation_m:g} m from the others by delaying its launch: "
                                      "give each UAV its own home or use altitude layers")
        lines[u] = (base_t + delays[u], base_p)
    distance, _ = min_separation_m([lines[u] for u in flying]) if len(flying) > 1 else (math.inf, None)
    served = [(_served_time(problem, plans[u]) + delays[u]) if plans[u] is not None else 0.0 for u in range(n_uavs)]
    energy = sum(p.metrics.energy_j for p in plans if p is not None)
    return FleetPlan(
        plans=tuple(plans), assignment=tuple(tuple(int(i) for i in np.sort(g)) for g in groups), homes_enu=homes,
        altitudes_m=altitudes, launch_delay_s=delays, makespan_s=float(max(served)), energy_j=float(energy),
        lower_bound_s=makespan_lower_bound_s(problem, n_uavs, homes, altitudes), min_separation_m=float(distance),
        separation_m=separation_m, objective=objective, separation=separation,
    )
