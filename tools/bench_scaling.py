"""Planning time, quality and memory against the number of buildings: ours vs OMPL, in one run.

Maps (flat problems, so every method plans in the same plane at the flight altitude):

- ``dense``: ``citygen.dense_district`` (heights 15-140 m, a street grid of rotated
  blocks; 100 buildings in 600 m ... 100,000 in 20 km, 60 m pitch), flight at 60 m with
  a 5 m clearance, so about two thirds of the buildings block;
- ``sparse``: the same street grid with smaller blocks (sides 20-40 % of the pitch,
  heights 20-250 m) and flight at 150 m: about 40 % of the buildings block, with wide
  gaps between them.

Start near one corner, user near the opposite one; the serving disc of the default
channel at min P_LoS 0.75 and a 3 m serving margin.

Methods, each case in a fresh process (peak resident memory above the imports and the
built world):

- ``ours``: ``plan(problem)`` (the default planner, default options);
- ``ours@T``: the same with ``time_limit_s = T`` (anytime: the best checked plan by T;
  the first checked plan is always completed, so the line says whether the call's wall
  time met T or by how much it overshot, and whether the limit stopped the planner);
- ``grid8``: an 8-connected grid search with ``--grid-m`` cells over the buildings grown by
  the clearance plus half a cell diagonal (so the route is exactly feasible), the
  "plain grid search" the issue compares with (up to 10,000 buildings: memory);
- ``lower``: a certified lower bound (``visgraph.bounded_route``): the exact shortest
  path at the flight altitude among the inscribed polygons of every blocking obstacle
  (grown by the clearance; 12-gons for rectangles), searched only inside the ellipse
  that our path's length bounds (foci start and serving disc): every path at that
  altitude is at least this long. Constraint generation: each round is the exact
  shortest path among the obstacles some earlier round's path ran into (fewer
  obstacles never lengthen a shortest path, so every round's length is a bound);
  it stops when the path is free of all of them (then it is the shortest path). The
  maps are flat (the planner's waypoints stay at the flight altitude), so the
  obstacles whose blocking top is below it are left out; with an altitude range the
  same holds with its highest altitude (what ``swarm._lower_bound_3d`` does). Past
  ``--lower-s`` it is the bound among the obstacles reached by then (still a bound,
  weaker);
- ``bitstar@T`` (and ``aitstar``/``eitstar`` when the installed OMPL has them; OMPL
  2.0.1's Python bindings have neither, and the output says so):
  OMPL's BIT* in the plane with the world's exact validity and motion checks (the same
  vectorised ``World`` calls ours uses), the same goal disc, path-length objective,
  wall-time budget ``T``.

Best known length per case: the shortest feasible path any method found. Reported:
each method's length and gap to it, its time, "time to 1 %" (the first budget at which
it came within 1 % of the best known, for ours its run time), peak memory, and the
log-log slope of our planning time against the building count.

    python tools/bench_scaling.py --quick            # 100, 1000, 10000: a few minutes
    python tools/bench_scaling.py                    # 100 ... 100,000, sparse and dense
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CASE = r'''
import json, math, resource, sys, time
sys.path.insert(0, {root!r})
import numpy as np
from pso_mission.model import channel as ch
from pso_mission.model.citygen import dense_district
from pso_mission.model.endpoint import Requirement
from pso_mission.planners import PlanProblem, plan
from pso_mission.planners.base import check_path
from pso_mission.model.world import Clearance
kind, n, method, budget, grid_m = {kind!r}, {n}, {method!r}, {budget}, {grid_m}
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
if kind == "dense":
    side = 60.0 * math.sqrt(n)
    alt = 60.0
    start = (30.0, 30.0, alt); user = (side - 170.0, side - 170.0, 0.0)
    world = dense_district(np.random.default_rng(n), n, side, keep_clear_m=[(start[0], start[1], 25.0), (user[0], user[1], 25.0)],
                           clearance=Clearance(5.0, 5.0))
else:
    side = 60.0 * math.sqrt(n)
    alt = 150.0
    start = (30.0, 30.0, alt); user = (side - 170.0, side - 170.0, 0.0)
    world = dense_district(np.random.default_rng(n), n, side, fill=(0.2, 0.4), height_range_m=(20.0, 250.0),
                           keep_clear_m=[(start[0], start[1], 25.0), (user[0], user[1], 25.0)], clearance=Clearance(5.0, 5.0))
problem = PlanProblem(world=world, start_enu=start, user_enu=user, channel=ch.preset("default"),
                      requirement=Requirement("min_plos", 0.75), altitude_m=alt, serving_margin_m=3.0)
world.segments_blocked(np.array([start]), np.array([start]))  # compile the arrays outside the timing
built = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
out = {{"kind": kind, "requested": n, "n": len(world.obstacles), "method": method, "budget_s": budget}}

def length(path):
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())

def valid(path):
    try:
        check_path(problem, path)
    except Exception:
        return False
    return bool(problem.region.satisfied(path[-1:])[0])

t0 = time.perf_counter()
c0 = time.process_time()
if method == "ours":
    from dataclasses import replace
    p = problem if budget is None else replace(problem, time_limit_s=budget)
    r = plan(p, rng=0)
    path = r.path_enu
    out.update(success=r.success, gap_to_lower=r.info.get("gap"), exact=r.info.get("graph_exact", True),
               stopped=bool(r.info.get("stopped_by_time_limit")), overshoot_s=r.info.get("time_limit_overshoot_s"))
elif method == "lower":
    # A certified lower bound (visgraph.bounded_route): the exact shortest path at the
    # flight altitude among the blocking obstacles' inscribed polygons (12-gons for grown
    # rectangles), searched only inside the ellipse our path's length bounds; timed alone.
    from pso_mission.planners import visgraph
    ours = plan(problem, rng=0)
    upper = length(ours.path_enu)
    t0 = time.perf_counter()
    c0 = time.process_time()
    inner = visgraph.obstacle_polygons(world, outer=False, n_circle=8)
    radius = problem.region.radius_at(alt)
    r = visgraph.bounded_route(visgraph.Blockers(inner), np.array(start[:2]), np.array(user[:2]), radius,
                               (0.0, side, 0.0, side), allowed=inner.top_m > alt, upper_m=upper,
                               deadline=time.perf_counter() + {lower_s})
    out.update(lower_m=r.length_m, graph_obstacles=r.n_active, certified_exact=r.complete, upper_m=upper,
               rounds=r.n_rounds)
    path = None
elif method == "long":
    # A long run: the local graph in a corridor four times as wide, legs twice as long.
    from pso_mission.planners import visgraph
    from pso_mission.planners.swarm import _shortcut_2d
    polys = visgraph.obstacle_polygons(world, outer=True, n_circle=8)
    blk = visgraph.Blockers(polys)
    allowed = polys.top_m > alt
    radius = problem.region.radius_at(alt)
    r = visgraph.local_route(blk, np.array(start[:2]), np.array(user[:2]), radius, (0.0, side, 0.0, side),
                             allowed=allowed, edge_m=300.0, corridor_m=1200.0)
    path = None
    if r.path_xy is not None:
        xy = _shortcut_2d(blk, allowed, r.path_xy)
        path = np.column_stack([xy, np.full(len(xy), alt)])
elif method == "grid8":
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra
    from pso_mission.model.world import Clearance as C
    h = grid_m
    nx = int(math.ceil(side / h))
    g = (np.arange(nx) + 0.5) * h
    cx, cy = np.meshgrid(g, g, indexing="ij")
    grown = world.with_clearance(C(world.clearance.horizontal_m + h * 0.7072, world.clearance.vertical_m))
    centres = np.column_stack([cx.ravel(), cy.ravel(), np.full(cx.size, alt)])
    free = ~grown.points_blocked(centres)
    radius = problem.region.radius_at(alt) * (1 - 1e-9)
    goal = free & (np.hypot(cx.ravel() - user[0], cy.ravel() - user[1]) <= radius - h)
    index = np.arange(nx * nx).reshape(nx, nx)
    rows, cols, w = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        j0, j1 = (0, nx - dy) if dy >= 0 else (-dy, nx)
        a = index[: nx - dx, j0:j1].ravel(); b = index[dx:, j0 + dy : j1 + dy].ravel()
        ok = free[a] & free[b]
        rows += [a[ok], b[ok]]; cols += [b[ok], a[ok]]; w += [np.full(int(ok.sum()), h * math.hypot(dx, dy))] * 2
    s = int(index[int(start[0] // h), int(start[1] // h)])
    graph = csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * nx,) * 2)
    dist, pred = dijkstra(graph, indices=s, return_predecessors=True)
    cost = np.where(goal, dist, np.inf)
    end = int(np.argmin(cost))
    chain = [end]
    while chain[-1] != s and chain[-1] >= 0:
        chain.append(int(pred[chain[-1]]))
    xy = np.vstack([start[:2], centres[chain[::-1], :2]])
    path = np.column_stack([xy, np.full(len(xy), alt)])
    if not np.isfinite(cost[end]):
        path = None
else:
    from ompl import base as ob, geometric as og, util as ou
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(1)
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    for i in range(2):
        bounds.setLow(i, 0.0); bounds.setHigh(i, side)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    def point(s):
        return np.array([[s[0], s[1], alt]])
    si.setStateValidityChecker(lambda s: not bool(world.points_blocked(point(s))[0]))
    class Motion(ob.MotionValidator):
        def checkMotion(self, s1, s2, *args):
            return not bool(world.segments_blocked(point(s1), point(s2))[0])
    motion = Motion(si)
    si.setMotionValidator(motion)
    si.setup()
    radius = problem.region.radius_at(alt) * (1 - 1e-9)
    rng = np.random.default_rng(1)
    class Goal(ob.GoalSampleableRegion):
        def __init__(self, si_):
            super().__init__(si_); self.setThreshold(1e-6)
        def distanceGoal(self, s):
            return max(0.0, math.hypot(s[0] - user[0], s[1] - user[1]) - radius)
        def sampleGoal(self, s):
            for _ in range(100):
                r, a = radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
                x, y = user[0] + r * math.cos(a), user[1] + r * math.sin(a)
                if not world.points_blocked(np.array([[x, y, alt]]))[0]:
                    break
            s[0], s[1] = float(x), float(y)
        def maxSampleCount(self):
            return 32
    pdef = ob.ProblemDefinition(si)
    st = space.allocState(); st[0], st[1] = float(start[0]), float(start[1])
    pdef.addStartState(st)
    goal = Goal(si)
    pdef.setGoal(goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = {{"bitstar": og.BITstar, "aitstar": getattr(og, "AITstar", None), "eitstar": getattr(og, "EITstar", None)}}[method](si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    planner.solve(float(budget))
    path = None
    if pdef.hasExactSolution():
        sol = pdef.getSolutionPath()
        path = np.array([[sol.getState(i)[0], sol.getState(i)[1], alt] for i in range(sol.getStateCount())])
elapsed = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
ok = path is not None and valid(path)
out.update(time_s=elapsed, cpu_s=time.process_time() - c0, length_m=length(path) if ok else None, feasible=ok,
           peak_mib=(peak - built) / 1024, world_mib=(built - base) / 1024)
print(json.dumps(out))
sys.stdout.flush()
import os; os._exit(0)
'''


def run_case(kind: str, n: int, method: str, budget: float | None, grid_m: float, timeout_s: float,
             lower_s: float = 600.0) -> dict:
    code = CASE.format(root=str(ROOT), kind=kind, n=n, method=method, budget=budget, grid_m=grid_m, lower_s=lower_s)
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"kind": kind, "method": method, "budget_s": budget, "error": f"over {timeout_s:g} s"}
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if not lines:
        tail = proc.stderr.strip().splitlines()[-1:] if proc.stderr else ["failed"]
        return {"kind": kind, "method": method, "budget_s": budget, "error": tail[0][:120]}
    return {**json.loads(lines[-1]), "load": os.getloadavg()[0]}


def ompl_methods() -> tuple[list[str], str]:
    try:
        from ompl import geometric as og
    except Exception as exc:  # pragma: no cover - reported in the output
        return [], f"OMPL not importable ({exc}): pip install ompl"
    names = [m for m, cls in (("bitstar", "BITstar"), ("aitstar", "AITstar"), ("eitstar", "EITstar")) if hasattr(og, cls)]
    missing = [cls for m, cls in (("aitstar", "AITstar"), ("eitstar", "EITstar")) if m not in names]
    from importlib.metadata import PackageNotFoundError, version

    try:
        ompl_version = version("ompl")
    except PackageNotFoundError:  # pragma: no cover - a source build
        ompl_version = getattr(__import__("ompl"), "__version__", "?")
    note = f"OMPL {ompl_version}: " + (
        f"{', '.join(missing)} not in its Python bindings" if missing else "BIT*, AIT*, EIT*")
    return names, note


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100, 1000, 10000 buildings; budgets 1, 4 s")
    parser.add_argument("--counts", default=None, help="comma list of building counts")
    parser.add_argument("--kinds", default="dense,sparse")
    parser.add_argument("--budgets", default=None, help="OMPL wall-time budgets, s (default 1,4,16)")
    parser.add_argument("--limits", default="0.25,1", help="our --time-limit values for the anytime curve, s")
    parser.add_argument("--grid-m", type=float, default=4.0)
    parser.add_argument("--grid-max", type=int, default=10_000, help="largest count for the grid search")
    parser.add_argument("--skip-ompl", action="store_true")
    parser.add_argument("--methods", default="ours,limits,grid8,ompl,lower",
                        help="comma list among ours,limits,grid8,ompl,long,lower (lower: the certified bound, slow)")
    parser.add_argument("--lower-s", type=float, default=600.0,
                        help="wall-time budget of the lower bound, s (past it: the bound of the last finished round)")
    args = parser.parse_args(argv)
    counts = [int(c) for c in (args.counts or ("100,1000,10000" if args.quick else "100,300,1000,3000,10000,30000,100000")).split(",")]
    budgets = [float(b) for b in (args.budgets or ("1,4" if args.quick else "1,4,16")).split(",")]
    limits = [float(x) for x in args.limits.split(",") if x]
    peers, note = ([], "OMPL skipped") if args.skip_ompl else ompl_methods()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    print(f"commit measured: {commit}{' + uncommitted changes' if dirty else ''}", flush=True)
    print(note, flush=True)
    rows = []
    lower_bounds: dict = {}
    print(f"load average at the start: {' '.join(f'{x:.1f}' for x in os.getloadavg())} (2 cores)", flush=True)
    for kind in args.kinds.split(","):
        for n in counts:
            methods = args.methods.split(",")
            case = [run_case(kind, n, "ours", None, args.grid_m, 600)] if "ours" in methods else []
            if "limits" in methods:
                case += [run_case(kind, n, "ours", t, args.grid_m, 600) for t in limits]
            if "long" in methods:
                case.append(run_case(kind, n, "long", None, args.grid_m, 1800))
            if "grid8" in methods and n <= args.grid_max:
                case.append(run_case(kind, n, "grid8", None, args.grid_m, 900))
            if "ompl" in methods:
                for peer in peers:
                    for b in budgets:
                        case.append(run_case(kind, n, peer, b, args.grid_m, b * 10 + 120))
            lower = run_case(kind, n, "lower", None, args.grid_m, 3 * args.lower_s + 600, args.lower_s) if "lower" in methods else {}
            if "lower_m" in lower:
                what = ("exact among all blocking obstacles" if lower["certified_exact"]
                        else "among the obstacles reached by the budget")
                print(f"{kind:6} {lower['n']:>7} lower bound    {lower['time_s']:8.2f} s ({lower['cpu_s']:.1f} s CPU)  {lower['lower_m']:10.1f} m "
                      f"({what}: {lower['graph_obstacles']} obstacles, {lower.get('rounds')} rounds; "
                      f"load {os.getloadavg()[0]:.1f})", flush=True)
                lower_bounds[(kind, n)] = lower
            lengths = [r["length_m"] for r in case if r.get("feasible")]
            best = min(lengths) if lengths else math.nan
            for r in case:
                r["best_m"] = best
                r["gap_pct"] = (r["length_m"] - best) / best * 100 if r.get("feasible") else math.nan
                label = r["method"] + ("" if r.get("budget_s") is None else f"@{r['budget_s']:g}s")
                r["label"] = label
                if "error" in r:
                    print(f"{kind:6} {n:>7} {label:14} error: {r['error']}", flush=True)
                    continue
                gap_lb = r.get("gap_to_lower")
                if "lower_m" in lower and r.get("feasible"):
                    gap_lb = (r["length_m"] - lower["lower_m"]) / lower["lower_m"]
                lower_note = "" if gap_lb is None else f"  (lower bound gap {100 * gap_lb:.3f} %)"
                if r["method"] == "ours" and r.get("budget_s") is not None:
                    # The anytime contract as measured: the whole call's wall time against the limit.
                    over = r["time_s"] - r["budget_s"]
                    lower_note += (f"  [limit {r['budget_s']:g} s {'met' if over <= 0 else f'overshot by {over:.2f} s'}"
                                   f"{', stopped by it' if r.get('stopped') else ''}]")
                r["gap_lower_pct"] = 100 * gap_lb if gap_lb is not None else math.nan
                print(f"{kind:6} {r['n']:>7} {label:14} {r['time_s']:8.2f} s ({r.get('cpu_s', math.nan):.2f} s CPU)  "
                      f"{(r['length_m'] or math.nan):10.1f} m  gap {r['gap_pct']:7.3f} %  peak +{r['peak_mib']:.0f} MiB"
                      f"{lower_note}  load {r.get('load', math.nan):.1f}", flush=True)
            rows += case
    print("\n| map | buildings | method | time s | CPU s | length m | gap to best % | gap to lower bound % | time to 1 % s | peak MiB | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for kind in args.kinds.split(","):
        for n in counts:
            case = [r for r in rows if r["kind"] == kind and "error" not in r and r.get("requested") == n]
            for method in dict.fromkeys(r["method"] for r in case):
                runs = sorted([r for r in case if r["method"] == method], key=lambda r: r.get("budget_s") or 0)
                within = [r for r in runs if r.get("feasible") and r["gap_pct"] <= 1.0]
                to1 = f"{(within[0]['budget_s'] if method not in ('ours', 'grid8', 'long') else within[0]['time_s']):.2f}" if within else "never"
                for r in runs:
                    print(f"| {kind} | {r['n']} | {r['label']} | {r['time_s']:.2f} | {r.get('cpu_s', math.nan):.2f} | "
                          f"{(r['length_m'] or math.nan):.1f} | {r['gap_pct']:.3f} | {r.get('gap_lower_pct', math.nan):.3f} | "
                          f"{to1} | {r['peak_mib']:.0f} | {r.get('load', math.nan):.1f} |")
            low = lower_bounds.get((kind, n))
            if low:
                what = "certified: exact among all" if low["certified_exact"] else "partial: a subset"
                print(f"| {kind} | {low['n']} | lower bound ({what}) | {low['time_s']:.2f} | {low['cpu_s']:.1f} | {low['lower_m']:.1f} | | | | "
                      f"{low['peak_mib']:.0f} | {low.get('load', math.nan):.1f} |")
    import numpy as np

    for kind in args.kinds.split(","):
        ours = [r for r in rows if r["kind"] == kind and r["method"] == "ours" and r.get("budget_s") is None and "error" not in r]
        if len(ours) >= 2:
            slope = np.polyfit(np.log([r["n"] for r in ours]), np.log([r["time_s"] for r in ours]), 1)[0]
            print(f"\n{kind}: log-log slope of our planning time vs buildings: {slope:.2f} (1.0 = linear)")
    now = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    print(f"\ncommit measured: {commit}{' + uncommitted changes' if dirty else ''}"
          f"{'' if now == commit else f' (HEAD moved to {now} during the run)'}; "
          f"load average at the end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.stdout.flush()
    os._exit(main())
