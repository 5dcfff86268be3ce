"""Benchmark the planners against the reference solver, in one run.

Cases: paper-1/2/3 at tau = 0.83 with clearance 0 and 10 m (``--seeds`` seeds each),
and ``--maps`` seeded random city maps (40 obstacles, cylinders and prisms mixed,
2 x 2 km, flat at 200 m, one seed per map).

Methods: swarm (ours, default options, and at each ``--budgets`` wall time), paper,
direct, OMPL BIT* and RRT* (same wall-time budgets as ours, exact motion checks with the
world's segment test), pyswarms GlobalBestPSO on our cost (48 particles x 60
iterations, our encoding, no refinement), and mealpy GWO, DE, SSA, CSO, PSO on our
cost (population 30, 3,000 cost evaluations, the paper's Table 6 comparators). mealpy pins numpy < 2: it runs in a
separate virtual environment (``--mealpy-python``, or one created once under
``~/.cache/pso-mission/mealpy-venv`` with ``python -m venv`` + ``pip install
mealpy==3.0.3``) through ``tools/mealpy_worker.py``.

Gap = (distance - reference) / reference, where the reference is the 2D optimum's
feasible (circumscribed) length, or in 3D the best feasible reference path (upper
bound). Prints per-method medians and writes CSV + Markdown to ``--out``.

    python tools/bench_planners.py --quick          # a few minutes
    python tools/bench_planners.py                  # full: 20 seeds, 50 maps
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pso_mission.model.citygen import random_city  # noqa: E402
from pso_mission.errors import InfeasibleError, PsoMissionError  # noqa: E402
from pso_mission.model.geodesy import GeoPoint  # noqa: E402
from pso_mission.planners import plan  # noqa: E402
from pso_mission.planners.base import check_path  # noqa: E402
from pso_mission.planners.reference import reference_solution  # noqa: E402
from pso_mission.planners.swarm import _bounds, _cost, _decode, _Setup  # noqa: E402
from pso_mission.planning.scenario import Scenario, load_scenario, scenario_to_dict  # noqa: E402
from pso_mission.model.world import Clearance  # noqa: E402

MEALPY_ALGOS = ["GWO", "DE", "SSA", "CSO", "PSO"]


# -- cases -----------------------------------------------------------------------------


def paper_cases(n_seeds: int):
    for name in ("paper-1", "paper-2", "paper-3"):
        for clearance in (0.0, 10.0):
            base = load_scenario(name)
            scenario = base.with_problem(world=base.problem.world.with_clearance(Clearance(clearance, clearance)))
            yield f"{name}/c{clearance:g}", scenario, list(range(n_seeds))


def random_cases(n_maps: int):
    paper = load_scenario("paper-1")
    for index in range(n_maps):
        rng = np.random.default_rng(10_000 + index)
        start = (100.0, 100.0, 200.0)
        user = tuple(rng.uniform(1400.0, 1900.0, 2)) + (0.0,)
        world = random_city(
            rng, 40, keep_clear_m=[(start[0], start[1], 40.0), (user[0], user[1], 40.0)], height_range_m=(50.0, 400.0)
        )
        scenario = Scenario(
            name=f"city-{index}",
            problem=replace(paper.problem, start_enu=start, user_enu=user, altitude_m=200.0, world=world,
                            altitude_limits_m=None),
        )
        yield f"city-{index}", scenario, [index]


# -- methods ---------------------------------------------------------------------------


def run_ours(problem, name, seed, options):
    t0 = time.perf_counter()
    try:
        result = plan(problem, name, rng=seed, options=options)
    except PsoMissionError as exc:
        return dict(distance_m=math.nan, feasible=False, time_s=time.perf_counter() - t0, nfev=0, error=str(exc)[:80])
    return dict(distance_m=result.metrics(problem).distance_m, feasible=True, time_s=result.planning_time_s, nfev=result.nfev)


def _ompl_available():
    try:
        from ompl import base as ob, geometric as og, util as ou  # noqa: F401

        return None
    except Exception as exc:  # pragma: no cover - reported in the output
        return f"ompl does not import: {exc}"


def run_ompl(problem, planner_name, seed, budget_s):
    """BIT* or RRT* with exact motion checks (the world's segment test)."""
    from ompl import base as ob, geometric as og, util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)
    world, region = problem.world, problem.region
    flat = abs(problem.start[2] - problem.altitude_m) < 1e-9
    dim = 2 if flat else 3
    z_fixed = problem.altitude_m
    (x0, x1), (y0, y1) = world.area_m
    z_lo, z_hi = min(problem.start[2], z_fixed), max(problem.start[2], z_fixed)
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i, (lo, hi) in enumerate([(x0, x1), (y0, y1), (z_lo, z_hi)][:dim]):
        bounds.setLow(i, lo)
        bounds.setHigh(i, hi)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    counter = {"n": 0}

    def point(s):
        return np.array([s[0], s[1], s[2] if dim == 3 else z_fixed])

    def valid(s):
        counter["n"] += 1
        return not bool(world.points_blocked(point(s)[None])[0])

    class Motion(ob.MotionValidator):
        def checkMotion(self, s1, s2, *args):
            counter["n"] += 1
            return not bool(world.segments_blocked(point(s1)[None], point(s2)[None])[0])

    si.setStateValidityChecker(valid)
    motion = Motion(si)
    si.setMotionValidator(motion)
    si.setup()
    radius = region.radius_at(z_fixed) * (1 - 1e-9)
    b_xy = problem.user[:2]
    rng = np.random.default_rng(seed)

    class Goal(ob.GoalSampleableRegion):
        def __init__(self, si_):
            super().__init__(si_)
            self.setThreshold(1e-6)

        def distanceGoal(self, s):
            dh = max(0.0, math.hypot(s[0] - b_xy[0], s[1] - b_xy[1]) - radius)
            return math.hypot(dh, (s[2] - z_fixed) if dim == 3 else 0.0)

        def sampleGoal(self, s):
            for _ in range(100):
                r, a = radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
                p = np.array([b_xy[0] + r * math.cos(a), b_xy[1] + r * math.sin(a), z_fixed])
                if not world.points_blocked(p[None])[0]:
                    break
            s[0], s[1] = float(p[0]), float(p[1])
            if dim == 3:
                s[2] = float(p[2])

        def maxSampleCount(self):
            return 32  # BIT*'s informed sampler treats every goal sample as a subset

    pdef = ob.ProblemDefinition(si)
    start = space.allocState()
    for i in range(dim):
        start[i] = float(problem.start[i])
    pdef.addStartState(start)
    goal = Goal(si)
    pdef.setGoal(goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = {"bitstar": og.BITstar, "rrtstar": og.RRTstar}[planner_name](si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    t0 = time.perf_counter()
    planner.solve(float(budget_s))
    elapsed = time.perf_counter() - t0
    if not pdef.hasExactSolution():
        return dict(distance_m=math.nan, feasible=False, time_s=elapsed, nfev=counter["n"], error="no solution in budget")
    path_obj = pdef.getSolutionPath()
    path = np.array([point(path_obj.getState(i)) for i in range(path_obj.getStateCount())])
    feasible = _valid(problem, path)
    return dict(distance_m=_length(path), feasible=feasible, time_s=elapsed, nfev=counter["n"])


def run_pyswarms(problem, seed, n_waypoints=6):
    import pyswarms

    setup = _Setup.of(problem)
    lo, hi = _bounds(setup, n_waypoints)
    counter = {"n": 0}

    def objective(x):
        counter["n"] += len(x)
        return _cost(setup, _decode(setup, x, n_waypoints))[0]

    np.random.seed(seed)  # pyswarms draws from numpy's global generator
    optimizer = pyswarms.single.GlobalBestPSO(
        n_particles=48, dimensions=len(lo), options={"c1": 1.5, "c2": 1.5, "w": 0.72}, bounds=(lo, hi)
    )
    t0 = time.perf_counter()
    _, best = optimizer.optimize(objective, iters=60, verbose=False)
    elapsed = time.perf_counter() - t0
    path = _decode(setup, np.asarray(best)[None], n_waypoints)[0]
    return dict(distance_m=_length(path), feasible=_valid(problem, path), time_s=elapsed, nfev=counter["n"])


def _length(path):
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def _valid(problem, path):
    try:
        check_path(problem, path)
    except InfeasibleError:
        return False
    return bool(problem.region.satisfied(path[-1:])[0])


def mealpy_python(arg: str | None) -> str:
    if arg:
        return arg
    venv = Path.home() / ".cache" / "pso-mission" / "mealpy-venv"
    python = venv / "bin" / "python"
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", "mealpy==3.0.3"], check=True)
    return str(python)


def run_mealpy(python: str, scenario, seeds, pop=30, max_fe=3000):
    job = {"scenario": scenario_to_dict(scenario), "jobs": [{"algo": a, "seed": s} for s in seeds for a in MEALPY_ALGOS],
           "pop": pop, "epochs": 10 * max_fe // pop, "max_fe": max_fe, "n_waypoints": 6}
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([python, str(ROOT / "tools" / "mealpy_worker.py")], input=json.dumps(job), text=True,
                          capture_output=True, env=env, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"mealpy worker failed: {proc.stderr.strip().splitlines()[-1:]}")
    return [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]


# -- the run ---------------------------------------------------------------------------


def summarise(rows, method_order):
    out = []
    for method in method_order:
        for suite in ("paper", "random"):
            sel = [r for r in rows if r["method"] == method and r["suite"] == suite]
            if not sel:
                continue
            gaps = np.array([r["gap_pct"] for r in sel if r["feasible"]])
            out.append(dict(
                method=method, suite=suite, runs=len(sel), feasible=sum(r["feasible"] for r in sel),
                median_gap_pct=float(np.median(gaps)) if len(gaps) else math.nan,
                worst_gap_pct=float(np.max(gaps)) if len(gaps) else math.nan,
                median_time_s=float(np.median([r["time_s"] for r in sel])),
                median_nfev=float(np.median([r["nfev"] for r in sel])),
            ))
    return out


def markdown(summary, per_case, table5, notes):
    lines = ["| method | suite | runs | feasible | median gap % | worst gap % | median time s | median cost evals |",
             "|---|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {s['method']} | {s['suite']} | {s['runs']} | {s['feasible']} | {s['median_gap_pct']:.3f} | "
                     f"{s['worst_gap_pct']:.3f} | {s['median_time_s']:.3f} | {s['median_nfev']:.0f} |")
    lines += ["", "Swarm (default options) per paper case:", "",
              "| case | reference m | lower bound m | median m | median gap % | worst gap % | feasible | median ms | reference ms |", "|---|---|---|---|---|---|---|---|---|"]
    lines += per_case
    lines += ["", "Paper Table 5 at equal endpoint P_LoS (tau = 0.83, clearance 0):", "",
              "| scenario | paper distance m | lower bound m | swarm median m | verdict |", "|---|---|---|---|---|"]
    lines += table5
    lines += [""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 seeds, 10 maps, budget 0.5 s only")
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--maps", type=int, default=None)
    parser.add_argument("--budgets", default=None, help="comma-separated wall-time budgets in s (default 0.25,0.5,1)")
    parser.add_argument("--mealpy-python", default=None, help="python of an environment with mealpy 3.0.3")
    parser.add_argument("--mealpy-seeds", type=int, default=None, help="seeds per paper case for mealpy (default 3, quick 1)")
    parser.add_argument("--skip-mealpy", action="store_true")
    parser.add_argument("--out", default="bench-results", help="directory for CSV and Markdown")
    parser.add_argument("--methods", default=None,
                        help="comma list among swarm,budgets,ompl,paper,pyswarms,mealpy (default all)")
    parser.add_argument("--suites", default="paper,random", help="comma list among paper,random")
    args = parser.parse_args(argv)
    n_seeds = args.seeds or (3 if args.quick else 20)
    n_maps = args.maps or (10 if args.quick else 50)
    budgets = [float(b) for b in (args.budgets or ("0.5" if args.quick else "0.25,0.5,1")).split(",")]
    mealpy_seeds = args.mealpy_seeds or (1 if args.quick else 3)
    wanted = set((args.methods or "swarm,budgets,ompl,paper,pyswarms,mealpy").split(","))
    if "mealpy" not in wanted:
        args.skip_mealpy = True
    notes = []
    ompl_problem = _ompl_available()
    if ompl_problem:
        notes.append(ompl_problem)
    python = None
    if not args.skip_mealpy:
        try:
            python = mealpy_python(args.mealpy_python)
        except (OSError, subprocess.CalledProcessError) as exc:
            notes.append(f"mealpy skipped: could not make its environment ({exc})")
    rows = []
    per_case, table5 = [], []
    suites = args.suites.split(",")
    cases = ([("paper",) + c for c in paper_cases(n_seeds)] if "paper" in suites else []) + (
        [("random",) + c for c in random_cases(n_maps)] if "random" in suites else [])
    for suite, case, scenario, seeds in cases:
        problem = scenario.problem
        t0 = time.perf_counter()
        ref = reference_solution(problem)
        ref_time = time.perf_counter() - t0
        ref_m = ref.upper_m

        def add(method, seed, r):
            gap = (r["distance_m"] - ref_m) / ref_m * 100 if r["feasible"] and math.isfinite(ref_m) and ref_m > 0 else math.nan
            rows.append(dict(suite=suite, case=case, method=method, seed=seed, reference_m=ref_m, lower_m=ref.lower_m,
                             gap_pct=gap, **{k: r.get(k) for k in ("distance_m", "feasible", "time_s", "nfev")},
                             error=r.get("error", "")))

        if not ref.feasible:
            for seed in seeds:
                r = run_ours(problem, "swarm", seed, {})
                rows.append(dict(suite=suite, case=case, method="swarm", seed=seed, reference_m=ref_m, lower_m=ref.lower_m,
                                 gap_pct=math.nan, distance_m=r["distance_m"], feasible=not r["feasible"], time_s=r["time_s"],
                                 nfev=r["nfev"], error="reference: no path; swarm " + ("raised" if not r["feasible"] else "returned a path!")))
            print(f"{case}: reference finds no path", flush=True)
            continue
        for seed in seeds:
            add("swarm", seed, run_ours(problem, "swarm", seed, {}))
            for b in budgets:
                if "budgets" in wanted:
                    add(f"swarm@{b:g}s", seed, run_ours(problem, "swarm", seed, {"time_budget_s": b}))
                if not ompl_problem and "ompl" in wanted:
                    add(f"bitstar@{b:g}s", seed, run_ompl(problem, "bitstar", seed, b))
                    add(f"rrtstar@{b:g}s", seed, run_ompl(problem, "rrtstar", seed, b))
            if "paper" in wanted:
                for name in ("paper", "direct"):
                    add(name, seed, run_ours(problem, name, seed, {}))
            if "pyswarms" in wanted:
                add("pyswarms", seed, run_pyswarms(problem, seed))
        if python:
            try:
                for r in run_mealpy(python, scenario, seeds[:mealpy_seeds]):
                    add(f"mealpy-{r['algo']}", r["seed"], r)
            except RuntimeError as exc:
                notes.append(f"{case}: {exc}")
        ours = [r for r in rows if r["case"] == case and r["method"] == "swarm"]
        dist = np.array([r["distance_m"] for r in ours])
        gaps = np.array([r["gap_pct"] for r in ours])
        feas = sum(r["feasible"] for r in ours)
        med_t = float(np.median([r["time_s"] for r in ours]))
        print(f"{case}: ref {ref_m:.2f} (lb {ref.lower_m:.2f}, {ref_time:.2f} s) swarm median {np.nanmedian(dist):.2f} "
              f"gap {np.nanmedian(gaps):.3f}% worst {np.nanmax(gaps):.3f}% feasible {feas}/{len(ours)} "
              f"median {med_t * 1e3:.1f} ms", flush=True)
        if suite == "paper":
            per_case.append(f"| {case} | {ref_m:.2f} | {ref.lower_m:.2f} | {np.nanmedian(dist):.2f} | "
                            f"{np.nanmedian(gaps):.3f} | {np.nanmax(gaps):.3f} | {feas}/{len(ours)} | {med_t * 1e3:.1f} | "
                            f"{ref_time * 1e3:.1f} |")
            table = scenario.extra.get("paper_table5", {})
            if case.endswith("/c0"):
                for label, values in table.items():
                    if label == "columns":
                        continue
                    paper_d = values[1]
                    if paper_d < ref.lower_m - 1e-6:
                        verdict = "paper's figure is below the lower bound: impossible at tau = 0.83"
                    elif np.nanmedian(dist) < paper_d:
                        verdict = "swarm shorter"
                    else:
                        verdict = "swarm NOT shorter"
                    table5.append(f"| {case.split('/')[0]} {label} | {paper_d:.2f} | {ref.lower_m:.2f} | {np.nanmedian(dist):.2f} | {verdict} |")
    order = ["swarm"] + [f"swarm@{b:g}s" for b in budgets] + [f"{p}@{b:g}s" for p in ("bitstar", "rrtstar") for b in budgets] + [
        "paper", "direct", "pyswarms"] + [f"mealpy-{a}" for a in MEALPY_ALGOS]
    summary = summarise(rows, order)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "runs.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    notes.append(f"seeds per paper case: {n_seeds}; random maps: {n_maps}; budgets: {budgets}; mealpy seeds per case: {mealpy_seeds}")
    text = markdown(summary, per_case, table5, notes)
    (out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    # ompl's nanobind module reports leaked instances at interpreter exit; skip that noise.
    os._exit(code)
