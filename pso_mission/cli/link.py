"""``pso-mission link``: the link figures for a UAV at one local point."""

from __future__ import annotations

import argparse
import json

import numpy as np

from ..planning.scenario import load_scenario
from .common import add_json_argument, parse_xyz


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "link", help="P_LoS and rate for a UAV at a local point of a scenario",
        description=(
            "The link a UAV at one point would give the scenario's ground user: distance, elevation, line-of-sight "
            "probability, rate and its fraction of the rate at B (above the user), and whether the scenario's "
            "requirement is met there. Coordinates are the scenario's local metres (x east, y north, z up; "
            "negative values allowed).\n\n"
            "examples:\n"
            "  pso-mission link --scenario paper-1 --at 1700,1700,800\n"
            "  pso-mission link --scenario my-site.json --at -100,50,60 --json"
        ),
    )
    p.add_argument("--scenario", required=True, metavar="NAME|FILE",
                   help="built-in scenario name (paper-1, paper-2, paper-3) or scenario .json file")
    p.add_argument("--at", required=True, metavar="X,Y,Z", help="UAV position, local metres (x east, y north, z up)")
    add_json_argument(p, "the link figures")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    problem = scenario.problem
    at = np.array(parse_xyz(args.at, "--at"))
    q = problem.link(at)
    served = bool(problem.service_region.satisfied(at)[0])
    out = {
        "scenario": scenario.name,
        "at_enu": at.tolist(),
        "user_enu": list(problem.user_enu),
        "distance_m": float(q.distance_m[0]),
        "elevation_deg": float(q.elevation_deg[0]),
        "plos": float(q.plos[0]),
        "rate_mbps": float(q.rate_mbps[0]),
        "rate_fraction": float(q.rate_fraction[0]),
        "requirement": problem.requirement.to_dict(),
        "meets_requirement": served,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{scenario.name}: UAV at ({at[0]:g}, {at[1]:g}, {at[2]:g}) m, user at {tuple(problem.user_enu)}")
    print(f"  distance        {out['distance_m']:.4f} m")
    print(f"  elevation       {out['elevation_deg']:.3f} deg")
    print(f"  P_LoS           {out['plos']:.4f}")
    print(f"  rate            {out['rate_mbps']:.3f} Mbit/s ({100 * out['rate_fraction']:.2f} % of the rate at B)")
    print(f"  requirement     {problem.requirement.describe()}: {'met' if served else 'NOT met'}")
    return 0
