"""Planner safety over many seeded random city maps, judged by an independent checker.

    python tools/safety_check.py [--maps 1000] [--planners swarm,paper] [--clearance 5]

For each map: every planner either returns a path that shapely (tests/independent.py,
no code shared with pso_mission.model.world) finds collision-free with the clearance, or
raises InfeasibleError with a message. A colliding path, or any other exception,
is a failure: exit status 1.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from independent import collisions  # noqa: E402
from pso_mission.model import channel as ch  # noqa: E402
from pso_mission.model.endpoint import Requirement  # noqa: E402
from pso_mission.errors import InfeasibleError, InputError  # noqa: E402
from pso_mission.planners import PlanProblem, plan, planner_names  # noqa: E402
from pso_mission.model.world import Clearance, World  # noqa: E402


def random_problem(rng: np.random.Generator, clearance_m: float, n_obstacles: int) -> PlanProblem:
    from pso_mission.model.citygen import random_city

    start = np.array([*rng.uniform(0, 2000, 2), float(rng.choice([0.0, 120.0]))])
    user = np.array([*rng.uniform(0, 2000, 2), 0.0])
    keep = [(start[0], start[1], clearance_m + 5.0), (user[0], user[1], 5.0)]
    city = random_city(rng, n_obstacles, 2000.0, keep_clear_m=keep)
    world = World(city.obstacles, Clearance(clearance_m, clearance_m), ((0.0, 2000.0), (0.0, 2000.0)))
    return PlanProblem(
        world=world,
        start_enu=tuple(start),
        user_enu=tuple(user),
        channel=ch.preset("default"),
        requirement=Requirement("min_plos", float(rng.uniform(0.6, 0.85))),
        altitude_m=120.0,
        speed_m_s=10.0,
        climb_limit_deg=float(rng.choice([30.0, 90.0])),
        time_limit_s=10.0,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--planners", default=",".join(n for n in ("swarm", "paper") if n in planner_names()))
    parser.add_argument("--clearance", type=float, default=5.0)
    parser.add_argument("--obstacles", type=int, default=60)
    args = parser.parse_args(argv)
    planners = args.planners.split(",")
    root = np.random.SeedSequence(args.seed)
    counts = {name: Counter() for name in planners}
    failures: list[str] = []
    t0 = time.perf_counter()
    for index, child in enumerate(root.spawn(args.maps)):
        problem = random_problem(np.random.default_rng(child), args.clearance, args.obstacles)
        for name in planners:
            try:
                result = plan(problem, name, rng=np.random.default_rng(child.spawn(1)[0]))
            except (InfeasibleError, InputError) as exc:
                counts[name]["infeasible: " + type(exc).__name__] += 1
                continue
            except Exception as exc:  # noqa: BLE001
                counts[name]["CRASHED"] += 1
                failures.append(f"map {index} {name}: {type(exc).__name__}: {exc}")
                continue
            hits = collisions(problem.world, result.path_enu)
            if hits:
                counts[name]["COLLIDING"] += 1
                failures.append(f"map {index} {name}: path enters obstacles {hits}")
            else:
                counts[name]["safe path"] += 1
        if (index + 1) % 100 == 0:
            print(f"  {index + 1}/{args.maps} maps, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    print(f"{args.maps} seeded random maps (seed {args.seed}), {args.obstacles} obstacles, clearance {args.clearance:g} m, "
          f"{time.perf_counter() - t0:.0f} s")
    for name in planners:
        print(f"  {name:8} " + ", ".join(f"{k}: {v}" for k, v in sorted(counts[name].items())))
    for line in failures[:20]:
        print("  FAIL " + line)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
