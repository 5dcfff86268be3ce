"""``pso-mission plot``: draw a plan report, a flight log or a sweep CSV."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive whole number")
    return value

KINDS = ("report", "flight", "sweep")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="draw a plan report (.json), a flight log (.csv) or a sweep (.csv) as PNG/SVG",
        description=(
            "REPORT.json (pso-mission plan --report): top view, 3D view, altitude profile, P_LoS and rate "
            "along the path. FLIGHT.csv (pso-mission fly): rate and P_LoS against time with the requirement, "
            "and the track on the map. SWEEP.csv (pso-mission sweep): energy, distance, time and rate "
            "against user location. Needs matplotlib: pip install \"pso-mission[plot]\".\n\n"
            "examples:\n"
            "  pso-mission plot plan.json\n"
            "  pso-mission plot flight.csv --report plan.json --out flight.svg\n"
            "  pso-mission plot sweep-paper-2.csv --title 'paper scenario II'"
        ),
    )
    p.add_argument("input", metavar="REPORT.json|FLIGHT.csv|SWEEP.csv", help="what to draw")
    p.add_argument("--out", metavar="FILE.png|FILE.svg", help="figure file (default: the input with .png)")
    p.add_argument("--report", metavar="REPORT.json", help="flight log only: draw the plan's obstacles and path under the track")
    p.add_argument(
        "--requirement",
        metavar="KIND=VALUE",
        help="flight log only: the requirement line, e.g. min_plos=0.83, min_rate_fraction=0.9 or min_rate_mbps=15 "
             "(default: the log's '# requirement:' header, which 'pso-mission fly' writes, else the --report plan's)",
    )
    p.add_argument("--title", help="sweep only: figure title (default: the scenario name)")
    p.add_argument("--dpi", type=positive_int, default=110, help="PNG resolution, dots per inch (default 110)")
    p.set_defaults(func=run)


def _kind(path: Path) -> str:
    if path.suffix.lower() == ".json":
        return "report"
    if path.suffix.lower() == ".csv":
        try:
            with path.open(encoding="utf-8") as handle:
                header = next((line for line in handle if line.strip() and not line.startswith("#")), "")
        except (OSError, UnicodeDecodeError):
            return "flight"  # the flight reader gives the precise error
        names = {name.strip() for name in header.split(",")}
        return "sweep" if {"planner", "user_x_m", "status"} <= names else "flight"
    raise InputError(f"cannot tell what {path} is: give a report .json, a flight log .csv or a sweep .csv")


def _is_multi(path: Path) -> bool:
    import json

    from ..multi.report import is_multi_report

    try:
        return is_multi_report(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, ValueError):
        return False  # the report reader gives the precise error


def _uav_of(columns, report, candidates) -> int:
    """Which UAV of a fleet report flew this log: the one whose stops the log passes closest."""
    from ..multi.flightservice import flown_service

    def score(u: int) -> float:
        return sum(s.held_s for s in flown_service(columns, report, uav=u))

    return max(candidates, key=score) if candidates else 0


def run(args: argparse.Namespace) -> int:
    from .. import plot
    from ..atomic import check_writable
    from ..model.endpoint import Requirement
    from ..vehicle.flightlog import read_csv
    from ..report import read_report

    plot.require_matplotlib()
    source = Path(args.input)
    if not source.is_file():
        raise InputError(f"{source} does not exist: check the path")
    out = Path(args.out) if args.out else source.with_suffix(".png")
    if out.suffix.lower().lstrip(".") not in plot.FIGURE_FORMATS:
        raise InputError(f"--out {out} must end in {', '.join('.' + f for f in plot.FIGURE_FORMATS)}")
    check_writable(out)
    kind = _kind(source)
    if kind != "flight" and (args.report or args.requirement):
        raise InputError("--report and --requirement apply to a flight log .csv only")
    if kind == "report" and _is_multi(source):  # several users: pso_mission.multi.figures
        from ..multi.figures import tour_figure
        from ..jsonfile import read_json_file

        figure = tour_figure(read_json_file(source, "report"))
    elif kind == "report":
        figure = plot.report_figure(read_report(source))
    elif kind == "sweep":
        from ..sweep import read_rows_csv

        rows = read_rows_csv(source)
        figure = plot.sweep_figure(rows, title=args.title or str(rows[0].get("scenario") or source.stem))
    elif args.report and _is_multi(Path(args.report)):  # a flight of a several-users mission: each user's link
        from ..jsonfile import read_json_file
        from ..multi.figures import flight_users_figure

        if args.requirement:
            raise InputError("--requirement does not apply with a several-users report: each user has its own")
        data = read_json_file(args.report, "report")
        log = read_csv(source)
        uavs = [u for u, uav in enumerate(data["uavs"]) if uav["services"]]
        figure = flight_users_figure(log.columns, data, uav=_uav_of(log.columns, data, uavs))
    else:
        log = read_csv(source)
        report = read_report(args.report) if args.report else None
        requirement = Requirement.parse(args.requirement) if args.requirement else None
        figure = plot.flight_figure(log, report=report, requirement=requirement)
    plot.save_figure(figure, out, dpi=args.dpi)
    print(f"{kind} figure written to {out}")
    return 0
