"""What the planner's objective changes (issue #17): the paper's energy vs predicted time.

Plans the paper's scenarios I-III and the shipped city with the swarm planner twice --
``objective=energy`` (the paper's distance-based energy, the default) and
``objective=time`` (predicted flight time on each autopilot's default limits) -- builds the
trajectory a mission would fly, and prints for each: distance, the paper's energy and
time (d / v), and the predicted time to the serving point on ArduCopter and PX4.

    python tools/bench_objectives.py [--seeds 3]

``objective=time`` is planned once per autopilot (its default limits). The estimate
columns are the swarm's fast cost (:func:`~pso_mission.mavlink.flighttime.batch_time_s`)
of the same trajectory against the full model: the swarm searches with it, and the full
model picks the final route among the refined ones and the shortest.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pso_mission.mavlink import flighttime as ft  # noqa: E402
from pso_mission.model.geojson import load_obstacles  # noqa: E402
from pso_mission.planners import plan  # noqa: E402
from pso_mission.planning.scenario import load_scenario  # noqa: E402
from pso_mission.planning.trajectory import TrajectoryOptions, build_trajectory  # noqa: E402


def _city_problem():
    """The city example's problem, as ``plan --home ... --user ... --obstacles city.geojson`` builds it."""
    from pso_mission.mavlink.mission import Autopilot, Mission  # noqa: F401
    from pso_mission.model.geodesy import GeoPoint  # noqa: F401
    from pso_mission.planning.contract import plan_from_metadata
    from pso_mission.mavlink.files import read_mission

    mission = read_mission(ROOT / "missions" / "city" / "city-px4.plan")
    return plan_from_metadata(mission.metadata).problem


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=1, help="seeds per case (default 1)")
    args = p.parse_args(argv)
    cases = [(name, load_scenario(name).problem) for name in ("paper-1", "paper-2", "paper-3")]
    cases.append(("city", _city_problem()))
    limits = {a: ft.autopilot_defaults(a) for a in ("ardupilot", "px4")}
    runs = [("energy", None), ("time", "ardupilot"), ("time", "px4")]
    print(f"{'case':8} {'objective':15} {'seed':>4} {'dist m':>8} {'paper E J':>10} {'paper t s':>9} "
          f"{'ArduCopter s':>12} {'PX4 s':>7} {'estimate s':>10} {'est err %':>9} {'plan s':>7}")
    worse = []
    for name, problem in cases:
        for seed in range(args.seeds):
            by_run = {}
            for objective, autopilot in runs:
                options = {"objective": objective} if autopilot is None else {"objective": objective, "autopilot": autopilot}
                t0 = time.perf_counter()
                result = plan(problem, "swarm", rng=seed, options=options)
                planning_s = time.perf_counter() - t0
                flown = build_trajectory(result.path_enu, problem.world,
                                         TrajectoryOptions(climb_limit_deg=problem.climb_limit_deg)).path_enu
                metrics = problem.metrics(flown)
                predicted = {a: ft.predict_flight(flown, lim, speed_m_s=problem.speed_m_s).time_to_serving_s
                             for a, lim in limits.items()}
                by_run[(objective, autopilot)] = predicted
                label = objective if autopilot is None else f"{objective} ({autopilot})"
                if autopilot is None:
                    estimate, error = "", ""
                else:
                    # the swarm's fast estimate of the same trajectory, against the full model
                    est = float(ft.batch_time_s(flown, limits[autopilot], problem.speed_m_s))
                    estimate, error = f"{est:10.1f}", f"{100 * (est - predicted[autopilot]) / predicted[autopilot]:+9.1f}"
                print(f"{name:8} {label:15} {seed:4d} {metrics.distance_m:8.1f} {metrics.energy_j:10.1f} "
                      f"{metrics.time_s:9.2f} {predicted['ardupilot']:12.1f} {predicted['px4']:7.1f} {estimate:>10} "
                      f"{error:>9} {planning_s:7.2f}", flush=True)
            for autopilot in ("ardupilot", "px4"):
                gain = by_run[("energy", None)][autopilot] - by_run[("time", autopilot)][autopilot]
                if gain < -1e-6:
                    worse.append(f"{name} seed {seed} on {autopilot}: {gain:+.1f} s")
    print("objective time vs energy, predicted on its own autopilot: "
          + ("never slower" if not worse else "slower in " + "; ".join(worse)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
