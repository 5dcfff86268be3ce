"""Run mealpy optimisers on the swarm planner's cost, in mealpy's own environment.

mealpy 3.0.3 pins numpy < 2, so ``tools/bench_planners.py`` runs this file with the
Python of a separate virtual environment (numpy 1.26 + mealpy). It imports only
numpy-and-scipy parts of pso_mission (scenario, world, energy, the swarm's cost), which
work with either numpy. Input: one JSON object on stdin::

    {"scenario": <scenario JSON>, "jobs": [{"algo": "GWO", "seed": 0}, ...],
     "pop": 30, "epochs": 100, "max_fe": 3000, "n_waypoints": 6}

Each run stops after ``max_fe`` cost evaluations (mealpy's own counter), so every
algorithm gets the same evaluation budget whatever its per-epoch cost.

Output: one JSON line per job with distance_m, feasible, time_s, nfev.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
from mealpy import CSO, DE, GWO, PSO, SSA, FloatVar

from pso_mission.planners.base import check_path
from pso_mission.planners.swarm import _bounds, _cost, _decode, _Setup
from pso_mission.errors import InfeasibleError
from pso_mission.planning.scenario import scenario_from_dict

ALGORITHMS = {
    "GWO": lambda epochs, pop: GWO.OriginalGWO(epoch=epochs, pop_size=pop),
    "DE": lambda epochs, pop: DE.OriginalDE(epoch=epochs, pop_size=pop),
    "SSA": lambda epochs, pop: SSA.OriginalSSA(epoch=epochs, pop_size=pop),
    "CSO": lambda epochs, pop: CSO.OriginalCSO(epoch=epochs, pop_size=pop),
    "PSO": lambda epochs, pop: PSO.OriginalPSO(epoch=epochs, pop_size=pop),
}


def main() -> int:
    job = json.load(sys.stdin)
    problem = scenario_from_dict(job["scenario"]).problem
    setup = _Setup.of(problem)
    k = int(job["n_waypoints"])
    lo, hi = _bounds(setup, k)
    for item in job["jobs"]:
        counter = {"n": 0}

        def objective(x):
            counter["n"] += 1
            return float(_cost(setup, _decode(setup, np.asarray(x, dtype=float)[None], k))[0][0])

        model = ALGORITHMS[item["algo"]](int(job["epochs"]), int(job["pop"]))
        spec = {"obj_func": objective, "bounds": FloatVar(lb=lo.tolist(), ub=hi.tolist()), "minmax": "min", "log_to": None}
        t0 = time.perf_counter()
        best = model.solve(spec, seed=int(item["seed"]), termination={"max_fe": int(job["max_fe"])})
        elapsed = time.perf_counter() - t0
        path = _decode(setup, np.asarray(best.solution, dtype=float)[None], k)[0]
        try:
            check_path(problem, path)
            feasible = bool(problem.region.satisfied(path[-1:])[0])
        except InfeasibleError:
            feasible = False
        distance = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        print(json.dumps({"algo": item["algo"], "seed": item["seed"], "distance_m": distance, "feasible": feasible,
                          "time_s": elapsed, "nfev": counter["n"]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
