"""``pso-mission plan`` with several users: one hover point, in turn, or a fleet.

Entered from ``plan`` when more than one user is given (``--user`` repeated or
``--users FILE``), or with ``--serve sequential`` or ``--uavs N``. The library does the
work (:mod:`pso_mission.multi`); this module parses, calls, prints and writes.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..atomic import atomic_write_text, check_writable, is_stdout
from ..errors import InfeasibleError, InputError
from ..mavlink.files import write_mission
from ..model.geodesy import GeoPoint, enu_to_geodetic, geodetic_to_enu, parse_lat_lon
from ..planning.contract import Plan, PlanResult
from ..mavlink.missionbuild import MissionOptions, build_mission, mission_metadata
from ..multi import ServeProblem, common_hover_point, plan_fleet, plan_tour, read_users, users_from_records
from ..multi.fleet import OBJECTIVES, SEPARATIONS
from ..multi.report import fleet_report, hover_report, tour_report
from ..multi.serve import route_path
from ..multi.users import parse_user_args
from .common import Output, positive_float

__all__ = ["add_arguments", "wanted", "run"]

#: Upper end of the altitude search (above the users) when ``--altitude-range`` is not given.
DEFAULT_MAX_ALTITUDE_M = 120.0
DEFAULT_SEPARATION_M = 10.0
SERVE_MODES = ("together", "sequential")


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("several users (--user repeated or --users FILE)")
    g.add_argument("--users", metavar="FILE.csv|FILE.geojson",
                   help="users with optional per-user min_plos|min_rate_fraction|min_rate_mbps, weight, hold_s")
    g.add_argument("--serve", choices=SERVE_MODES,
                   help="together: one hover point serving every user (default); sequential: visit each user in turn")
    g.add_argument("--altitude-range", metavar="LOW,HIGH",
                   help="altitudes above the users the search may use when no point at --altitude serves everyone "
                        f"(default take-off height to {DEFAULT_MAX_ALTITUDE_M:g} m)")
    g.add_argument("--uavs", type=int, metavar="N", help="a fleet of N UAVs sharing the users (implies --serve sequential)")
    g.add_argument("--uav-home", action="append", metavar="LAT,LON[,ALT]",
                   help="one home per UAV (repeat N times; default: every UAV from --home)")
    g.add_argument("--fleet-objective", choices=OBJECTIVES, default="makespan",
                   help="makespan: time until every user is served (default); energy: the fleet's total energy")
    g.add_argument("--fleet-separation", choices=SEPARATIONS, default="layers",
                   help="layers: one altitude per UAV, --separation apart (default); time: one altitude, launches delayed")
    g.add_argument("--separation", type=positive_float, metavar="M",
                   help=f"least distance between any two UAVs at any time (default {DEFAULT_SEPARATION_M:g} m)")


def wanted(args: argparse.Namespace) -> bool:
    """Whether this run is about several users (or a tour, or a fleet)."""
    return bool((args.user and len(args.user) > 1) or args.users or args.serve or args.altitude_range
                or (args.uavs is not None) or args.uav_home or args.separation is not None)


def _records(args: argparse.Namespace):
    records = parse_user_args(args.user or [])
    if args.users:
        records += read_users(args.users)
    return records


def _altitude_range(args: argparse.Namespace, takeoff_m: float) -> tuple[float, float]:
    if not args.altitude_range:
        return takeoff_m, DEFAULT_MAX_ALTITUDE_M
    parts = args.altitude_range.split(",")
    try:
        low, high = (float(v) for v in parts)
    except ValueError:
        raise InputError(f"--altitude-range {args.altitude_range!r} is not LOW,HIGH in metres, e.g. 30,120") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= high):
        raise InputError(f"--altitude-range {args.altitude_range} needs 0 < LOW <= HIGH metres, e.g. 30,120")
    return low, high


def _serve_problem(args: argparse.Namespace):
    from .plan import DEFAULT_TAKEOFF_ALT_M, _real_problem

    records = _records(args)
    if not records:
        raise InputError("no users: give --user LAT,LON (repeatable) or --users FILE.csv|FILE.geojson")
    first = f"{records[0].lat_deg!r},{records[0].lon_deg!r}"
    # Every user and UAV home lies in the planning area (obstacles are kept, and paths stay, inside it).
    area_points = [(r.lat_deg, r.lon_deg) for r in records]
    homes = [parse_lat_lon(h, "--uav-home", with_alt=True) for h in (args.uav_home or ())]
    area_points += [(h.lat_deg, h.lon_deg) for h in homes]
    # With a DEM, the terrain is put under every user at once, below (#13).
    single = _real_problem(argparse.Namespace(**{**vars(args), "user": first, "area_points": area_points,
                                                 "terrain": None}))
    home = single.origin
    users = users_from_records(records, home)
    far = [u.name for u in users if math.hypot(*u.position_enu[:2]) > 100_000]
    if far:
        raise InputError(f"user {far[0]} is more than 100 km from home: check the coordinates")
    bare = single.world.with_clearance(type(single.world.clearance)())
    for u in users:
        if u.position_enu[:2] == (0.0, 0.0):
            raise InputError(f"user {u.name} is at home: the UAV is already there")
        inside = bare.blocking_obstacles(np.array([u.position_enu]))
        if inside:
            raise InputError(f"user {u.name} is inside obstacle {inside[0]}: give the user's position on open ground")
    takeoff = DEFAULT_TAKEOFF_ALT_M if args.takeoff_alt is None else args.takeoff_alt
    # The contract carries every user: mission metadata and reports say whom the plan serves.
    contract = replace(single, users=users)
    contract = replace(contract, altitude_limits_m=_altitude_range(args, takeoff))
    if args.terrain:
        from ..model.terrain import load_dem
        from ..pipeline import problem_over_terrain

        contract = problem_over_terrain(contract, load_dem(args.terrain))
        home = contract.origin
    problem = ServeProblem(contract, hold_s=args.hold_s, then=args.then, takeoff_alt_m=takeoff)
    return problem, contract, home


def _geo(point_enu, origin: GeoPoint) -> str:
    lat, lon, _ = enu_to_geodetic(np.asarray(point_enu, dtype=float), origin)[0]
    return f"{lat:.7f},{lon:.7f}"


def _service_table(services, origin: GeoPoint, offset_s: float = 0.0) -> str:
    """Per user: serving point, link there, arrival (since the first launch) and hold."""
    lines = [f"{'user':10}{'serving point':>26}{'alt m':>8}{'P_LoS':>8}{'Mbit/s':>9}{'arrive s':>10}{'hold s':>8}"]
    for s in services:
        lines.append(f"{s.name:10}{_geo(s.point_enu, origin):>26}{s.point_enu[2]:>8.1f}{s.plos:>8.3f}{s.rate_mbps:>9.2f}"
                     f"{s.arrival_s + offset_s:>10.1f}{s.hold_s:>8.1f}")
    return "\n".join(lines)


def _uav_path(out: str, index: int, n: int) -> str:
    if n == 1:
        return out
    p = Path(out)
    return str(p.with_name(f"{p.stem}-uav{index + 1}{p.suffix}"))


def _mission(args, single, origin, path, holds_s, mission_options, hold_s, **extra):
    options = replace(mission_options, speed_m_s=single.speed_m_s, hold_s=hold_s)
    result = PlanResult(np.asarray(path, dtype=float), "multi", True, "several users", seed=args.seed)
    metadata = mission_metadata(Plan(single, result), **extra)
    return build_mission(path, origin, options, world=single.world, metadata=metadata, holds_s=holds_s)


def _mission_options(args: argparse.Namespace) -> MissionOptions | None:
    from .plan import _autopilot

    if not args.out:
        given = [flag for flag, value in (("--autopilot", args.autopilot), ("--then", args.then), ("--spline", args.spline),
                                          ("--fence", args.fence), ("--fence-max-items", args.fence_max_items)) if value]
        if given:
            raise InputError(f"{given[0]} shapes the mission file: add --out FILE.plan or --out FILE.waypoints")
        return None
    if not is_stdout(args.out) and Path(args.out).suffix.lower() not in (".plan", ".waypoints"):
        raise InputError(f"--out {args.out} must end in .plan (QGroundControl) or .waypoints (Mission Planner)")
    # The hold of each user is set per item; a positive placeholder lets --then follow the holds.
    return MissionOptions(autopilot=_autopilot(args), hold_s=args.hold_s or 1.0, then=args.then, spline=args.spline,
                          fence=args.fence, max_fence_items=args.fence_max_items)


def run(args: argparse.Namespace) -> int:
    """The several-users run of ``plan``."""
    if args.scenario:
        raise InputError("--users/--serve/--uavs go with --home/--user, not with --scenario")
    mission_options = _mission_options(args)
    if args.uavs is not None and args.uavs < 1:
        raise InputError(f"--uavs {args.uavs} must be at least 1")
    if args.uav_home and args.uavs is None:
        raise InputError("--uav-home goes with --uavs N")
    mode = "fleet" if args.uavs is not None else (args.serve or "together")
    if args.serve == "together" and args.uavs is not None:
        raise InputError("--uavs serves the users in turn: drop --serve together")
    output = Output(json_mode=args.json, stdout_files=[("--report", args.report), ("--out", args.out)])
    if is_stdout(args.out) and (args.uavs or 1) > 1:
        raise InputError("--out - writes one mission: with --uavs N give a file name (one mission per UAV)")
    for path in (args.report, args.out):
        if path:
            check_writable(path)
    problem, single, origin = _serve_problem(args)
    mission_options = _mission_options(args)  # again: plan --connect has read the vehicle's autopilot
    from .plan import autopilot_line

    if autopilot_line(args):
        output.say(autopilot_line(args))
    rng = np.random.default_rng(args.seed)
    output.say(f"{len(problem.users)} users, requirement {problem.requirement.describe()} unless a user has its own, "
          f"altitude {problem.altitude_m:g} m, clearance {problem.world.clearance.horizontal_m:g} m, "
          f"speed {problem.speed_m_s:g} m/s, seed {args.seed}")
    if mode == "together":
        choice = common_hover_point(problem)
        if choice.point_enu is None:
            raise InfeasibleError(choice.reason)  # said once, by the CLI's error line
        output.say(choice.reason)
        path, _ = route_path(problem.with_problem(altitude_m=choice.alt_m), choice.point_enu[None], rng=rng)
        report = hover_report(problem, choice, path, origin)
        output.say(f"hover point {_geo(choice.point_enu, origin)} at {choice.alt_m:.1f} m: flight "
              f"{report['distance_m']:.0f} m, {report['time_s']:.0f} s, {report['energy_j']:.0f} J")
        output.say(_service_table([_as_service(s) for s in report["services"]], origin))
        if args.out:
            if args.then and not args.hold_s:
                raise InputError(f"--then {args.then} never runs after an unlimited hold: give --hold-s SECONDS too")
            mission = _mission(args, single, origin, path, None, mission_options, args.hold_s,
                               serve="together")
            write_mission(args.out, mission)
            output.say(f"mission: {len(mission.items)} items, written to {args.out}")
    elif mode == "sequential":
        _need_holds(problem)
        tour = plan_tour(problem, rng=rng)
        report = tour_report(problem, tour, origin)
        output.say(f"tour of {len(problem.users)} users ({tour.tour.method}): order "
              f"{' -> '.join(problem.users[i].name for i in tour.order)}{' -> home' if problem.then == 'rtl' else ''}; "
              f"{tour.metrics.distance_m:.0f} m, {tour.metrics.energy_j:.0f} J, {tour.total_time_s:.0f} s with the holds")
        output.say(_service_table(tour.services, origin))
        if args.out:
            mission = _mission(args, single, origin, tour.path_enu, tour.holds_by_path_index, mission_options,
                               float(max(s.hold_s for s in tour.services)), serve="sequential")
            write_mission(args.out, mission)
            output.say(f"mission: {len(mission.items)} items, {len(tour.services)} holds, written to {args.out}")
    else:
        _need_holds(problem)
        homes = None
        if args.uav_home:
            if len(args.uav_home) != args.uavs:
                raise InputError(f"--uav-home given {len(args.uav_home)} times for --uavs {args.uavs}: give one per UAV")
            geo = [parse_lat_lon(h, "--uav-home", with_alt=True) for h in args.uav_home]
            enu = geodetic_to_enu(np.array([[g.lat_deg, g.lon_deg, origin.alt_m] for g in geo]), origin)
            homes = np.column_stack([enu[:, :2], np.full(len(enu), problem.start_enu[2])])
            blocked = problem.world.points_blocked(homes)
            if np.any(blocked):
                raise InputError(f"--uav-home {args.uav_home[int(np.argmax(blocked))]} is inside an obstacle or its clearance")
        fleet = plan_fleet(problem, args.uavs, rng=rng, objective=args.fleet_objective, separation=args.fleet_separation,
                           separation_m=args.separation or DEFAULT_SEPARATION_M, homes_enu=homes)
        report = fleet_report(problem, fleet, origin)
        output.say(f"fleet of {args.uavs} ({fleet.separation} separation, {fleet.separation_m:g} m; objective {fleet.objective}): "
              f"every user served after {fleet.makespan_s:.0f} s (lower bound {fleet.lower_bound_s:.0f} s), "
              f"{fleet.energy_j:.0f} J in total, closest approach {fleet.min_separation_m:.1f} m")
        for u, plan in enumerate(fleet.plans):
            if plan is None:
                output.say(f"UAV {u + 1}: idle")
                continue
            output.say(f"UAV {u + 1}: altitude {fleet.altitudes_m[u]:g} m, launch +{fleet.launch_delay_s[u]:.0f} s, "
                  f"{' -> '.join(problem.users[i].name for i in plan.order)}, {plan.metrics.distance_m:.0f} m")
            output.say(_service_table(plan.services, origin, float(fleet.launch_delay_s[u])))
        if args.out:
            for u, plan in enumerate(fleet.plans):
                if plan is None:
                    continue
                target = _uav_path(args.out, u, args.uavs)
                check_writable(target)
                mission = _mission(args, single, origin, plan.path_enu, plan.holds_by_path_index, mission_options,
                                   float(max(s.hold_s for s in plan.services)), serve="fleet", uav=u + 1,
                                   launch_delay_s=float(fleet.launch_delay_s[u]))
                write_mission(target, mission)
                output.say(f"UAV {u + 1} mission: {len(mission.items)} items, written to {target}")
    if args.report:
        import json

        atomic_write_text(args.report, json.dumps(report, indent=1) + "\n")
        output.say(f"report written to {'stdout' if is_stdout(args.report) else args.report}")
    output.emit({"command": "plan", "mode": mode, "report_file": args.report, **report})
    return 0


def _need_holds(problem: ServeProblem) -> None:
    holds = problem.holds()
    if np.any(holds <= 0):
        missing = problem.users[int(np.argmin(holds))].name
        raise InputError(f"serving users in turn needs a hold at each: give --hold-s S (user {missing} has none)")


def _as_service(data):
    from ..multi.serve import UserService

    return UserService(data["name"], np.asarray(data["point_enu"]), data["plos"], data["rate_mbps"], data["arrival_s"],
                       data["hold_s"])
