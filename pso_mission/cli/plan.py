"""``pso-mission plan``: plan a path and, with ``--out``, the mission that flies it.

Two ways in: ``--scenario NAME|FILE`` (a scenario file; prints a Table-5-like summary)
or ``--home LAT,LON[,ALT] --user LAT,LON`` (a real flight: the local origin is home,
obstacles come from ``--obstacles FILE.geojson``, and the defaults below suit a small
multirotor).
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..model import channel as ch
from ..planning.contract import PlanProblem
from ..model.endpoint import Requirement
from ..errors import InputError, VehicleError
from ..model.geodesy import GeoPoint, enu_to_geodetic, geodetic_to_enu, parse_lat_lon
from ..model.geojson import load_obstacles_for_flight, planning_area_m
from ..mavlink.mission import Autopilot, MavCmd
from ..mavlink.missionbuild import AltitudeFrame, MissionOptions
from ..pipeline import plan_mission, problem_over_terrain
from ..model.terrain import load_dem
from ..planners import DEFAULT_PLANNER, planner_names
from ..planning.scenario import Scenario, load_scenario
from ..planning.trajectory import Trajectory, TrajectoryOptions
from ..model.world import Clearance, World
from ..vehicle.connection import DEFAULT_BAUD, DEFAULT_CONNECT_URL
from . import multi as multi_cli
from ..atomic import is_stdout
from .common import (
    CONNECT_FORMS_HELP, Output, add_json_argument, announce, connection_from_args, link_options, non_negative_float,
    planners_help, positive_float, positive_int,
)

# Defaults for ``--home/--user`` (a small multirotor under typical legal limits).
DEFAULT_ALTITUDE_M = 60.0  # serving altitude above the user; EU/US limits are 120 m
DEFAULT_CLEARANCE_M = 5.0  # from every obstacle, horizontally and above its top
DEFAULT_SPEED_M_S = 10.0  # cruise ground speed
DEFAULT_CLIMB_LIMIT_DEG = 30.0  # steepest climb after the vertical take-off
DEFAULT_TAKEOFF_ALT_M = 10.0  # vertical take-off height before the climb ramp
DEFAULT_TOLERANCE_M = 1.0  # waypoint polyline within this distance of the spline
#: The endpoint lies this far inside the serving region: a vehicle holding within a few
#: metres of it (GPS error, acceptance radius) still meets the requirement.
DEFAULT_SERVING_MARGIN_M = 3.0
DEFAULT_CHANNEL = "default"
#: ``plan`` waits less than the vehicle commands: without a vehicle the fix is --home.
DEFAULT_PLAN_CONNECT_TIMEOUT_S = 10.0
MAX_ALTITUDE_M = 10_000.0  # above this the number is a unit mistake (feet, mm), not a flight
#: P_LoS 0.75 needs an elevation of 48 deg: at 60 m a disc of ~54 m radius around B,
#: at whose edge the rate is 89 % of the rate at B (default channel).
#: The paper's 0.83 (68 deg) leaves only ~24 m at 60 m: hardly shorter than flying to B.
DEFAULT_REQUIREMENT = Requirement("min_plos", 0.75)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="plan a path into the serving region, report it, and write the mission",
        description=(
            "Plan the cheapest collision-free path from the start into the region where the ground user's "
            "link meets the requirement, print it, and with --out write the mission.\n"
            "The start is --home, or the home of the vehicle on --connect; with --user alone it is the "
            f"vehicle on {DEFAULT_CONNECT_URL} (PX4 SITL, 'pso-mission sim'). --scenario plans a scenario file "
            "instead (a Table-5-like summary).\n\n"
            "examples:\n"
            "  pso-mission plan --user 47.4008448,8.5499654 --out mission.plan\n"
            "  pso-mission plan --home -35.363261,149.165230,584 --user -35.3610,149.1680 --obstacles city.geojson \\\n"
            "      --fence --out mission.waypoints --report plan.json\n"
            "  pso-mission plan --scenario paper-1 --json"
        ),
    )
    source = p.add_mutually_exclusive_group()
    source.add_argument("--scenario", metavar="NAME|FILE", help="built-in name (paper-1, paper-2, paper-3) or scenario .json")
    source.add_argument("--home", metavar="LAT,LON[,ALT]",
                        help="take-off position, decimal degrees; ALT metres above mean sea level (default: 0, said so)")
    source.add_argument("--connect", metavar="URL",
                        help=f"where the vehicle or SITL is, to take home from it instead of --home (default with --user alone: "
                             f"{DEFAULT_CONNECT_URL}); {CONNECT_FORMS_HELP}")
    p.add_argument("--baud", type=positive_int, metavar="N", help=f"baud rate of a serial --connect (default {DEFAULT_BAUD})")
    p.add_argument("--connect-timeout", type=positive_float, default=DEFAULT_PLAN_CONNECT_TIMEOUT_S, metavar="S",
                   help=f"give up when no heartbeat came within S seconds (default {DEFAULT_PLAN_CONNECT_TIMEOUT_S:g})")
    p.add_argument("--user", metavar="LAT,LON", action="append",
                   help="ground user to serve, decimal degrees (on home's ground level); alone: start at the vehicle's home; "
                        "repeat for several users")
    p.add_argument("--obstacles", metavar="FILE.geojson", help="buildings (Polygon/MultiPolygon with height) and Point cylinders")
    p.add_argument("--terrain", metavar="FILE", action="append",
                   help="ground elevation (AMSL) from a DEM: a GeoTIFF in any CRS it declares, or SRTM .hgt tiles "
                        "(repeat for several); buildings stand on it, the UAV keeps the clearance above it, the serving "
                        "altitude is above the user's ground (default: flat ground at home's altitude)")
    p.add_argument("--altitude", type=positive_float, metavar="M", help=f"serving altitude above the user (default {DEFAULT_ALTITUDE_M:g} m)")
    req = p.add_mutually_exclusive_group()
    req.add_argument("--min-plos", type=positive_float, metavar="P", help=f"required P_LoS (default {DEFAULT_REQUIREMENT.value:g})")
    req.add_argument("--min-rate-fraction", type=positive_float, metavar="F", help="required rate as a fraction of the rate at B")
    req.add_argument("--min-rate-mbps", type=positive_float, metavar="R", help="required rate in Mbit/s")
    p.add_argument("--clearance", type=non_negative_float, metavar="M", help=f"distance kept from obstacles, sideways and above (default {DEFAULT_CLEARANCE_M:g} m)")
    p.add_argument("--speed", type=positive_float, metavar="M/S", help=f"cruise speed (default {DEFAULT_SPEED_M_S:g} m/s)")
    p.add_argument("--climb-limit", type=positive_float, metavar="DEG", help=f"steepest climb (default {DEFAULT_CLIMB_LIMIT_DEG:g} deg)")
    p.add_argument("--serving-margin", type=non_negative_float, metavar="M",
                   help=f"keep the endpoint this far inside the serving region (default {DEFAULT_SERVING_MARGIN_M:g} m)")
    p.add_argument("--channel", metavar="PRESET", choices=sorted(ch.PRESETS),
                   help="channel preset: default (mu_LoS 3 dB, mu_NLoS 23 dB as linear factors, 1 W) or paper "
                        f"(3 and 23 used as linear factors, 60.4 W: reproduces the paper's Table 2) (default '{DEFAULT_CHANNEL}')")
    p.add_argument("--planner", default=DEFAULT_PLANNER, metavar="NAME",
                   help=f"one of {planners_help()} (default {DEFAULT_PLANNER})")
    p.add_argument("--seed", type=int, default=0, help="random seed; the same seed reproduces the plan (default 0)")
    p.add_argument("--report", metavar="FILE.json", help="write the plan report (JSON; '-': stdout)")
    add_json_argument(p, "the plan's summary")
    p.add_argument("--objective", choices=["energy", "time", "profile-energy"], default="energy",
                   help="what the swarm planner minimises: energy (the paper's, from distance; default), time "
                        "(predicted flight time) or profile-energy (energy along the predicted speed profile); "
                        "predicted with --autopilot's default limits (px4 without it), or the vehicle's own with --connect")
    p.add_argument("--time-limit", type=positive_float, metavar="S", help="stop planning after S seconds (default: no limit)")
    m = p.add_argument_group("mission (with --out)")
    m.add_argument("--out", metavar="FILE.plan|FILE.waypoints",
                   help="write the mission; the format follows the extension ('-': the .plan JSON on stdout)")
    m.add_argument("--altitude-frame", choices=[a.value for a in AltitudeFrame],
                   help="mission altitudes: relative = above home (frame 3; the default), amsl = above mean sea level "
                        "(frame 0), terrain = above the ground under each waypoint (frame 10, ArduPilot only, needs "
                        "--terrain); the choice is printed")
    m.add_argument("--autopilot", choices=[a.value for a in Autopilot],
                   help="whose mission rules to follow: ardupilot (seq 0 is home, splines allowed), px4 (DO_CHANGE_SPEED "
                        "and RTL in frame 2, no splines) or generic (plain MAVLink, for other autopilots) "
                        "(default: ardupilot for .waypoints, px4 for .plan)")
    m.add_argument("--hold-s", type=positive_float, metavar="S", help="hold S seconds at the serving point (default: hold until told)")
    m.add_argument("--then", choices=["rtl", "land"],
                   help="after the hold: rtl (return to launch) or land (land where it holds) (needs --hold-s)")
    m.add_argument("--spline", action="store_true", help="NAV_SPLINE_WAYPOINT instead of NAV_WAYPOINT (ArduPilot only)")
    m.add_argument("--fence", action="store_true", help="add geofence exclusion zones around the obstacles")
    m.add_argument("--fence-max-items", type=int, metavar="N",
                   help="fence storage of the vehicle: keep the zones nearest the path within N items "
                        "(default 60 on ArduPilot, 64 on PX4)")
    m.add_argument("--tolerance", type=positive_float, metavar="M",
                   help=f"largest deviation of the waypoints' polyline from the smoothed path (default {DEFAULT_TOLERANCE_M:g} m)")
    m.add_argument("--takeoff-alt", type=positive_float, metavar="M", help=f"vertical take-off height (default {DEFAULT_TAKEOFF_ALT_M:g} m)")
    multi_cli.add_arguments(p)
    p.set_defaults(func=run)


def _table(scenario: Scenario, report: dict, planner: str) -> str:
    rows = [
        ("energy (J)", report["energy_j"], "{:.2f}"),
        ("distance (m)", report["distance_m"], "{:.2f}"),
        ("time (s)", report["time_s"], "{:.2f}"),
        ("rate (Mbit/s)", report["rate_mbps_endpoint"], "{:.2f}"),
        ("rate / rate at B", report["rate_fraction_endpoint"], "{:.4f}"),
        ("P_LoS at endpoint", report["plos_endpoint"], "{:.4f}"),
    ]
    # The vehicle's predicted time (issue #17), next to the paper's d / v.
    for autopilot, label in (("ardupilot", "ArduCopter"), ("px4", "PX4")):
        predicted = report.get(f"predicted_{autopilot}_time_to_serving_s")
        if predicted is not None:
            rows.append((f"pred. s {label}", predicted, "{:.2f}"))
    table5 = scenario.extra.get("paper_table5", {})
    paper_cols = [k for k in table5 if k != "columns"]
    header = f"{'':20}{'this run (' + planner + ')':>22}" + "".join(f"{'paper ' + c:>22}" for c in paper_cols)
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


def _requirement(args: argparse.Namespace) -> Requirement | None:
    for kind in ("min_plos", "min_rate_fraction", "min_rate_mbps"):
        value = getattr(args, kind)
        if value is not None:
            return Requirement(kind, value)
    return None


_REAL_ONLY = ("user", "obstacles", "terrain", "altitude", "clearance", "speed", "climb_limit", "channel", "serving_margin", "min_plos",
              "min_rate_fraction", "min_rate_mbps")
_MISSION_ONLY = ("autopilot", "hold_s", "then", "spline", "fence", "fence_max_items", "tolerance", "altitude_frame")


def _check_combination(args: argparse.Namespace) -> None:
    if args.scenario:
        given = [name for name in _REAL_ONLY if getattr(args, name) not in (None, False)]
        if given:
            flag = "--" + given[0].replace("_", "-")
            raise InputError(f"{flag} goes with --home/--user; a scenario file sets it (edit the scenario instead)")
    elif not args.user:
        if not (args.home or args.connect):
            raise InputError("give --user LAT,LON (the ground user to serve; the start is --home or the vehicle), "
                             "or --scenario NAME|FILE")
        raise InputError(f"{'--connect' if args.connect else '--home'} needs --user LAT,LON: the ground user to serve")
    if args.baud is not None and not (args.connect or not (args.scenario or args.home)):
        raise InputError("--baud goes with a serial --connect")
    if not args.out:
        given = [name for name in _MISSION_ONLY if getattr(args, name) not in (None, False)]
        if given:
            flag = "--" + given[0].replace("_", "-")
            raise InputError(f"{flag} shapes the mission file: add --out FILE.plan or --out FILE.waypoints")


#: Library field names and the flags of ``--home/--user`` that set them (errors name the flag).
REAL_FLAGS = {
    "requirement.min_plos": "--min-plos",
    "requirement.min_rate_fraction": "--min-rate-fraction",
    "requirement.min_rate_mbps": "--min-rate-mbps",
    "start_enu": "--home",
    "user_enu": "--user",
    "altitude_m": "--altitude",
    "altitude_limits_m": "--altitude",
    "climb_limit_deg": "--climb-limit",
    "serving_margin_m": "--serving-margin",
    "speed_m_s": "--speed",
    "origin": "--home",
}
#: Flags that shape the mission and the planning run, in both modes.
RUN_FLAGS = {
    "mission.autopilot": "--autopilot",
    "mission.hold_s": "--hold-s",
    "mission.then": "--then",
    "mission.spline": "--spline",
    "mission.max_fence_items": "--fence-max-items",
    "mission.altitude_frame": "--altitude-frame",
    "takeoff_alt_m": "--takeoff-alt",
    "time_limit_s": "--time-limit",
}


def flag_message(text: str, flags: dict[str, str]) -> str:
    """``text`` with each library field name it mentions replaced by the flag that sets it."""
    pattern = re.compile(r"(?<![\w.-])(" + "|".join(re.escape(k) for k in sorted(flags, key=len, reverse=True)) + r")(?![\w.])")
    return pattern.sub(lambda m: flags[m.group(1)], text)


def _real_problem(args: argparse.Namespace) -> PlanProblem:
    """The PlanProblem of ``--home/--user``: origin = home, user on home's ground level."""
    if not args.home:
        from ..vehicle import quiet_mavsdk, read_vehicle_home  # only the vehicle link imports mavsdk

        connection = connection_from_args(args, url=args.connect or DEFAULT_CONNECT_URL)
        quiet_mavsdk("OFF")  # our own line says what failed
        announce(connection)
        try:
            # the start of the path, its autopilot, and its navigation parameters for the predicted flight (#17)
            vehicle = read_vehicle_home(connection, options=link_options(args), with_limits=True)
        except VehicleError as exc:
            if args.connect:
                raise
            raise VehicleError(f"{exc}; or plan without a vehicle: --home LAT,LON[,ALT]") from None
        vehicle_home, args.vehicle_autopilot, args.flight_limits = vehicle.home, vehicle.autopilot, vehicle.limits
        # The vehicle reports float32 metres (488.0000305...): centimetres are what it knows.
        home = GeoPoint(vehicle_home.lat_deg, vehicle_home.lon_deg, round(vehicle_home.alt_m, 2))
        args.home_source, args.home_alt_given = f"vehicle at {connection.url}", True
    else:
        home = parse_lat_lon(args.home, "--home", with_alt=True)
        args.home_source, args.home_alt_given = "--home", len(str(args.home).split(",")) == 3
    user = parse_lat_lon(args.user, "--user")
    if (home.lat_deg, home.lon_deg) == (user.lat_deg, user.lon_deg):
        raise InputError("--user is the same position as --home: the UAV is already there")
    user_xy = geodetic_to_enu(np.array([[user.lat_deg, user.lon_deg, home.alt_m]]), home)[0, :2]
    if float(np.hypot(*user_xy)) > 100_000:
        raise InputError(f"--user is {np.hypot(*user_xy) / 1000:.0f} km from --home: more than 100 km, check the coordinates")
    takeoff = DEFAULT_TAKEOFF_ALT_M if args.takeoff_alt is None else args.takeoff_alt
    altitude = DEFAULT_ALTITUDE_M if args.altitude is None else args.altitude
    if altitude > MAX_ALTITUDE_M:
        raise InputError(f"--altitude {altitude:g} m is above {MAX_ALTITUDE_M:g} m: give metres above the user, e.g. 60")
    if takeoff > altitude:
        raise InputError(f"--takeoff-alt {takeoff:g} m is above the serving altitude {altitude:g} m: lower it")
    clearance_m = DEFAULT_CLEARANCE_M if args.clearance is None else args.clearance
    fields = dict(
        start_enu=(0.0, 0.0, takeoff),
        user_enu=(float(user_xy[0]), float(user_xy[1]), 0.0),
        channel=ch.preset(args.channel or DEFAULT_CHANNEL),
        requirement=_requirement(args) or DEFAULT_REQUIREMENT,
        altitude_m=altitude,
        speed_m_s=DEFAULT_SPEED_M_S if args.speed is None else args.speed,
        climb_limit_deg=DEFAULT_CLIMB_LIMIT_DEG if args.climb_limit is None else args.climb_limit,
        serving_margin_m=DEFAULT_SERVING_MARGIN_M if args.serving_margin is None else args.serving_margin,
        origin=home,
    )
    # Every field is checked (climb limit included) before the obstacles are loaded.
    PlanProblem(world=World(), **fields)
    # The planning area holds home and every user (several with `plan --user A --user B`, cli/multi.py);
    # only obstacles reaching it are kept, and the planners stay inside it, so none is missed.
    also = [GeoPoint(lat, lon, home.alt_m) for lat, lon in getattr(args, "area_points", None) or ()]
    area, _ = planning_area_m(home, [user, *also])
    args.obstacle_set = None
    args.home_alt_m = home.alt_m
    dem = load_dem(args.terrain) if args.terrain else None
    obstacles: tuple = ()
    if args.obstacles:
        args.obstacle_set = load_obstacles_for_flight(args.obstacles, home, user, also=also)
        obstacles = args.obstacle_set.obstacles
    problem = PlanProblem(world=World(tuple(obstacles), Clearance(clearance_m, clearance_m), area), **fields)
    return problem if dem is None else problem_over_terrain(problem, dem)


def _ground_line(problem: PlanProblem, home_alt_given_m: float | None) -> str:
    """What the altitudes stand on: the DEM, or flat ground at home's altitude."""
    terrain = problem.world.terrain
    if terrain is None:
        return (f"terrain: none: the ground is taken as flat at home's altitude ({problem.origin.alt_m:g} m AMSL); "
                "--terrain FILE for a DEM")
    (x0, x1), (y0, y1) = terrain.bounds_m
    line = (
        f"terrain: {terrain.source} ({terrain.crs}): home's ground {terrain.origin_ground_amsl_m:.1f} m AMSL, "
        f"the user's {problem.user_enu[2]:+.1f} m from it; {terrain.top_m.size} cells of {terrain.cell_m:.1f} m "
        f"over {x1 - x0:.0f} x {y1 - y0:.0f} m, ground {terrain.top_m.min():+.1f}..{terrain.top_m.max():+.1f} m"
    )
    if home_alt_given_m is not None and abs(home_alt_given_m - terrain.origin_ground_amsl_m) > 2.0:
        line += f" (home's given {home_alt_given_m:g} m AMSL is replaced by the DEM's ground)"
    return line


def _defaults_line(problem: PlanProblem, takeoff_m: float, tolerance_m: float) -> str:
    c = problem.world.clearance
    return (
        f"settings: altitude {problem.altitude_m - problem.user_enu[2]:g} m above the user, clearance {c.horizontal_m:g} m "
        f"(sideways and above), speed {problem.speed_m_s:g} m/s, climb limit {problem.climb_limit_deg:g} deg, "
        f"take-off {takeoff_m:g} m, tolerance {tolerance_m:g} m, requirement {problem.requirement.describe()} "
        f"with a {problem.serving_margin_m:g} m margin"
    )


def _count(n: int, noun: str, plural: str | None = None) -> str:
    """``1 waypoint``, ``3 waypoints``."""
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"


#: What the one distance of a plan counts (printed and in ``--json``).
DISTANCE_INCLUDES = "vertical take-off, climb and path to the serving point; the hold not included"
SCENARIO_DISTANCE_INCLUDES = "path from the scenario's start to the serving point, as the paper's Table 5 counts it"


def _mission_facts(mission, trajectory: Trajectory, out: str | None) -> dict:
    waypoints = sum(i.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_SPLINE_WAYPOINT) for i in mission.items)
    hold = next(i for i in mission.items if i.command in (MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TIME))
    return {
        "file": out, "autopilot": mission.autopilot.value, "items": len(mission.items), "waypoints": waypoints,
        "hold": hold.command.name, "hold_lat_deg": hold.lat_deg, "hold_lon_deg": hold.lon_deg,
        "hold_alt_rel_m": round(float(hold.z), 2), "fence_zones": len(mission.fence),
        "takeoff_alt_m": trajectory.takeoff_alt_m, "path_method": trajectory.method,
        "max_deviation_m": round(float(trajectory.max_deviation_m), 3),
    }


def _mission_summary(facts: dict) -> str:
    fence = f", {_count(facts['fence_zones'], 'fence zone')}" if facts["fence_zones"] else ""
    where = "stdout" if is_stdout(facts["file"]) else facts["file"]
    return (
        f"mission: {_count(facts['items'], 'item')} for {facts['autopilot']} (take-off to {facts['takeoff_alt_m']:.1f} m, "
        f"{_count(facts['waypoints'], 'waypoint')}, {facts['hold']} at {facts['hold_lat_deg']:.7f},{facts['hold_lon_deg']:.7f} "
        f"{facts['hold_alt_rel_m']:.1f} m above home{fence}); path {facts['path_method']}, max deviation "
        f"{facts['max_deviation_m']:.2f} m; written to {where}"
    )


def _autopilot(args: argparse.Namespace) -> Autopilot:
    """Whose items to write: ``--autopilot``, else the connected vehicle's (``plan --connect``),
    else ArduPilot for a ``.waypoints`` file, else PX4."""
    if args.autopilot:
        return Autopilot(args.autopilot)
    detected = getattr(args, "vehicle_autopilot", None)
    if detected in (Autopilot.ARDUPILOT, Autopilot.PX4):
        return detected
    if args.out and not is_stdout(args.out) and Path(args.out).suffix.lower() == ".waypoints":
        return Autopilot.ARDUPILOT
    return Autopilot.PX4


def autopilot_line(args: argparse.Namespace) -> str | None:
    """What ``plan --connect`` says of the vehicle's autopilot (its heartbeat's), or None without a vehicle."""
    detected = getattr(args, "vehicle_autopilot", None)
    if detected is None:
        return None
    names = {Autopilot.ARDUPILOT: "ArduPilot", Autopilot.PX4: "PX4", Autopilot.GENERIC: "neither PX4 nor ArduPilot"}
    if args.autopilot and Autopilot(args.autopilot) is not detected:
        return (f"autopilot: the vehicle's heartbeat says {names[detected]}, items written for "
                f"{names[Autopilot(args.autopilot)]} as --autopilot {args.autopilot} asks")
    if args.autopilot:
        return f"autopilot: {names[detected]} (the vehicle's heartbeat and --autopilot agree)"
    if detected is Autopilot.GENERIC:
        return f"autopilot: the vehicle's heartbeat says {names[detected]}; items written for {names[_autopilot(args)]} (give --autopilot to choose)"
    return f"autopilot: {names[detected]}, detected from the vehicle's heartbeat (--autopilot overrides)"


#: Decimals kept in ``--json`` by key suffix: 1e-8 deg is a millimetre, altitudes to the
#: centimetre; the report file keeps every digit.
_DECIMALS = (("_deg", 8), ("alt_m", 2), ("alt_rel_m", 2), ("_enu", 3), ("_m", 3), ("_s", 3), ("_j", 2))


def _round_for_people(data: dict) -> None:
    for key, value in list(data.items()):
        if isinstance(value, dict):
            _round_for_people(value)
            continue
        digits = next((d for suffix, d in _DECIMALS if key.endswith(suffix)), None)
        if digits is None:
            continue
        if isinstance(value, float):
            data[key] = round(value, digits)
        elif isinstance(value, list) and all(isinstance(v, (int, float)) for v in value):
            data[key] = [round(float(v), digits) for v in value]


def _geo(origin: GeoPoint) -> dict:
    return {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m}


def run(args: argparse.Namespace) -> int:
    if multi_cli.wanted(args):  # several users, a tour or a fleet: pso_mission.cli.multi
        if args.terrain and args.uav_home:
            raise InputError("--terrain flies a fleet from one home (--home): a home per UAV stands on its own ground, "
                             "which its mission's altitudes (relative to home) do not follow yet: drop --uav-home")
        return multi_cli.run(args)
    args.user = args.user[0] if args.user else None
    flags = dict(RUN_FLAGS) if args.scenario else {**REAL_FLAGS, **RUN_FLAGS}
    try:
        return _run(args)
    except InputError as exc:
        raise type(exc)(flag_message(str(exc), flags), field=exc.field) from exc


def _obstacle_source(args: argparse.Namespace) -> tuple[str, str | None]:
    """(name, SHA-256) of the obstacle file, recorded where a plan file leaves obstacles out."""
    if not getattr(args, "obstacles", None):
        return "", None
    import hashlib

    return Path(args.obstacles).name, hashlib.sha256(Path(args.obstacles).read_bytes()).hexdigest()


def _run(args: argparse.Namespace) -> int:
    _check_combination(args)
    if args.altitude_frame == AltitudeFrame.TERRAIN.value and not args.terrain:
        raise InputError("--altitude-frame terrain needs --terrain FILE: heights above the ground come from the DEM")
    output = Output(json_mode=args.json, stdout_files=[("--report", args.report), ("--out", args.out)])
    if args.out and not is_stdout(args.out) and Path(args.out).suffix.lower() not in (".plan", ".waypoints"):
        raise InputError(f"--out {args.out} must end in .plan (QGroundControl) or .waypoints (Mission Planner), or be - (stdout)")
    mission_options = None
    if args.out or not args.scenario:
        # Without --out the mission is built all the same (not written): the flight's one distance
        # is the same with or without a mission file.
        mission_options = MissionOptions(
            autopilot=_autopilot(args), hold_s=args.hold_s, then=args.then, spline=args.spline, fence=args.fence,
            max_fence_items=args.fence_max_items, altitude_frame=args.altitude_frame or AltitudeFrame.RELATIVE,
        )
    if args.scenario:
        scenario = load_scenario(args.scenario)
        problem, name = scenario.problem, scenario.name
        takeoff_m = DEFAULT_TAKEOFF_ALT_M if args.takeoff_alt is None else args.takeoff_alt
    else:
        scenario, name = None, None
        problem = _real_problem(args)
        takeoff_m = problem.start_enu[2]
        if mission_options is not None and mission_options.autopilot is not _autopilot(args):
            mission_options = replace(mission_options, autopilot=_autopilot(args))  # the vehicle's own
    limits = getattr(args, "flight_limits", None)
    if limits is not None:
        from ..mavlink.flighttime import format_limits

        output.say(format_limits(limits))
    if args.time_limit is not None:
        problem = replace(problem, time_limit_s=args.time_limit)
    tolerance_m = DEFAULT_TOLERANCE_M if args.tolerance is None else args.tolerance
    planner_options = None
    if args.objective != "energy":
        if args.planner != "swarm":
            raise InputError(f"--objective {args.objective} is an option of the swarm planner: add --planner swarm or drop --objective")
        autopilot = args.autopilot if args.autopilot in ("ardupilot", "px4") else (
            mission_options.autopilot.value if mission_options is not None and mission_options.autopilot.value != "generic" else "px4")
        planner_options = {"objective": args.objective, "autopilot": autopilot}
        if limits is not None and limits.autopilot.value == autopilot:
            planner_options["limits"] = limits  # the connected vehicle's own parameters
    outcome = plan_mission(
        problem, planner=args.planner, seed=args.seed, mission=mission_options, planner_options=planner_options,
        trajectory=TrajectoryOptions(tolerance_m=tolerance_m, takeoff_alt_m=takeoff_m), name=name,
        mission_path=args.out, report_path=args.report, flight_limits=limits,
        obstacle_source=_obstacle_source(args),
    )
    result, mission, report = outcome.plan.result, outcome.mission, outcome.report.figures
    origin = problem.origin
    end = np.asarray(report["endpoint_enu"], dtype=float)
    data: dict = {
        "command": "plan", "mode": "scenario" if scenario is not None else "flight", "scenario": name,
        "planner": result.planner, "seed": args.seed, "planning_time_s": round(float(result.planning_time_s), 3),
        "requirement": problem.requirement.to_dict(),
        "user_enu": list(problem.user_enu), "endpoint_enu": end.tolist(), "point_b_enu": report["point_b_enu"],
        "plos": report["plos_endpoint"], "rate_mbps": report["rate_mbps_endpoint"],
        "rate_fraction": report["rate_fraction_endpoint"],
    }
    if origin is not None:
        user_geo = enu_to_geodetic(np.asarray(problem.user_enu), origin)[0]
        lat, lon, alt = enu_to_geodetic(end, origin)[0]
        data["user"] = {"lat_deg": float(user_geo[0]), "lon_deg": float(user_geo[1]), "alt_m": float(user_geo[2])}
        data["serving_point"] = {"lat_deg": float(lat), "lon_deg": float(lon), "alt_rel_m": float(end[2]), "alt_m": float(alt)}
    if scenario is not None:
        path_metrics = problem.metrics(result.path_enu)  # the paper's figures: from the start, whatever is written
        data.update(distance_m=path_metrics.distance_m, time_s=path_metrics.time_s, energy_j=path_metrics.energy_j,
                    distance_includes=SCENARIO_DISTANCE_INCLUDES,
                    home={**_geo(origin), "alt_given": True, "source": "scenario"} if origin is not None else None,
                    obstacles=None)
        output.say(
            f"{scenario.name}: {_count(len(result.path_enu), 'node')}, planner {result.planner}, seed {args.seed}, "
            f"requirement {problem.requirement.describe()}, planned in {result.planning_time_s:.2f} s"
        )
        output.say(_table(scenario, {**report, "distance_m": path_metrics.distance_m, "time_s": path_metrics.time_s,
                                     "energy_j": path_metrics.energy_j}, result.planner))
    else:
        data.update(distance_m=report["distance_m"], time_s=report["time_s"], energy_j=report["energy_j"],
                    distance_includes=DISTANCE_INCLUDES,
                    home={**_geo(origin), "alt_given": args.home_alt_given,
                          "source": "--home" if args.home_source == "--home" else "vehicle"},
                    vehicle_autopilot=getattr(args, "vehicle_autopilot", None) and args.vehicle_autopilot.value)
        loaded = args.obstacle_set
        data["obstacles"] = None if loaded is None else {
            "file": str(args.obstacles), "within_area": len(loaded.obstacles), "ignored": loaded.n_ignored,
            "area_m": [list(axis) for axis in loaded.area_m]}
        c = problem.world.clearance
        data["settings"] = {
            "altitude_m": problem.altitude_m - problem.user_enu[2], "clearance_m": c.horizontal_m, "speed_m_s": problem.speed_m_s,
            "climb_limit_deg": problem.climb_limit_deg, "takeoff_alt_m": takeoff_m, "tolerance_m": tolerance_m,
            "serving_margin_m": problem.serving_margin_m,
        }
        output.say(_defaults_line(problem, takeoff_m, tolerance_m))
        output.say(_ground_line(problem, args.home_alt_m if args.home_alt_given else None))
        data["ground"] = {"model": report["ground_model"], "home_ground_amsl_m": report["home_ground_amsl_m"],
                          "user_ground_amsl_m": report["user_ground_amsl_m"],
                          "min_height_above_ground_m": report["min_height_above_ground_m"]}
        if problem.world.terrain is not None:
            pass  # home's altitude is the DEM's ground: said on the terrain line
        elif args.home_source == "--home" and not args.home_alt_given:
            output.say("home altitude: not given, taken as 0 m above mean sea level (mission altitudes are relative to "
                       "home, so only the AMSL figures depend on it; give --home LAT,LON,ALT)")
        elif args.home_source != "--home":
            output.say(f"home: {origin.lat_deg:.7f},{origin.lon_deg:.7f} at {origin.alt_m:.2f} m AMSL, from the "
                       f"{args.home_source}")
        said = autopilot_line(args)
        if said:
            output.say(said)
        if loaded is not None:
            output.say(f"obstacles: {loaded.describe()} ({Path(args.obstacles).name})")
        user = np.asarray(problem.user_enu)
        output.say(
            f"planned with {result.planner} (seed {args.seed}) in {result.planning_time_s:.2f} s: "
            f"{_count(len(problem.world.obstacles), 'obstacle')}, user {math.hypot(*user[:2]):.0f} m from home"
        )
        sp = data["serving_point"]
        output.say(
            f"serving point {sp['lat_deg']:.7f},{sp['lon_deg']:.7f} at {end[2]:.1f} m above home "
            f"({end[2] - problem.user_enu[2]:.1f} m above the user's ground): "
            f"P_LoS {report['plos_endpoint']:.3f}, rate {report['rate_mbps_endpoint']:.2f} Mbit/s "
            f"({100 * report['rate_fraction_endpoint']:.1f} % of B)"
        )
        output.say(f"flight {report['distance_m']:.0f} m, {report['time_s']:.0f} s, {report['energy_j']:.0f} J: "
                   f"{DISTANCE_INCLUDES}")
        if "predicted_px4_time_to_serving_s" in report:
            def which(autopilot: str) -> str:
                source = report.get(f"predicted_{autopilot}_parameters", "defaults")
                if source.startswith("defaults"):
                    return "default parameters" + source[len("defaults"):]
                return f"the {source}'s parameters"

            energy_on = limits.autopilot.value if limits is not None and limits.autopilot.value in ("ardupilot", "px4") else "px4"
            output.say(
                f"predicted time to the serving point: {report['predicted_ardupilot_time_to_serving_s']:.0f} s on ArduCopter "
                f"({which('ardupilot')}), {report['predicted_px4_time_to_serving_s']:.0f} s on PX4 ({which('px4')}); "
                f"climb, acceleration and turns included, on PX4 the airframe's drag too; energy along the "
                f"{'ArduCopter' if energy_on == 'ardupilot' else 'PX4'} profile "
                f"{report[f'predicted_{energy_on}_energy_profile_j'] / 1000:.1f} kJ"
            )
    data["mission"] = None
    if mission is not None and args.out:
        data["mission"] = _mission_facts(mission, outcome.plan.trajectory, args.out)
        output.say(_mission_summary(data["mission"]))
        data["mission"]["altitude_frame"] = mission_options.altitude_frame.value
        output.say(f"altitudes: {mission_options.altitude_frame.describe()}")
        if scenario is not None:
            flown = outcome.plan.trajectory
            output.say(f"the mission flies {problem.metrics(flown.path_enu).distance_m:.0f} m: the path plus the "
                       f"take-off from the ground to the start")
    data["report_file"] = args.report
    _round_for_people(data)
    if args.report:
        output.say(f"report written to {'stdout' if is_stdout(args.report) else args.report}")
    output.emit(data)
    return 0
