"""Peak memory and time with many obstacles: pso-mission's world vs a shapely STRtree.

    python tools/bench_memory.py [--obstacles 10000] [--segments 20000]

Each case runs in a fresh Python process and reports its peak resident set size
(``ru_maxrss``) above a bare-import baseline, so the figures do not mix. Cases:

- ``world``: build a seeded random city (pso_mission.model.citygen), compile it, answer
  ``--segments`` exact segment queries (World.segments_blocked, grid index).
- ``shapely``: the same footprints in a shapely 2 STRtree, the same segments as
  LineStrings, ``query(..., predicate="intersects")`` (2-D only: the peer).
- ``plan-swarm`` / ``plan-paper``: one plan on that city (time limit 60 s).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CASE = r'''
import json, resource, sys, time
sys.path.insert(0, {root!r})
import numpy as np
from pso_mission.model.citygen import random_city
from pso_mission.model.world import Clearance
case, n_obs, n_seg = {case!r}, {n_obs}, {n_seg}
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
rng = np.random.default_rng(0)
t0 = time.perf_counter()
world = random_city(rng, n_obs, keep_clear_m=[(20.0, 20.0, 30.0), (1980.0, 1980.0, 30.0)]).with_clearance(Clearance(5.0, 5.0))
built = time.perf_counter() - t0
a = np.column_stack([rng.uniform(0, 2000, (n_seg, 2)), rng.uniform(0, 300, n_seg)])
b = a + np.column_stack([rng.uniform(-100, 100, (n_seg, 2)), rng.uniform(-20, 20, n_seg)])
t0 = time.perf_counter()
if case == "world":
    blocked = world.segments_blocked(a, b)
    extra = {{"blocked": int(blocked.sum())}}
elif case == "shapely":
    import shapely
    from shapely.geometry import Point, Polygon
    from pso_mission.model.world import Cylinder
    geoms = [Point(o.center_m).buffer(o.radius_m + 5.0, quad_segs=16) if isinstance(o, Cylinder)
             else Polygon(o.vertices_m).buffer(5.0, quad_segs=16) for o in world.obstacles]
    tree = shapely.STRtree(geoms)
    lines = shapely.linestrings(np.stack([a[:, :2], b[:, :2]], axis=1))
    pairs = tree.query(lines, predicate="intersects")
    extra = {{"pairs_2d": int(pairs.shape[1])}}
else:
    from pso_mission.model import channel as ch
    from pso_mission.model.endpoint import Requirement
    from pso_mission.planners import PlanProblem, plan
    # start above the tallest building (300 m): the case measures memory, not a take-off puzzle
    problem = PlanProblem(world=world, start_enu=(20.0, 20.0, 320.0), user_enu=(1980.0, 1980.0, 0.0),
                          channel=ch.preset("default"), requirement=Requirement("min_plos", 0.75), altitude_m=320.0,
                          climb_limit_deg=30.0, time_limit_s=60.0)
    result = plan(problem, case.split("-")[1], rng=0)
    extra = {{"distance_m": round(float(result.metrics(problem).distance_m), 1)}}
elapsed = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({{"case": case, "obstacles": len(world.obstacles), "build_s": built, "run_s": elapsed,
                  "peak_mib": peak / 1024, "above_import_mib": (peak - base) / 1024, **extra}}))
'''


def run_case(case: str, n_obs: int, n_seg: int) -> dict:
    code = CASE.format(root=str(ROOT), case=case, n_obs=n_obs, n_seg=n_seg)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        return {"case": case, "error": proc.stderr.strip().splitlines()[-1] if proc.stderr else "failed"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--obstacles", type=int, default=10_000)
    parser.add_argument("--segments", type=int, default=20_000)
    parser.add_argument("--cases", default="world,shapely,plan-paper,plan-swarm")
    args = parser.parse_args(argv)
    print(f"{args.obstacles} obstacles requested, {args.segments} segment queries, one process per case")
    print(f"{'case':12}{'obstacles':>10}{'build s':>9}{'run s':>9}{'peak MiB':>10}{'above import':>14}  result")
    for case in args.cases.split(","):
        r = run_case(case, args.obstacles, args.segments)
        if "error" in r:
            print(f"{case:12}  error: {r['error']}")
            continue
        rest = {k: v for k, v in r.items() if k not in {"case", "obstacles", "build_s", "run_s", "peak_mib", "above_import_mib"}}
        print(f"{case:12}{r['obstacles']:>10}{r['build_s']:>9.2f}{r['run_s']:>9.2f}{r['peak_mib']:>10.1f}"
              f"{r['above_import_mib']:>14.1f}  {rest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
