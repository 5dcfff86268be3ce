"""``pso-mission plan``: plan a path for a scenario and print a Table-5-like summary."""

from __future__ import annotations

import argparse

import numpy as np

from ..planners import plan, planner_names, problem_from_scenario
from ..atomic import check_writable
from ..report import build_report, write_report
from ..scenario import Scenario, load_scenario

DEFAULT_PLANNER = "paper"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan a path into the serving region and report it")
    p.add_argument("--scenario", required=True, metavar="NAME|FILE", help="built-in name (paper-1) or scenario .json")
    p.add_argument("--planner", default=DEFAULT_PLANNER, help=f"one of {', '.join(planner_names())} (default {DEFAULT_PLANNER})")
    p.add_argument("--seed", type=int, default=0, help="random seed; the same seed reproduces the plan (default 0)")
    p.add_argument("--report", metavar="FILE.json", help="write the plan report (JSON)")
    p.set_defaults(func=run)


def _table(scenario: Scenario, report: dict) -> str:
    rows = [
        ("energy (J)", report["energy_j"], "{:.2f}"),
        ("distance (m)", report["distance_m"], "{:.2f}"),
        ("time (s)", report["time_s"], "{:.2f}"),
        ("rate (Mbit/s)", report["rate_mbps_endpoint"], "{:.2f}"),
        ("rate / rate at B", report["rate_fraction_endpoint"], "{:.4f}"),
        ("P_LoS at endpoint", report["plos_endpoint"], "{:.4f}"),
    ]
    table5 = scenario.extra.get("paper_table5", {})
    paper_cols = [k for k in table5 if k != "columns"]
    header = f"{'':20}{'this run (' + report['planner'] + ')':>22}" + "".join(f"{'paper ' + c:>22}" for c in paper_cols)
    lines = [header]
    for index, (label, value, fmt) in enumerate(rows):
        line = f"{label:20}{fmt.format(value):>22}"
        for col in paper_cols:
            cell = f"{table5[col][index]:g}" if index < 4 else "-"
            line += f"{cell:>22}"
        lines.append(line)
    end = report["endpoint_enu"]
    lines.append(f"{'endpoint (m)':20}{'(%.0f, %.0f, %.0f)' % tuple(end):>22}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.report:
        check_writable(args.report)
    scenario = load_scenario(args.scenario)
    problem = problem_from_scenario(scenario)
    result = plan(problem, args.planner, rng=np.random.default_rng(args.seed), seed=args.seed)
    report = build_report(problem, result, scenario.origin, scenario=scenario.name)
    if args.report:
        write_report(args.report, report)
    print(
        f"{scenario.name}: {len(result.path_enu)} nodes, planner {result.planner}, seed {args.seed}, "
        f"requirement {scenario.requirement.describe()}, planned in {result.planning_time_s:.2f} s"
    )
    print(_table(scenario, report))
    if args.report:
        print(f"report written to {args.report}")
    return 0
