"""Planning time of the swarm planner against the number of obstacles (the spatial index).

Random city maps of 2 x 2 km (``pso_mission.citygen.random_city``, 20 % built up,
heights 50-400 m, flat at 200 m) with 10 ... 1000 obstacles; for each count, the
median over ``--seeds`` maps of the swarm planner's wall time and the time of one
batch of 10,000 random 100-m segment tests, with and without the grid index. Prints a
table and a text curve (time per obstacle count), and the log-log slope (1 = linear).

    python tools/bench_scaling.py            # counts 10, 30, 100, 300, 1000; 3 seeds
    python tools/bench_scaling.py --quick    # counts 10, 100, 1000; 1 seed
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import pso_mission.world as world_mod  # noqa: E402
from pso_mission.citygen import random_city  # noqa: E402
from pso_mission.planners import plan  # noqa: E402
from pso_mission.planners.base import PlanProblem  # noqa: E402
from pso_mission.scenario import load_scenario  # noqa: E402
from pso_mission.world import World  # noqa: E402


def problem_for(world: World) -> PlanProblem:
    paper = load_scenario("paper-1")
    return PlanProblem(world=world, start_enu=(100.0, 100.0, 200.0), user_enu=(1850.0, 1850.0, 0.0),
                       channel=paper.problem.channel, requirement=paper.problem.requirement, altitude_m=200.0,
                       energy=paper.problem.energy)


def segment_time(world: World, rng: np.random.Generator, use_index: bool) -> float:
    a = np.column_stack([rng.uniform(0, 2000, (10_000, 2)), np.full(10_000, 200.0)])
    b = a + np.column_stack([rng.normal(0, 100, (10_000, 2)), np.zeros(10_000)])
    saved = world_mod.INDEX_MIN_OBJECTS
    world_mod.INDEX_MIN_OBJECTS = saved if use_index else 10**9
    try:
        fresh = World(world.obstacles, world.clearance, world.area_m)
        fresh.segments_blocked(a[:10], b[:10])  # compile the arrays outside the timing
        t0 = time.perf_counter()
        fresh.segments_blocked(a, b)
        return time.perf_counter() - t0
    finally:
        world_mod.INDEX_MIN_OBJECTS = saved


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seeds", type=int, default=None)
    args = parser.parse_args(argv)
    counts = [10, 100, 1000] if args.quick else [10, 30, 100, 300, 1000]
    n_seeds = args.seeds or (1 if args.quick else 3)
    rows = []
    for n in counts:
        plan_t, seg_idx, seg_all, n_real = [], [], [], []
        for seed in range(n_seeds):
            rng = np.random.default_rng(seed)
            world = random_city(rng, n, keep_clear_m=[(100, 100, 30), (1850, 1850, 30)], height_range_m=(50.0, 400.0))
            n_real.append(len(world.obstacles))
            t0 = time.perf_counter()
            plan(problem_for(world), "swarm", rng=seed)
            plan_t.append(time.perf_counter() - t0)
            seg_idx.append(segment_time(world, rng, True))
            seg_all.append(segment_time(world, rng, False))
        rows.append((int(np.median(n_real)), float(np.median(plan_t)), float(np.median(seg_idx)), float(np.median(seg_all))))
        print(f"{rows[-1][0]:5d} obstacles: plan {rows[-1][1]:.3f} s, 10k segments {rows[-1][2] * 1e3:.1f} ms "
              f"(index) / {rows[-1][3] * 1e3:.1f} ms (all pairs)", flush=True)
    print("\n| obstacles | swarm plan (s) | 10k segment tests, index (ms) | all pairs (ms) |")
    print("|---|---|---|---|")
    for n, p, si, sa in rows:
        print(f"| {n} | {p:.3f} | {si * 1e3:.1f} | {sa * 1e3:.1f} |")
    print("\nswarm planning time (each # = 0.05 s):")
    for n, p, _, _ in rows:
        print(f"{n:5d} | {'#' * max(1, round(p / 0.05))} {p:.2f} s")
    n = np.log([r[0] for r in rows])
    slope_plan = np.polyfit(n, np.log([r[1] for r in rows]), 1)[0]
    slope_seg = np.polyfit(n, np.log([r[2] for r in rows]), 1)[0]
    print(f"\nlog-log slope: planning time {slope_plan:.2f}, segment tests {slope_seg:.2f} (1.0 = linear)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
