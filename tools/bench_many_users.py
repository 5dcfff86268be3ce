"""Benchmark of serving many users (issue #15): tours, peers, baselines and fleets.

Run (under nice on a shared machine): ``nice -n 10 python tools/bench_many_users.py``
(``--quick`` for a smoke run). Needs the ``multi-bench`` extra (ortools, clarabel).

Every case is a seeded random city (``citygen.random_city``, 2 x 2 km, obstacles
20-150 m, clearance 5 m), users on free ground, start at (50, 50), serving altitude 80 m,
P_LoS >= 0.75 with a 3 m margin, return to above home (``then=rtl``).

1. **Exact, K <= 7**: the tour length of the TSP with neighbourhoods (obstacle-free
   metric, what the solver minimises) against the exact optimum: every order, its
   points by an interior-point SOCP solve (Clarabel). Ours = the default solver (exact
   enumeration at K <= 7) and the heuristic alone (``exact_max_users=0``).
2. **OR-Tools routing** (guided local search, 2 s): a TSP given our serving points, and
   given the points above the users; tour length through those points, vs ours. And
   OR-Tools' own TSP with neighbourhoods: a generalized TSP (one disjunction per user)
   over M = 8 and 16 points on each serving circle, OR-Tools choosing points and order.
3. **Naive baselines**, flown with obstacles (every leg collision-free): nearest-
   neighbour order over the points above the users (legs by the same leg planner), and
   one paper-planner run per user in nearest-neighbour order (from where the last run
   ended into the next user's serving region); vs our whole planned tour.
4. **K = 20 and 50**: planning time and energy of the whole flown tour.
5. **Fleet N = 2..5** (K = 20, makespan objective, layers 10 m apart): makespan against
   the lower bound of :mod:`pso_mission.multi.fleet`.
6. **Turns**: the flown energy of the whole tour planned with the energy's turn term in
   the tour's cost, against the same tour planner minimising the length only.
7. **Order over our own points**: our order against every order through the points we
   chose (K = 7): ours is the optimal order for its points, so a TSP solver given them can
   only tie.

Part 2 also compares with OR-Tools' order over the users' positions given our exact
points for that order (what OR-Tools' order is worth once the points are chosen too).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pso_mission.model import channel as ch  # noqa: E402
from pso_mission.model.citygen import random_city  # noqa: E402
from pso_mission.model.endpoint import Requirement  # noqa: E402
from pso_mission.model.energy import path_metrics  # noqa: E402
from pso_mission.multi.fleet import plan_fleet  # noqa: E402
from pso_mission.multi.legs import plan_leg  # noqa: E402
from pso_mission.multi.reference import exact_tour, socp_points  # noqa: E402
from pso_mission.multi.serve import ServeProblem, plan_tour, route_path  # noqa: E402
from pso_mission.multi.tour import TourProblem, optimise_points, polish, solve_tour, tour_lengths_m  # noqa: E402
from pso_mission.multi.users import GroundUser  # noqa: E402
from pso_mission.planners import PlanProblem, plan  # noqa: E402
from pso_mission.model.world import Clearance  # noqa: E402

ALT_M = 80.0
START = (50.0, 50.0, 10.0)
ORTOOLS_CPU_S: list[float] = []  # CPU seconds of each OR-Tools solve (its limit is wall-clock time)
ORTOOLS_CPU = {"on": False, "share": 1.0}  # --ortools-cpu: the limit in CPU seconds (see _ortools_route)


def city(seed: int, k: int, n_obstacles: int = 40) -> ServeProblem:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(100, 1900, (k, 2))
    world = random_city(np.random.default_rng(10_000 + seed), n_obstacles, 2000.0,
                        keep_clear_m=[(50, 50, 40)] + [(x, y, 12) for x, y in xy], clearance=Clearance(5, 5),
                        height_range_m=(20, 150))
    users = tuple(GroundUser((float(x), float(y), 0.0), f"u{i + 1}") for i, (x, y) in enumerate(xy))
    return ServeProblem.of(world, START, users, ch.preset("default"), Requirement("min_plos", 0.75), ALT_M,
                        climb_limit_deg=30.0, serving_margin_m=3.0, hold_s=10.0, then="rtl")


def tour_problem(problem: ServeProblem) -> TourProblem:
    centres, radii = problem.discs(ALT_M)
    return TourProblem(START, centres, radii, ALT_M, return_enu=(START[0], START[1], ALT_M))


def _ortools_route(dist_mm: np.ndarray, seconds: float, groups=None) -> list[int]:
    """OR-Tools routing (path cheapest arc, then guided local search for ``seconds``) from node 0
    to the last node over the integer matrix ``dist_mm`` (n, n); with ``groups`` (lists of
    nodes), a disjunction per group: exactly one node of each is visited (a generalized TSP).
    Returns the visited inner nodes in order."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(dist_mm)
    manager = pywrapcp.RoutingIndexManager(n, 1, [0], [n - 1])
    routing = pywrapcp.RoutingModel(manager)
    callback = routing.RegisterTransitMatrix(dist_mm.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(callback)
    if groups is not None:
        penalty = int(dist_mm.max()) * n  # dearer than any route: one node of each group is always visited
        for group in groups:
            routing.AddDisjunction([manager.NodeToIndex(int(node)) for node in group], penalty, 1)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    # ORTOOLS_CPU["on"]: ``seconds`` is CPU time. The limit is wall-clock time, which a loaded
    # machine turns into a fraction of a CPU second, so the wall limit is scaled by the CPU
    # share seen so far until OR-Tools has had ``seconds`` of CPU (up to 4 tries, 10 min each).
    wall = seconds / ORTOOLS_CPU["share"] if ORTOOLS_CPU["on"] else seconds
    for _ in range(4 if ORTOOLS_CPU["on"] else 1):
        params.time_limit.FromMilliseconds(int(min(wall, 600.0) * 1000))
        cpu0, wall0 = time.process_time(), time.perf_counter()
        solution = routing.SolveWithParameters(params)
        cpu, spent = time.process_time() - cpu0, time.perf_counter() - wall0
        ORTOOLS_CPU["share"] = max(min(cpu / max(spent, 1e-3), 1.0), 0.02)
        if cpu >= 0.9 * seconds or not ORTOOLS_CPU["on"]:
            break
        wall = 1.2 * seconds / ORTOOLS_CPU["share"]
    ORTOOLS_CPU_S.append(cpu)
    route, index = [], routing.Start(0)
    while not routing.IsEnd(index):
        node = manager.IndexToNode(index)
        if 0 < node < n - 1:
            route.append(node)
        index = solution.Value(routing.NextVar(index))
    return route


def _mm(nodes: np.ndarray) -> np.ndarray:
    """Integer distances, millimetres, between the 3-D ``nodes`` (n, 3)."""
    return np.rint(np.linalg.norm(nodes[:, None] - nodes[None], axis=-1) * 1000).astype(np.int64)


def ortools_order(points_enu: np.ndarray, start: np.ndarray, ret: np.ndarray, seconds: float = 2.0) -> list[int]:
    """OR-Tools routing: the order of ``points_enu`` (K, 3) from ``start`` back to ``ret``."""
    return [node - 1 for node in _ortools_route(_mm(np.vstack([start, points_enu, ret])), seconds)]


def disc_candidates(tp: TourProblem, m: int) -> np.ndarray:
    """``m`` points evenly spaced on each user's serving circle, (K, m, 3) at the serving altitude.

    On the circle, not inside: an optimal tour through discs has every point on its circle
    or on a straight leg that crosses the disc, where the crossing of the circle is as short."""
    angle = 2 * np.pi * np.arange(m) / m
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    xy = tp.centres_xy[:, None, :] + tp.radii_m[:, None, None] * ring[None]
    return np.concatenate([xy, np.full(xy.shape[:2] + (1,), tp.alt_m)], axis=-1)


def ortools_gtsp(tp: TourProblem, m: int, start: np.ndarray, ret: np.ndarray, seconds: float) -> np.ndarray:
    """OR-Tools' own tour through the discs: a generalized TSP over ``m`` candidate points per
    user (:func:`disc_candidates`, a disjunction per user), points and order chosen by OR-Tools.
    Returns the chosen points (K, 3) in visiting order."""
    cand = disc_candidates(tp, m).reshape(-1, 3)
    k = tp.n_users
    groups = [list(range(1 + i * m, 1 + (i + 1) * m)) for i in range(k)]
    route = _ortools_route(_mm(np.vstack([start, cand, ret])), seconds, groups)
    users = [(node - 1) // m for node in route]
    if sorted(users) != list(range(k)):
        raise RuntimeError(f"OR-Tools' generalized tour visits users {sorted(users)}, not each of {k} once")
    return cand[np.asarray(route) - 1]


def chain_length(points: np.ndarray, start, ret) -> float:
    chain = np.vstack([start, points, ret])
    return float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())


def nn_order(xy: np.ndarray, start_xy: np.ndarray) -> list[int]:
    left, here, order = list(range(len(xy))), start_xy, []
    while left:
        j = left.pop(int(np.argmin(np.hypot(*(xy[left] - here).T))))
        order.append(j)
        here = xy[j]
    return order


def pct(a: float, b: float) -> float:
    return 100.0 * (a / b - 1.0)


def summary(values) -> str:
    v = np.asarray(values, dtype=float)
    return f"median {np.median(v):+.3f} %  worst {np.max(v):+.3f} %  best {np.min(v):+.3f} %"


def our_tour(seed: int, k: int):
    """City ``seed`` with ``k`` users, its tour problem, our tour of it and the seconds it took."""
    problem = city(seed, k)
    tp = tour_problem(problem)
    t0 = time.process_time()
    ours = solve_tour(tp, rng=np.random.default_rng(seed))
    return problem, tp, ours, time.process_time() - t0


def part_exact(seeds, ks) -> list[str]:
    rows = []
    for k in ks:
        gaps, heur, t_ours, t_ref = [], [], [], []
        for seed in seeds:
            problem, tp, ours, seconds = our_tour(seed, k)
            t_ours.append(seconds)
            h = solve_tour(tp, rng=np.random.default_rng(seed), options={"exact_max_users": 0})
            t0 = time.process_time()
            _, _, best = exact_tour(tp)
            t_ref.append(time.process_time() - t0)
            gaps.append(pct(ours.length_m, best))
            heur.append(pct(h.length_m, best))
        rows.append(f"| ours (default) vs exact | K={k} | {len(seeds)} | {np.median(gaps):+.4f} | {np.max(gaps):+.4f} | "
                    f"{np.median(t_ours):.2f} (exact {np.median(t_ref):.2f}) |")
        rows.append(f"| ours (heuristic only) vs exact | K={k} | {len(seeds)} | {np.median(heur):+.4f} | {np.max(heur):+.4f} | |")
        print(rows[-2], "\n" + rows[-1], flush=True)
    return rows


def part_peers(seeds, ks, ortools_s: float, gtsp_ms=(8, 16)) -> list[str]:
    rows = []
    for k in ks:
        vs_ours_pts, vs_users, vs_hybrid, t_ours = [], [], [], []
        vs_gtsp = {m: [] for m in gtsp_ms}
        ORTOOLS_CPU_S.clear()
        for seed in seeds:
            problem, tp, ours, seconds = our_tour(seed, k)
            t_ours.append(seconds)
            start, ret = np.array(START), np.array([START[0], START[1], ALT_M])
            o1 = ortools_order(ours.points_enu, start, ret, ortools_s)
            vs_ours_pts.append(pct(ours.length_m, chain_length(ours.points_enu[o1], start, ret)))
            above = np.column_stack([tp.centres_xy, np.full(k, ALT_M)])
            o2 = ortools_order(above, start, ret, ortools_s)
            vs_users.append(pct(ours.length_m, chain_length(above[o2], start, ret)))
            # OR-Tools' order over the users, then our exact points for that order (a joint peer).
            order2 = np.asarray(o2, dtype=int)
            pts2, _ = optimise_points(tp, order2[None])
            pts2 = polish(tp, order2, pts2[0])
            vs_hybrid.append(pct(ours.length_m, float(tour_lengths_m(tp, pts2[None])[0])))
            for m in gtsp_ms:  # OR-Tools choosing the points and the order (a discretised TSPN)
                vs_gtsp[m].append(pct(ours.length_m, chain_length(ortools_gtsp(tp, m, start, ret, ortools_s), start, ret)))
        rows.append(f"| ours vs OR-Tools on our serving points | K={k} | {len(seeds)} | {np.median(vs_ours_pts):+.3f} | "
                    f"{np.max(vs_ours_pts):+.3f} | {np.median(t_ours):.2f} (OR-Tools limit {ortools_s:g} s {'CPU' if ORTOOLS_CPU['on'] else 'wall'}, "
                    f"{np.median(ORTOOLS_CPU_S):.2f} s CPU per solve) |")
        rows.append(f"| ours vs OR-Tools on the users' positions | K={k} | {len(seeds)} | {np.median(vs_users):+.3f} | "
                    f"{np.max(vs_users):+.3f} | |")
        rows.append(f"| ours vs OR-Tools' order (users' positions) with our points for it | K={k} | {len(seeds)} | "
                    f"{np.median(vs_hybrid):+.3f} | {np.max(vs_hybrid):+.3f} | |")
        for m in gtsp_ms:
            rows.append(f"| ours vs OR-Tools' generalized TSP, {m} points on each serving circle | K={k} | {len(seeds)} | "
                        f"{np.median(vs_gtsp[m]):+.3f} | {np.max(vs_gtsp[m]):+.3f} | |")
        print("\n".join(rows[-(3 + len(gtsp_ms)):]), flush=True)
    return rows


def part_own_points(seeds, ks) -> list[str]:
    """Our order against the best order over our own serving points (every order): why
    OR-Tools given our points can only tie."""
    rows = []
    for k in ks:
        gaps = []
        for seed in seeds:
            _, tp, ours, _ = our_tour(seed, k)
            start, ret = np.array(START), np.array([START[0], START[1], ALT_M])
            perms = np.array(list(itertools.permutations(range(k))), dtype=int)
            chains = np.concatenate([np.broadcast_to(start, (len(perms), 1, 3)), ours.points_enu[perms],
                                     np.broadcast_to(ret, (len(perms), 1, 3))], axis=1)
            best = float(np.linalg.norm(np.diff(chains, axis=1), axis=2).sum(axis=1).min())
            gaps.append(pct(ours.length_m, best))
        rows.append(f"| ours vs the best order over our own serving points (all {math.factorial(k)} orders) | K={k} | "
                    f"{len(seeds)} | {np.median(gaps):+.4f} | {np.max(gaps):+.4f} | |")
        print(rows[-1], flush=True)
    return rows


def flown_nn_above(problem: ServeProblem, rng) -> float:
    tp = tour_problem(problem)
    order = nn_order(tp.centres_xy, np.array(START[:2]))
    stops = np.column_stack([tp.centres_xy[order], np.full(len(order), ALT_M)])
    path, _ = route_path(problem, stops, rng=rng, end_enu=np.array([START[0], START[1], ALT_M]))
    return path_metrics(path, problem.energy, problem.speed_m_s).energy_j


def flown_paper_per_leg(problem: ServeProblem, rng) -> float:
    tp = tour_problem(problem)
    order = nn_order(tp.centres_xy, np.array(START[:2]))
    here = np.array(START)
    pieces = []
    for j in order:
        leg = PlanProblem(world=problem.world, start_enu=tuple(here), user_enu=problem.users[j].position_enu,
                          channel=problem.channel, requirement=problem.requirement, altitude_m=ALT_M,
                          speed_m_s=problem.speed_m_s, climb_limit_deg=problem.climb_limit_deg,
                          serving_margin_m=problem.serving_margin_m)
        result = plan(leg, "paper", rng=rng)
        pieces.append(result.path_enu if not pieces else result.path_enu[1:])
        here = result.path_enu[-1]
    back = plan_leg(problem.world, here, np.array([START[0], START[1], ALT_M]), channel=problem.channel,
                    energy=problem.energy, speed_m_s=problem.speed_m_s, climb_limit_deg=problem.climb_limit_deg, rng=rng)
    pieces.append(back[1:])
    path = np.vstack([[START[0], START[1], 0.0]] + pieces)
    return path_metrics(path, problem.energy, problem.speed_m_s).energy_j


def part_baselines(seeds, ks) -> list[str]:
    rows = []
    for k in ks:
        vs_nn, vs_paper, t_ours, energy = [], [], [], []
        for seed in seeds:
            problem = city(seed, k)
            t0 = time.process_time()
            ours = plan_tour(problem, rng=np.random.default_rng(seed))
            t_ours.append(time.process_time() - t0)
            energy.append(ours.metrics.energy_j)
            vs_nn.append(pct(ours.metrics.energy_j, flown_nn_above(problem, np.random.default_rng(seed))))
            vs_paper.append(pct(ours.metrics.energy_j, flown_paper_per_leg(problem, np.random.default_rng(seed))))
        rows.append(f"| flown energy, ours vs nearest neighbour over the points above the users | K={k} | {len(seeds)} | "
                    f"{np.median(vs_nn):+.2f} | {np.max(vs_nn):+.2f} | {np.median(t_ours):.2f} |")
        rows.append(f"| flown energy, ours vs one paper-planner run per user (NN order) | K={k} | {len(seeds)} | "
                    f"{np.median(vs_paper):+.2f} | {np.max(vs_paper):+.2f} | |")
        print(rows[-2], "\n" + rows[-1], flush=True)
        print(f"  K={k}: ours median energy {np.median(energy):.0f} J, median planning time {np.median(t_ours):.2f} s", flush=True)
    return rows


def part_scale(seeds, ks) -> list[str]:
    rows = []
    for k in ks:
        times, energy, tsp_times = [], [], []
        for seed in seeds:
            problem = city(seed, k)
            tp = tour_problem(problem)
            t0 = time.process_time()
            solve_tour(tp, rng=np.random.default_rng(seed))
            tsp_times.append(time.process_time() - t0)
            t0 = time.process_time()
            ours = plan_tour(problem, rng=np.random.default_rng(seed))
            times.append(time.process_time() - t0)
            energy.append(ours.metrics.energy_j)
        rows.append(f"| K={k} | {len(seeds)} | {np.median(tsp_times):.2f} | {np.median(times):.2f} | {np.max(times):.2f} | "
                    f"{np.median(energy):.0f} |")
        print(rows[-1], flush=True)
    return rows


def part_turns(seeds, ks) -> list[str]:
    """Flown energy of the whole tour with the turn term in the tour's cost against length only."""
    rows = []
    for k in ks:
        gain, share = [], []
        for seed in seeds:
            problem = city(seed, k)
            plain = plan_tour(problem, rng=np.random.default_rng(seed), turns=False)
            turned = plan_tour(problem, rng=np.random.default_rng(seed), turns=True)
            gain.append(pct(turned.metrics.energy_j, plain.metrics.energy_j))
            share.append(100.0 * plain.metrics.energy_curve_j / plain.metrics.energy_j)
        rows.append(f"| K={k} | {len(seeds)} | {np.median(gain):+.4f} | {np.max(gain):+.4f} | {np.min(gain):+.4f} | "
                    f"{np.median(share):.3f} |")
        print(rows[-1], flush=True)
    return rows


def part_fleet(seeds, k, ns) -> list[str]:
    rows = []
    for n in ns:
        ratio, times = [], []
        for seed in seeds:
            problem = city(seed, k)
            t0 = time.perf_counter()
            fleet = plan_fleet(problem, n, rng=np.random.default_rng(seed), separation_m=10.0)
            times.append(time.perf_counter() - t0)
            assert fleet.min_separation_m >= 10.0 - 1e-6
            ratio.append(fleet.makespan_s / fleet.lower_bound_s)
        rows.append(f"| N={n} | K={k} | {len(seeds)} | {np.median(ratio):.3f} | {np.max(ratio):.3f} | {np.median(times):.1f} |")
        print(rows[-1], flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few cases of each part (smoke run)")
    parser.add_argument("--cities", type=int, default=30, help="seeded cities for part 1 (default 30)")
    parser.add_argument("--peer-cities", type=int, default=10, help="seeded cities for parts 2-5 (default 10)")
    parser.add_argument("--ortools-s", type=float, default=2.0, help="OR-Tools time limit per solve (default 2 s)")
    parser.add_argument("--ortools-cpu", action="store_true",
                        help="OR-Tools' limit is CPU time (its wall limit scaled by the machine's load)")
    parser.add_argument("--scale-ks", default="20,50", help="user counts of part 4 (default 20,50)")
    parser.add_argument("--gtsp-ms", default="8,16", help="candidate points per serving circle for OR-Tools' TSPN (default 8,16)")
    parser.add_argument("--parts", default="1,2,3,4,5,6,7", help="which parts to run, e.g. 4,5 (default all)")
    parser.add_argument("--peer-ks", default="7,20,50", help="user counts of part 2 (default 7,20,50)")
    parser.add_argument("--fleet-cities", type=int, default=5, help="seeded cities per fleet size in part 5 (default 5)")
    args = parser.parse_args(argv)
    parts = {int(p) for p in args.parts.split(",")}
    ORTOOLS_CPU["on"] = args.ortools_cpu
    n1 = 3 if args.quick else args.cities
    n2 = 2 if args.quick else args.peer_cities
    t0, cpu0 = time.perf_counter(), time.process_time()
    if parts & {1, 2, 3}:
        print("| comparison | case | cities | median gap % | worst gap % | median time s |\n|---|---|---|---|---|---|")
    if 1 in parts:
        part_exact(range(n1), (5, 6, 7) if not args.quick else (5,))
    if 2 in parts:
        part_peers(range(n2), tuple(int(k) for k in args.peer_ks.split(",")) if not args.quick else (7,), args.ortools_s,
                   tuple(int(m) for m in args.gtsp_ms.split(",")))
    if 7 in parts:
        part_own_points(range(n2), (7,))
    if 3 in parts:
        part_baselines(range(n2), (7, 20) if not args.quick else (5,))
    if 4 in parts:
        print("\n| users | cities | TSPN CPU s (median) | whole plan CPU s (median) | whole plan CPU s (worst) | energy J (median) |\n"
              "|---|---|---|---|---|---|")
        part_scale(range(n2), tuple(int(k) for k in args.scale_ks.split(",")) if not args.quick else (8,))
    if 6 in parts:
        print("\n| users | cities | energy with turns in the cost vs length only, median % | worst % | best % | "
              "turn share of the energy % (median) |\n|---|---|---|---|---|---|")
        part_turns(range(n2), (7, 20) if not args.quick else (5,))
    if 5 in parts:
        print("\n| fleet | users | cities | makespan / lower bound (median) | worst | plan time s (median) |\n"
              "|---|---|---|---|---|---|")
        part_fleet(range(n2 if args.quick else args.fleet_cities), 20 if not args.quick else 8, (2, 3, 4, 5) if not args.quick else (2,))
    print(f"\ntotal {time.perf_counter() - t0:.0f} s wall, {time.process_time() - cpu0:.0f} s CPU (times above: CPU s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
