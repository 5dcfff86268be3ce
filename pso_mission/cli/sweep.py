"""``pso-mission sweep``: plan for a grid of user locations, in parallel (the paper's Figs 7–8)."""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from .common import planners_help


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="plan for a grid of user locations with several planners; write a CSV and a figure",
        description=(
            "Plans from the scenario's start to users placed on a grid, with each planner and seed, "
            "across the machine's cores (or a Dask cluster). Writes PREFIX.csv (one row per run; "
            "runs without a path, and user locations inside an obstacle (not planned), keep their reason) and PREFIX.png (energy, distance, time and "
            "rate against user location).\n\n"
            "examples:\n"
            "  pso-mission sweep --scenario paper-2\n"
            "  pso-mission sweep --scenario paper-3 --grid 1000:1900:4,1000:1900:4 --planner paper,swarm --seeds 5 "
            "--out sweep3 --format svg"
        ),
    )
    p.add_argument("--scenario", required=True, metavar="NAME|FILE", help="built-in name (paper-2) or scenario .json")
    p.add_argument(
        "--grid",
        metavar="XMIN:XMAX:NX,YMIN:YMAX:NY",
        help="user positions, local metres; an axis may be one number (default: 3 x 3 in the area's north-east quarter)",
    )
    p.add_argument("--planner", metavar="A,B",
                   help=f"comma list of planners: {planners_help()} (default: paper and the default planner)")
    p.add_argument("--seeds", type=int, default=1, metavar="N", help="runs per user location and planner (default 1)")
    p.add_argument("--seed", type=int, default=0, help="root seed; each run's seed is spawned from it (default 0)")
    p.add_argument("--jobs", type=int, metavar="N", help="worker processes (default: every core; 1: no pool)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS (tcp://HOST:PORT); needs pso-mission[dask]")
    p.add_argument("--out", metavar="PREFIX", help="write PREFIX.csv and the figure (default: sweep-SCENARIO)")
    p.add_argument("--format", choices=("png", "svg", "pdf"), default="png", help="figure format: png (bitmap), svg or pdf (vector) (default png)")
    p.add_argument("--no-figure", action="store_true", help="write the CSV only (no matplotlib needed)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _summary(rows: list[dict], planners: list[str]) -> str:
    """Per-planner means over the user locations every planner served (a paired comparison).

    Runs that were not planned because the user stands inside an obstacle are counted
    apart from those with no path.
    """
    from ..sweep import STATUS_TEXT

    by_point: dict[tuple, dict[str, list[dict]]] = {}
    for row in rows:
        by_point.setdefault((row["user_x_m"], row["user_y_m"]), {}).setdefault(row["planner"], []).append(row)
    common = [p for p, runs in by_point.items() if all(any(r["status"] == "ok" for r in runs.get(n, [])) for n in planners)]
    inside = {(r["user_x_m"], r["user_y_m"]) for r in rows if r["status"] == "user_inside_obstacle"}
    head = f"{len(common)} of {len(by_point)} user locations served by every planner"
    if inside:
        head += f" ({len(inside)} with the user inside an obstacle, not planned)"
    lines = [head + "; means over those:"]
    lines.append(f"{'planner':12}{'ok runs':>9}{'no path':>9}{'user inside obstacle':>22}{'distance (m)':>14}"
                 f"{'energy (J)':>12}{'time (s)':>10}{'rate (Mbit/s)':>15}")
    for name in planners:
        mine = [r for r in rows if r["planner"] == name]
        ok = [r for r in mine if r["status"] == "ok" and (r["user_x_m"], r["user_y_m"]) in set(common)]

        def mean(key: str) -> str:
            return f"{sum(r[key] for r in ok) / len(ok):.2f}" if ok else "-"

        n_ok = sum(r["status"] == "ok" for r in mine)
        n_inside = sum(r["status"] == "user_inside_obstacle" for r in mine)
        no_path = len(mine) - n_ok - n_inside
        lines.append(f"{name:12}{n_ok:>9}{no_path:>9}{n_inside:>22}{mean('distance_m'):>14}{mean('energy_j'):>12}"
                     f"{mean('time_s'):>10}{mean('rate_mbps'):>15}")
    reasons: dict[str, int] = {}
    for row in rows:
        if row["status"] != "ok":
            key = f"{STATUS_TEXT.get(row['status'], row['status'])}: {row['message']}"
            reasons[key] = reasons.get(key, 0) + 1
    for reason, count in sorted(reasons.items(), key=lambda kv: -kv[1])[:5]:
        lines.append(f"  {count} x {reason}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..atomic import check_writable
    from ..progress import Progress
    from ..planning.scenario import load_scenario
    from ..sweep import available_workers, default_grid, default_planners, make_jobs, parse_grid, rows_to_csv, run_sweep

    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs {args.jobs} must be at least 1")
    if args.dask and args.jobs is not None:
        raise InputError("--jobs and --dask exclude each other: the Dask cluster decides the workers")
    scenario = load_scenario(args.scenario)
    prefix = args.out or f"sweep-{scenario.name}"
    csv_path = check_writable(f"{prefix}.csv")
    figure_path = None
    if not args.no_figure:
        from ..plot import require_matplotlib

        require_matplotlib()
        figure_path = check_writable(f"{prefix}.{args.format}")
    users = parse_grid(args.grid) if args.grid else default_grid(scenario)
    planners = [p.strip() for p in args.planner.split(",") if p.strip()] if args.planner else default_planners()
    jobs = make_jobs(scenario, users, planners, n_seeds=args.seeds, root_seed=args.seed)
    where = f"Dask at {args.dask}" if args.dask else f"{min(args.jobs or available_workers(), len(jobs))} worker process(es)"
    print(f"{scenario.name}: {len(users)} user locations x {args.seeds} seed(s) x {len(planners)} planner(s) "
          f"= {len(jobs)} runs on {where}")
    sys.stdout.flush()
    with Progress(len(jobs), "sweep", enabled=False if args.quiet else None) as bar:
        rows = run_sweep(scenario, jobs, workers=args.jobs, dask_address=args.dask, on_done=lambda _row: bar.update())
    rows_to_csv(csv_path, rows)
    print(_summary(rows, planners))
    print(f"rows written to {csv_path}")
    if figure_path is not None:
        from ..plot import save_figure, sweep_figure

        save_figure(sweep_figure(rows, title=scenario.name), figure_path)
        print(f"figure written to {figure_path}")
    if not any(r["status"] == "ok" for r in rows):
        from . import ExitCode

        print("pso-mission: error: no run of the sweep found a path (see the CSV's message column)", file=sys.stderr)
        return int(ExitCode.INFEASIBLE)
    return 0
