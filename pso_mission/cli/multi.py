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
from ..multi.serve import route_path, tour_corner_radii
from ..multi.flightservice import stops_to_metadata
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
    # Corners the autopilot would cut into the clearance become stops, as for one user.
    corners = tour_corner_radii(single.world, path, holds_s or [len(path) - 1], options.acceptance_radius_m)
    return build_mission(path, origin, options, world=single.world, metadata=metadata, holds_s=holds_s,
                         corner_radius_m=corners)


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
    written: list[str] = []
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
                               serve="together", stops=stops_to_metadata([_as_service(x) for x in report["services"]]))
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
                               float(max(s.hold_s for s in tour.services)), serve="sequential",
                               stops=stops_to_metadata(_in_visiting_order(tour)))
            write_mission(args.out, mission)
            written.append(args.out)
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
        from ..mavlink.flighttime import autopilot_defaults
        from .plan import _autopilot

        # The separation is checked on the autopilot's predicted motion (take-off, climbs, corners).
        fleet = plan_fleet(problem, args.uavs, rng=rng, objective=args.fleet_objective, separation=args.fleet_separation,
                           separation_m=args.separation or DEFAULT_SEPARATION_M, homes_enu=homes,
                           limits=autopilot_defaults(_autopilot(args)))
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
                                   launch_delay_s=float(fleet.launch_delay_s[u]), separation_m=fleet.separation_m,
                                   stops=stops_to_metadata(_in_visiting_order(plan)))
                write_mission(target, mission)
                written.append(target)
                output.say(f"UAV {u + 1} mission: {len(mission.items)} items, written to {target}")
    if args.report and written and not is_stdout(args.report) and not any(is_stdout(w) for w in written):
        # fly REPORT.json flies these (paths relative to the report's folder)
        import os

        where = Path(args.report).resolve().parent
        report["mission_files"] = [os.path.relpath(Path(w).resolve(), where) for w in written]
    if args.report:
        import json

        atomic_write_text(args.report, json.dumps(report, indent=1) + "\n")
        output.say(f"report written to {'stdout' if is_stdout(args.report) else args.report}")
    output.emit({"command": "plan", "mode": mode, "report_file": args.report, **report})
    return 0


def _in_visiting_order(plan):
    """A tour's services in the order the UAV visits them."""
    return sorted(plan.services, key=lambda s: s.arrival_s)


def _need_holds(problem: ServeProblem) -> None:
    holds = problem.holds()
    if np.any(holds <= 0):
        missing = problem.users[int(np.argmin(holds))].name
        raise InputError(f"serving users in turn needs a hold at each: give --hold-s S (user {missing} has none)")


def _as_service(data):
    from ..multi.serve import UserService

    return UserService(data["name"], np.asarray(data["point_enu"]), data["plos"], data["rate_mbps"], data["arrival_s"],
                       data["hold_s"])


# ----------------------------------------------------------------------------- fly a fleet
def fleet_files(args: argparse.Namespace) -> list[str] | None:
    """The fleet's mission files when ``fly`` was given several (or a multi report), else None."""
    files = list(args.file)
    if len(files) == 1 and not files[0].lower().endswith(".json"):
        return None
    if len(files) == 1:
        from ..jsonfile import read_json_file
        from ..multi.report import is_multi_report

        report = read_json_file(files[0], "fleet report")
        if not is_multi_report(report):
            raise InputError(f"{files[0]} is not a pso-mission multi report: give the mission files (.plan/.waypoints) "
                             "or the --report of plan --uavs N")
        names = report.get("mission_files")
        if not names:
            raise InputError(f"{files[0]} names no mission files: plan it again with --out FILE.plan and --report")
        base = Path(files[0]).parent
        files = [str(base / name) for name in names]
    return files


def _fleet_connections(args: argparse.Namespace, n: int):
    from .common import connection_from_args

    given = [c.strip() for c in str(args.connect).split(",") if c.strip()]
    if len(given) == n:
        return [connection_from_args(args, url=c) for c in given]
    if len(given) != 1:
        raise InputError(f"--connect lists {len(given)} vehicles for {n} missions: give one URL per mission "
                         "(comma-separated) or one, whose port the next vehicles count up from (sim --count N)")
    first = connection_from_args(args, url=given[0])
    if first.kind not in ("udpin", "udpout", "tcpin", "tcpout"):
        raise InputError(f"--connect {given[0]} has no port to count up from: give one URL per mission, comma-separated")
    if first.port + n - 1 > 65535:
        raise InputError(f"--connect port {first.port} + {n - 1} runs past 65535: give a lower port")
    return [connection_from_args(args, url=f"{first.kind}://{first.host}:{first.port + k}") for k in range(n)]


def _mission_ends_on_ground(mission) -> bool:
    from ..mavlink.mission import MavCmd

    return any(i.command in (MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_LAND) for i in mission.items)


def flight_log_columns(rows) -> dict[str, np.ndarray]:
    """The columns of logged rows (:class:`~pso_mission.vehicle.flightlog.LogRow`), as the log's reader gives them."""
    return {name: np.array([getattr(r, name) for r in rows], dtype=float)
            for name in ("time_s", "lat_deg", "lon_deg", "alt_rel_m")}


def user_log_columns(mission, logger) -> dict[str, np.ndarray] | None:
    """Each user's rate and P_LoS at every row of a several-users flight (None: one user)."""
    from ..multi.flightservice import user_columns

    problem = logger.problem
    if problem is None or len(problem.users) < 2:
        return None
    enu = np.array([logger.to_enu(r.lat_deg, r.lon_deg, r.alt_rel_m) for r in logger.rows]).reshape(-1, 3)
    return user_columns(problem.users, problem.channel, problem.altitude_m, enu)


def tour_service(mission, logger, uav: int = 0):
    """The per-user service of a flight of a tour (None: a one-user mission)."""
    from ..multi.flightservice import service_from_mission

    if logger is None or not logger.rows:
        return None
    enu = np.array([logger.to_enu(r.lat_deg, r.lon_deg, r.alt_rel_m) for r in logger.rows]).reshape(-1, 3)
    return service_from_mission(mission.metadata, np.array([r.time_s for r in logger.rows]), enu, uav=uav)


def print_tour_service(mission, logger, say) -> list | None:
    """``fly``'s per-user lines for a tour (nothing for one user); the services."""
    from ..multi.flightservice import service_table

    services = tour_service(mission, logger)
    if services:
        say("per user (from the log):")
        for line in service_table(services).splitlines():
            say("  " + line)
    return services


def unserved_user(services, min_share: float | None) -> str | None:
    """The one line that fails a tour's flight, or None: with no ``--min-share``, every user
    must be served for its whole hold; with one, each user's share of its hold must reach it."""
    for s in services:
        if (not s.served) if min_share is None else s.share < min_share:
            need = "its whole hold" if min_share is None else f"{100 * min_share:.0f} % of its hold"
            return (f"user {s.name} (UAV {s.uav + 1}) was not served for {need}: the requirement held "
                    f"{s.met_s:.1f} s of {s.planned_hold_s:.1f} s ({100 * s.share:.1f} %)")
    return None


def _planned_timeline(mission, problem):
    """A fleet mission's planned motion from its start (:func:`pso_mission.multi.fleet.path_timeline`
    on its plan's path, holding at its stops, with its autopilot's limits), or None when its
    metadata has no path or stops."""
    from ..mavlink.flighttime import autopilot_defaults
    from ..multi.fleet import path_timeline
    from ..multi.flightservice import stops_from_metadata
    from ..planning.contract import plan_from_metadata

    plan = plan_from_metadata(mission.metadata)
    stops = stops_from_metadata(mission.metadata)
    if plan is None or not stops:
        return None
    path = np.asarray(plan.result.path_enu, dtype=float)
    holds, begin = {}, 0
    for stop in stops:
        near = np.nonzero(np.linalg.norm(path[begin:] - np.asarray(stop.point_enu), axis=1) < 1e-3)[0]
        if not len(near):
            return None
        begin += int(near[0])
        holds[begin] = stop.hold_s
    then = "land" if _mission_ends_on_ground(mission) else None
    return path_timeline(path, holds, problem.speed_m_s, 0.0, then, autopilot_defaults(mission.autopilot))


def run_fly_fleet(args: argparse.Namespace, files: list[str]) -> int:
    """``fly`` with several mission files (or a fleet report): the fleet flown at once."""
    import signal
    import sys
    import threading

    from ..errors import VehicleError
    from ..multi.fleetfly import FleetMember, fly_fleet, separation_from_tracks
    from ..multi.flightservice import service_table
    from ..vehicle import flightlog
    from ..vehicle.clearance_watch import ClearanceWatch
    from ..vehicle.flight import FlightOptions
    from ..vehicle.service import DEFAULT_MIN_SHARE
    from .common import announce
    from .vehicle import _flight_problem, _options, _print_summary, _read_mission

    for flag, value in (("--user", args.user), ("--scenario", args.scenario), ("--in-air", args.in_air)):
        if value:
            raise InputError(f"{flag} flies one vehicle: a fleet's missions carry their own plans (drop {flag})")
    if args.min_share is not None and args.min_share > 1:
        raise InputError(f"--min-share {args.min_share:g} is a share between 0 and 1 (e.g. 0.9 for 90 %)")
    if args.log == "-":
        raise InputError("--log - is one log: a fleet writes one per UAV, give a file name (FILE-uavK.csv)")
    n = len(files)
    if args.log:
        for u in range(n):
            check_writable(_uav_path(args.log, u, n))
    missions = [_read_mission(f) for f in files]
    connections = _fleet_connections(args, n)
    if len({c.url for c in connections}) < n:
        raise InputError("two missions would fly on one vehicle: give each mission its own --connect URL")
    options = _options(args)
    problems = []
    for f, mission in zip(files, missions):
        problem = _flight_problem(args, mission)
        if problem is None or problem.origin is None:
            raise InputError(f"{f} was not planned by pso-mission: a fleet flight needs each mission's plan (its users)")
        problems.append(problem)
    delays = [float((m.metadata or {}).get("launch_delay_s") or 0.0) for m in missions]
    planned = [(m.metadata or {}).get("separation_m") for m in missions]
    separation_m = max((float(s) for s in planned if s is not None), default=DEFAULT_SEPARATION_M)
    scale = args.time_scale
    timeout_s = args.flight_timeout  # each vehicle's, from its launch (its wait for the fleet is not counted)
    members = []
    for mission, problem in zip(missions, problems):
        tour = len(problem.users) > 1 and (mission.metadata or {}).get("serve") != "together"
        flight = FlightOptions(
            fence=args.fence, timeout_s=timeout_s, tolerance_m=args.arrival_radius, stall_s=args.stall_timeout,
            serve_s=args.serve_s if args.serve_s is not None else (0.0 if tour else None),
            min_share=0.0 if tour else (args.min_share if args.min_share is not None else DEFAULT_MIN_SHARE),
            time_scale=scale, home_tolerance_m=args.home_tolerance, on_interrupt=args.on_interrupt,
            fix_timeout_s=args.fix_timeout, link_timeout_s=args.link_timeout)
        watch = ClearanceWatch(problem.world, problem.origin, args.clearance_margin, scope=problem.obstacle_scope)
        members.append(FleetMember(None, mission, flight, 0.0, watch, _mission_ends_on_ground(mission)))
    timelines = [_planned_timeline(mission, problem) for mission, problem in zip(missions, problems)]
    members = [replace(m, connection=c, launch_delay_s=d, timeline=t)
               for m, c, d, t in zip(members, connections, delays, timelines)]
    for c in connections:
        announce(c)
    print(f"pso-mission: flying {n} UAVs at once: launch delays {', '.join(f'+{d:.0f} s' for d in delays)}, "
          f"planned separation {separation_m:g} m", file=sys.stderr, flush=True)

    def on_event(u: int, text: str) -> None:
        print(f"pso-mission: UAV {u + 1}: {text}", file=sys.stderr, flush=True)

    stop = threading.Event()
    previous = None
    if threading.current_thread() is threading.main_thread():  # SIGTERM stops every flight, as Ctrl-C does
        previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        flights, released = fly_fleet(members, options, time_scale=scale, stop=stop, on_event=on_event,
                                      tail_s=args.flight_timeout, separation_m=separation_m)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    # One log per UAV on the fleet's clock (vehicle seconds since the release), each user's link in it.
    zero = released if released is not None else min((c[0] for f in flights for c in [f.clock_s] if c), default=0.0)
    loggers = []
    for u, (flight, problem, mission) in enumerate(zip(flights, problems, missions)):
        home = getattr(flight.status, "home", None)
        if home is None:
            loggers.append(None)
            continue
        logger = flightlog.FlightLogger(home, problem=problem)
        for sample, clock in zip(flight.samples, flight.clock_s):
            logger.add((clock - zero) * scale, sample.lat_deg, sample.lon_deg, sample.alt_rel_m, sample.mission_current)
        loggers.append(logger)
        if args.log:
            logger.write_csv(_uav_path(args.log, u, n), extra_columns=user_log_columns(mission, logger),
                             clock="arrival")  # the fleet's shared clock is the ground's
    output = Output(json_mode=args.json)
    services = []
    for u, (flight, logger, mission) in enumerate(zip(flights, loggers, missions)):
        say = (lambda u: lambda text: output.say(f"UAV {u + 1} {text}"))(u)
        if flight.outcome is None:
            say(f"result:            not flown: {flight.error}")
            continue
        summary = flightlog.summarize(logger.rows, home=flight.status.home) if logger is not None else None
        if summary is not None:
            _print_summary(summary, flight.outcome, scale, say, per_user=len(problems[u].users) > 1)
        services += tour_service(mission, logger, uav=u) or []
    if services:
        output.say("per user (from the logs):")
        for line in service_table(services, fleet=True).splitlines():
            output.say("  " + line)
    tracks = []
    for logger in loggers:
        if logger is None or not logger.rows:
            tracks.append((np.zeros(0), np.zeros((0, 3))))
            continue
        tracks.append((np.array([r.time_s for r in logger.rows]),
                       np.array([logger.to_enu(r.lat_deg, r.lon_deg, r.alt_rel_m) for r in logger.rows])))
    pairs = separation_from_tracks(tracks)
    for p in pairs:
        when = "never in the air together" if math.isinf(p.distance_m) else f"{p.distance_m:.1f} m at {p.time_s:.1f} s"
        output.say(f"separation UAV {p.i + 1}-{p.j + 1}: closest {when} (planned at least {separation_m:g} m)")
    interrupted = any(f.outcome is not None and f.outcome.interrupted is not None for f in flights)
    failed = [u for u, f in enumerate(flights) if f.outcome is None or not f.outcome.success]
    failed.sort(key=lambda u: flights[u].held_back)  # the cause first, the vehicles held back after
    error = None
    if failed:
        u = failed[0]
        why = flights[u].error if flights[u].outcome is None else flights[u].outcome.reason
        error = f"UAV {u + 1}: {why}" + (f" (and {len(failed) - 1} more UAV(s) failed)" if len(failed) > 1 else "")
    if error is None:
        error = unserved_user(services, args.min_share)
    breach = [p for p in pairs if p.distance_m < separation_m]
    if error is None and breach:
        p = breach[0]
        error = (f"UAVs {p.i + 1} and {p.j + 1} came {p.distance_m:.1f} m close at {p.time_s:.1f} s, "
                 f"inside the planned separation of {separation_m:g} m")
    code = 130 if interrupted else (0 if error is None else int(VehicleError.exit_code))
    output.emit({
        "command": "fly", "ok": code == 0, "exit_code": code, "error": error, "files": files,
        "uavs": [{"file": f, "connect": c.url, "launch_delay_s": d,
                  "result": None if fl.outcome is None else fl.outcome.reason, "error": fl.error,
                  "log": _uav_path(args.log, u, n) if args.log else None}
                 for u, (f, c, d, fl) in enumerate(zip(files, connections, delays, flights))],
        "users": [vars(s) for s in services],
        "separation": [{"uavs": [p.i + 1, p.j + 1], "closest_m": p.distance_m, "time_s": p.time_s} for p in pairs],
        "planned_separation_m": separation_m,
    })
    args.json_emitted = True
    if interrupted:
        return 130
    if error is not None:
        raise VehicleError(error)
    return 0
