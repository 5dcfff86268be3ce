"""``upload``, ``fly``, ``sim`` and the vehicle commands ``status``, ``download``, ``hold``, ``rtl``, ``land``."""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
from dataclasses import replace

from pso_mission.errors import InputError
from pso_mission.model.geodesy import GeoPoint, parse_lat_lon
from pso_mission.mavlink.mission import Autopilot, Mission

from .common import (
    Output, add_connection_arguments, add_json_argument, announce, connection_from_args, link_options, non_negative_float,
    positive_float, positive_int,
)

#: MAVSDK's log levels, least to most severe, and OFF (``--mavsdk-log``).
MAVSDK_LOG_LEVELS = ("DEBUG", "INFO", "WARN", "ERROR", "OFF")

__all__ = ["register"]


def _read_mission(path: str) -> Mission:
    from pso_mission.mavlink.files import read_mission

    return read_mission(path)


def _vehicle_parser(sub: argparse._SubParsersAction, name: str, help: str, description: str, func, *,
                    file_help: str | None = None, fence: str | None = None, transfers: bool = False,
                    json_what: str | None = None, files: str | None = None) -> argparse.ArgumentParser:
    """One vehicle sub-command with the options they share, in one order: FILE (``file_help``),
    the connection, ``--fence`` (its help), the transfer time-out and retries, MAVSDK's log,
    and ``--json`` (for ``json_what``: a failure then prints one error object too)."""
    p = sub.add_parser(name, help=help, description=description)
    if file_help is not None:
        # files="+" (fly): several mission files (a fleet flown at once, pso_mission.cli.multi.run_fly_fleet)
        p.add_argument("file", metavar="FILE", help=file_help, **({"nargs": files} if files else {}))
    add_connection_arguments(p)
    if fence is not None:
        p.add_argument("--fence", action="store_true", help=fence)
    if transfers:
        p.add_argument("--timeout", type=positive_float, default=60.0, metavar="S",
                       help="time-out of one upload or download, seconds (default 60)")
        p.add_argument("--retries", type=int, default=3, metavar="N", help="attempts per transfer (default 3)")
    p.add_argument("--mavsdk-log", default="OFF", choices=MAVSDK_LOG_LEVELS, type=str.upper, metavar="LEVEL",
                   help="show MAVSDK's own log from this level up: DEBUG (everything), INFO, WARN, ERROR; "
                        "default OFF (pso-mission's own lines say what failed)")
    if json_what is not None:
        add_json_argument(p, json_what)
        func = _json_errors(name, func)
    p.set_defaults(func=func)
    return p


def _json_errors(command: str, func):
    """``func`` that, with ``--json``, also prints a failure as one JSON object on stdout
    (``ok`` false, the message, the exit code; docs/json.md); the one line on stderr stays."""
    import functools
    import json

    from pso_mission.errors import PsoMissionError

    @functools.wraps(func)
    def run(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except PsoMissionError as exc:
            if args.json and not getattr(args, "json_emitted", False):
                message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                sys.stdout.write(json.dumps({"command": command, "ok": False, "error": message,
                                             "exit_code": int(exc.exit_code)}) + "\n")
                sys.stdout.flush()
            raise

    return run


MISSION_FILE = "mission file (.plan or .waypoints)"


def register(sub: argparse._SubParsersAction) -> None:
    _vehicle_parser(
        sub, "upload", "upload a mission to a vehicle, read it back and verify it",
        "Upload a .plan or .waypoints mission (and, with --fence, its geofence) to the vehicle, read it back "
        "and compare every field the autopilot stores. Succeeds only when the read-back matches.\n\n"
        "example:\n  pso-mission sim &\n  pso-mission upload missions/city/city-px4.plan --fence\n"
        "  pso-mission upload mission.waypoints --connect tcp:127.0.0.1:5760 --json",
        run_upload, file_help=MISSION_FILE, fence="upload and verify the mission's geofence too", transfers=True,
        json_what="the verified upload",
    )

    p = _vehicle_parser(
        sub, "fly", "upload, arm, take off and fly a mission to its serving point, logging the link",
        "Upload and verify the mission, arm, take off, start it and follow it to the serving point, "
        "showing item i/n, distance to go and the link rate; log every telemetry sample with its P_LoS "
        "and rate, and print a summary (time, distance, energy, rates, time served).\n\n"
        "example:\n  pso-mission sim --speedup 10 &\n"
        "  pso-mission fly mission.plan --log flight.csv --time-scale 10",
        run_fly, file_help=MISSION_FILE + "; several, or the --report JSON of plan --uavs N: a fleet flown at once, "
        "vehicle k on --connect's port + k (or one URL each, comma-separated)",
        fence="upload and verify the mission's geofence too", transfers=True, json_what="the flight's summary", files="+",
    )
    p.add_argument("--log", metavar="FILE.csv", help="write every telemetry sample with its link quality here ('-': stdout)")
    p.add_argument("--user", metavar="LAT,LON", help="ground user position (default: the mission file's metadata)")
    p.add_argument(
        "--time-scale", type=positive_float, default=1.0, metavar="K",
        help="vehicle seconds per wall second, for simulators run faster than real time (default 1)",
    )
    p.add_argument("--flight-timeout", type=positive_float, default=900.0, metavar="S", help="give up when the serving point is not reached and served this long after the start (wall clock from the mission's read-back before arming; a fleet's vehicle: from its launch; default 900)")
    p.add_argument("--stall-timeout", type=positive_float, default=60.0, metavar="S",
                   help="fail if the vehicle makes no progress for this long (wall clock, default 60)")
    p.add_argument("--arrival-radius", type=positive_float, default=2.0, metavar="M",
                   help="the serving point counts as reached within this 3D distance, metres (default 2)")
    p.add_argument(
        "--scenario", metavar="NAME|FILE",
        help="scenario whose user, requirement and obstacles judge the logged samples (default: the mission's plan)",
    )
    p.add_argument("--serve-s", type=non_negative_float, metavar="S",
                   help="hold at the serving point this long (vehicle seconds) and measure the service "
                        "(default: the mission's hold, else 30)")
    p.add_argument("--min-share", type=non_negative_float, metavar="F",
                   help="succeed only if the requirement held at least this share of the hold (0..1, default 0.9); "
                        "a tour of several users: this share of each user's hold (default: every user for its whole hold)")
    p.add_argument("--clearance-margin", type=non_negative_float, metavar="M",
                   help="hold and fail when the vehicle comes closer than this to an obstacle "
                        "(default: half the planned clearance)")
    p.add_argument("--home-tolerance", type=positive_float, default=5.0, metavar="M",
                   help="refuse to start when the vehicle's home is farther than this from the planned home (default 5)")
    p.add_argument("--in-air", action="store_true",
                   help="accept a vehicle that is already flying: the mission is flown on from where it is, "
                        "after checking that way against the obstacles")
    p.add_argument("--on-interrupt", choices=["hold", "rtl", "land", "continue"], default="hold",
                   help="what the vehicle does on Ctrl-C or SIGTERM: hold (position hold where it is), rtl (return "
                        "to launch and land), land (land where it is), continue (keep flying the mission) (default hold)")
    p.add_argument("--fix-timeout", type=non_negative_float, default=60.0, metavar="S",
                   help="wait this long (wall clock) for the position, 3-D fix and home of a vehicle just booted, "
                        "then refuse; 0 refuses at once (default 60)")
    p.add_argument("--link-timeout", type=positive_float, default=10.0, metavar="S",
                   help="end the flight when no telemetry came for this long (wall clock): the link to the "
                        "vehicle is lost (default 10)")

    _vehicle_parser(
        sub, "status", "show the vehicle's connection, mode, arming, landed state, battery, fix, position and mission progress",
        "Connect and print what the vehicle reports about itself: autopilot and connection, flight mode, "
        "armed, landed state, GPS fix, position and home, mission progress, battery and health. A field "
        "the vehicle does not report within a few seconds shows as unknown.\n\n"
        "example:\n  pso-mission status\n  pso-mission status --connect udp:127.0.0.1:14550 --json",
        run_status, json_what="the status",
    )
    _vehicle_parser(
        sub, "download", "download the mission on the vehicle to a .plan or .waypoints file",
        "Download the mission stored on the vehicle (and, with --fence, its geofence) and write it as a "
        "QGroundControl .plan or a Mission Planner .waypoints file, in the frames those tools edit; "
        "ArduPilot's home item becomes the file's home.\n\n"
        "example:\n  pso-mission download onboard.plan\n  pso-mission download onboard.waypoints --fence",
        run_download, transfers=True, fence="download the geofence too",
        file_help="where to write it (.plan: QGroundControl, .waypoints: Mission Planner; '-' = .plan on stdout)",
    )
    for name, what in (("hold", "hold position where the vehicle is"), ("rtl", "return to launch (and land there)"),
                       ("land", "land where the vehicle is")):
        p = _vehicle_parser(
            sub, name, f"tell the vehicle to {what}; waits until it reports the new mode",
            f"Tell the vehicle to {what}, and wait until it reports that flight mode (a return or a "
            f"landing that completes first counts too). Fails with one line if it refuses or does not "
            f"switch.\n\nexample:\n  pso-mission {name}\n  pso-mission {name} --connect udp:127.0.0.1:14550",
            run_command,
        )
        p.set_defaults(vehicle_command=name)

    from pso_mission.sim import DEFAULT_HOME, DEFAULT_SIM_URL

    p = sub.add_parser(
        "sim", help="run the built-in simulated multicopter (PX4 SITL conventions)",
        description=(
            "A simulated multicopter that speaks MAVLink like PX4 SITL (or ArduPilot with --autopilot ardupilot): "
            "stores missions and fences, arms, takes off, flies missions, holds, returns and lands, with "
            "simulated time running --speedup times faster than the wall clock. It runs until Ctrl-C "
            "(or --duration).\n\n"
            "example:\n  pso-mission sim --speedup 10 &\n"
            "  pso-mission sim --home -35.363261,149.165230,584 --autopilot ardupilot --connect udpout:127.0.0.1:14550"
        ),
    )
    p.add_argument(
        "--connect", default=DEFAULT_SIM_URL, metavar="URL",
        help=f"where the vehicle talks, on loopback: udpout://HOST:PORT (send to a listening ground station, "
             f"as PX4 SITL does; also udpout:HOST:PORT) or udpin://HOST:PORT (listen; also udp:HOST:PORT, "
             f"HOST:PORT) (default {DEFAULT_SIM_URL})",
    )
    p.add_argument(
        "--home", metavar="LAT,LON,ALT",
        help=f"home position, altitude AMSL (default {DEFAULT_HOME.lat_deg},{DEFAULT_HOME.lon_deg},{DEFAULT_HOME.alt_m:g})",
    )
    p.add_argument("--speedup", type=positive_float, default=1.0, metavar="K", help="simulated seconds per wall second (default 1)")
    p.add_argument("--autopilot", choices=[a.value for a in (Autopilot.PX4, Autopilot.ARDUPILOT)], default="px4",
                   help="heartbeat and mission rules of this autopilot: px4 (PX4 SITL's) or ardupilot "
                        "(ArduCopter's: seq 0 is home) (default px4)")
    p.add_argument("--speed", type=positive_float, default=5.0, metavar="M/S", help="cruise speed until DO_CHANGE_SPEED, m/s (default 5)")
    p.add_argument("--climb", type=positive_float, default=None, metavar="M/S",
                   help="climb rate limit, m/s (default: the autopilot's, ArduCopter 2.5, PX4 3)")
    p.add_argument("--system-id", type=int, default=1, metavar="N",
                   help="MAVLink system id, 1-255 (default 1); give each of several simulators its own")
    p.add_argument("--reject-seq", type=int, metavar="N", help="reject the upload of item N with MISSION_ACK INVALID (for tests)")
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S wall seconds (default: run until interrupted)")
    p.add_argument("--count", type=positive_int, default=1, metavar="N",
                   help="N vehicles (a fleet) on consecutive ports from --connect's, system ids from --system-id on (default 1)")
    p.add_argument("--terrain", metavar="FILE", action="append",
                   help="ground elevation (AMSL) under the vehicle from a DEM: a GeoTIFF, or SRTM .hgt tiles (repeat "
                        "for several); items in frame 10 "
                        "(above terrain, ArduPilot) are flown above it; home's altitude is the DEM's ground when --home "
                        "gives none (default: no terrain data: ArduPilot's terrain failsafe returns such a mission home)")
    p.set_defaults(func=run_sim)


def _options(args: argparse.Namespace):
    from pso_mission.vehicle import quiet_mavsdk

    quiet_mavsdk(args.mavsdk_log)
    return link_options(args, transfer_timeout_s=getattr(args, "timeout", 60.0), retries=getattr(args, "retries", 3))


def run_upload(args: argparse.Namespace) -> int:
    from pso_mission.vehicle import upload_mission

    output = Output(json_mode=args.json)
    connection = connection_from_args(args)
    options = _options(args)
    mission = _read_mission(args.file)
    announce(connection)
    report = upload_mission(connection, mission, fence=args.fence, options=options)
    fence = f" and {_count(len(report.fence), 'fence item')}" if args.fence else ""
    n = report.download_retries
    retries = f", {n} read-back retr{'y' if n == 1 else 'ies'}" if n else ""
    output.say(
        f"uploaded {_count(len(report.items), 'mission item')}{fence} to the {report.autopilot.value} vehicle at "
        f"{connection.url}; read back and verified ({_count(report.attempts, 'attempt')}{retries}, {report.duration_s:.2f} s)"
    )
    output.emit({
        "command": "upload", "file": str(args.file), "connect": connection.url, "connect_given": connection.given,
        "autopilot": report.autopilot.value, "mission_items": len(report.items),
        "fence_items": len(report.fence) if args.fence else None, "verified": True,
        "attempts": report.attempts, "download_retries": report.download_retries,
        "duration_s": round(report.duration_s, 3), "ok": True,
    })
    args.json_emitted = True
    return 0


def _count(n: int, noun: str) -> str:
    """``1 mission item``, ``2 mission items``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


class _Progress:
    """The live progress line on stderr: rewritten in place on a terminal, every few seconds otherwise."""

    def __init__(self, stream=None) -> None:
        self.stream = stream or sys.stderr  # looked up now: tests replace sys.stderr
        self.tty = self.stream.isatty()
        self._last = -1e9

    def show(self, time_s: float, text: str) -> None:
        period = 0.2 if self.tty else 5.0
        if time_s - self._last < period:
            return
        self._last = time_s
        if self.tty:
            self.stream.write("\r" + text.ljust(78))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _print_status_lines(status, stream=None, prefix: str = "") -> None:
    """Battery and health when the vehicle reports them (fly's preflight, status)."""
    stream = stream or sys.stderr
    battery = []
    if status.battery_remaining_pct is not None:
        battery.append(f"{status.battery_remaining_pct:.0f} %")
    if status.battery_voltage_v is not None:
        battery.append(f"{status.battery_voltage_v:.1f} V")
    if battery:
        print(f"{prefix}battery: {', '.join(battery)}", file=stream)
    if status.health is not None:
        bad = sorted(k[3:] for k, v in status.health.items() if not v)
        print(f"{prefix}health: {'all OK' if not bad else 'not OK: ' + ', '.join(bad)}", file=stream)


def run_fly(args: argparse.Namespace) -> int:
    from pso_mission.vehicle import flightlog
    from pso_mission.vehicle.clearance_watch import ClearanceWatch
    from pso_mission.errors import VehicleError
    from pso_mission.vehicle import VehicleLink
    from pso_mission.vehicle.service import DEFAULT_MIN_SHARE
    from pso_mission.vehicle.flight import FlightOptions, fly

    from pso_mission.atomic import check_writable

    from .multi import fleet_files, print_tour_service, run_fly_fleet, unserved_user, user_log_columns

    fleet = fleet_files(args)
    if fleet is not None:
        return run_fly_fleet(args, fleet)
    args.file = args.file[0]
    output = Output(json_mode=args.json, stdout_files=[("--log", args.log)])
    if args.log:
        check_writable(args.log)
    connection = connection_from_args(args)
    options = _options(args)
    mission = _read_mission(args.file)
    # A tour of several users (pso_mission.multi) has no one serving point to hold at: its
    # service is judged per user from the log; fly then ends at the tour's last point.
    planned = _flight_problem(args, mission)
    several = len((mission.metadata or {}).get("users") or getattr(planned, "users", None) or ()) > 1
    # One hover point for every user ("together") holds there like a one-user mission.
    tour = several and (mission.metadata or {}).get("serve") != "together"
    # A tour's --min-share is per user (judged from the log after the flight, cli/multi.unserved_user).
    min_share = 0.0 if tour else (args.min_share if args.min_share is not None else DEFAULT_MIN_SHARE)
    serve_s = args.serve_s if args.serve_s is not None else (0.0 if tour else None)
    if (args.min_share or 0.0) > 1:
        raise InputError(f"--min-share {args.min_share:g} is a share between 0 and 1 (e.g. 0.9 for 90 %)")
    flight_options = FlightOptions(
        fence=args.fence, timeout_s=args.flight_timeout, tolerance_m=args.arrival_radius, stall_s=args.stall_timeout,
        serve_s=serve_s, min_share=min_share, time_scale=args.time_scale,
        home_tolerance_m=args.home_tolerance, in_air=args.in_air, on_interrupt=args.on_interrupt,
        fix_timeout_s=args.fix_timeout, link_timeout_s=args.link_timeout,
    )
    problem = planned
    user = parse_lat_lon(args.user, "--user") if args.user else None
    if problem is None and user is None:
        raise InputError("no user position: give --user LAT,LON or use a mission file planned by pso-mission")
    if problem is not None and user is not None:
        problem = flightlog.problem_for_user(problem, user)
    elif user is not None:
        user = GeoPoint(user.lat_deg, user.lon_deg, mission.home.alt_m)
    # The obstacles and clearance travel with the plan (whatever file it was planned from):
    # the watch judges every position against them.
    watch = None
    if problem is not None and problem.origin is not None:
        watch = ClearanceWatch(problem.world, problem.origin, args.clearance_margin, scope=problem.obstacle_scope)
    elif args.clearance_margin is not None:
        raise InputError("--clearance-margin needs a mission planned by pso-mission (its obstacles travel in its plan)")
    announce(connection)
    progress = _Progress()
    scale = args.time_scale
    state: dict[str, object] = {}

    async def run():
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        _stop_on_signals(loop, stop)
        try:
            async with await VehicleLink.connect(connection, options) as link:
                state["limits"] = await _flight_limits(link)

                def on_sample(sample, togo_m: float) -> bool | None:
                    logger = state["logger"]
                    row = logger.add(sample.time_s * scale, sample.lat_deg, sample.lon_deg, sample.alt_rel_m, sample.mission_current)
                    rate = "n/a" if math.isnan(row.rate_mbps) else f"{row.rate_mbps:.2f} Mbit/s"
                    progress.show(
                        sample.time_s,
                        f"item {sample.mission_current}/{max(sample.mission_total - 1, 0)}  to go {togo_m:7.1f} m  "
                        f"alt {sample.alt_rel_m:6.1f} m  rate {rate}",
                    )
                    return row.requirement_met if problem is not None else None

                def on_status(status) -> None:
                    _print_status_lines(status)
                    if status.home is not None:  # else the preflight refuses
                        state["home"] = status.home
                        state["logger"] = flightlog.FlightLogger(status.home, problem=problem, user=user)

                def on_upload(report) -> None:
                    print(f"uploaded and verified {len(report.items)} items on the {report.autopilot.value} vehicle", file=sys.stderr)

                def on_event(text: str) -> None:
                    progress.end()
                    print(f"pso-mission: {text}", file=sys.stderr)

                return await fly(
                    link, mission, flight_options, on_sample=on_sample, on_upload=on_upload, on_status=on_status,
                    on_event=on_event, watch=watch, stop=stop,
                )
        finally:
            _stop_on_signals(loop, None)

    outcome = None
    try:
        outcome = asyncio.run(run())
    finally:
        progress.end()
        logger = state.get("logger")
        if logger is not None and outcome is not None and outcome.link_lost and outcome.last_sample_s is not None:
            # After a restart the samples that came back are another boot's: the flight ends
            # at its last own sample (the summary's times included the restarted vehicle's).
            cut_s = outcome.last_sample_s * scale
            logger.rows = [row for row in logger.rows if row.time_s <= cut_s]
        if args.log and logger is not None:
            logger.write_csv(args.log, hold_s=_hold_window(outcome, scale),
                             extra_columns=user_log_columns(mission, logger), clock=outcome.clock)
    logger = state["logger"]  # set once the preflight passed: fly raises before that
    served = outcome.served_time_s * scale if outcome.served_time_s is not None else None
    summary = flightlog.summarize(logger.rows, home=state["home"], served_time_s=served)
    _print_summary(summary, outcome, scale, output.say, per_user=several)
    services = print_tour_service(mission, logger, output.say)  # several users: each one's service (issue #15)
    _print_predicted(mission, outcome, state.get("limits"), scale, args.arrival_radius, output.say)
    error = _flight_error(outcome)
    if error is None and services:
        error = unserved_user(services, args.min_share)
    if error is not None and outcome.link_lost and args.log and args.log != "-":
        error += f" (the log so far is in {args.log})"
    code = 130 if outcome.interrupted is not None else (0 if error is None else int(VehicleError.exit_code))
    window = _hold_window(outcome, scale)
    output.emit({
        "command": "fly", "ok": code == 0, "exit_code": code, "error": error, "file": str(args.file),
        "connect": connection.url, "result": outcome.reason, "reached": outcome.reached,
        "autopilot": None if outcome.upload is None else outcome.upload.autopilot.value,
        "time_flown_s": summary.time_flown_s, "distance_m": summary.distance_m, "energy_j": summary.energy_j,
        "mean_rate_mbps": summary.mean_rate_mbps, "min_rate_mbps": summary.min_rate_mbps,
        "share_of_flight": summary.fraction_requirement_met,
        "hold_s": None if window is None else window[1] - window[0],
        "share_of_hold": outcome.held_share, "min_share": outcome.min_share,
        "min_clearance_m": outcome.min_clearance_m, "time_to_serve_s": summary.time_to_serve_s,
        "samples": summary.samples, "samples_skipped": outcome.samples_skipped,
        "unjudged_legs": outcome.unjudged_legs, "longest_unjudged_m": outcome.longest_unjudged_m,
        "link_lost": outcome.link_lost, "breach": outcome.breach, "interrupted": outcome.interrupted,
        "log": args.log, "users": None if not services else [vars(s) for s in services],
    })
    args.json_emitted = True
    if outcome.interrupted is not None:
        return 130
    if error is not None:
        raise VehicleError(error)
    return 0


def _stop_on_signals(loop, stop: asyncio.Event | None) -> None:
    """Set ``stop`` on SIGINT and SIGTERM (None: remove those handlers again).

    Nothing happens where the loop cannot take signals (tests call main() from threads).
    """
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            if stop is None:
                loop.remove_signal_handler(sig)
            else:
                loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError, ValueError):
            pass


def _hold_window(outcome, scale: float) -> tuple[float, float] | None:
    """The measured hold (start, end) on the log's clock (vehicle seconds), None if there was none."""
    if outcome is None or outcome.serve_window_s is None:
        return None
    start_s, end_s = outcome.serve_window_s
    return (start_s * scale, end_s * scale) if end_s > start_s else None


def _flight_error(outcome) -> str | None:
    """The one line a failed flight ends with (None: it succeeded, or was interrupted)."""
    if outcome.success or outcome.interrupted is not None:
        return None
    if outcome.reached and not outcome.breach and not outcome.link_lost:
        if outcome.held_share is None:
            return ("reached the serving point, but the service cannot be measured: the mission records no "
                    "requirement (fly a mission planned by pso-mission, or pass --min-share 0)")
        return (f"reached the serving point, but the requirement held only {100 * outcome.held_share:.1f} % of the "
                f"hold (needed {100 * outcome.min_share:.0f} %)")
    return outcome.reason


async def _flight_limits(link):
    """The flight-time model's limits from the vehicle's parameters, printed (issue #17); None if unreadable."""
    from pso_mission.mavlink.flighttime import format_limits

    try:
        limits = await link.flight_limits()
    except Exception as exc:  # the comparison is a figure, never a reason to fail a flight
        print(f"pso-mission: warning: could not read the vehicle's navigation parameters ({exc})", file=sys.stderr)
        return None
    print(format_limits(limits), file=sys.stderr)
    return limits


def _mission_holds(mission: Mission, path_enu, origin: GeoPoint | None) -> dict[int, float]:
    """Path index -> seconds of each NAV_LOITER_TIME item of ``mission`` (a tour's users), for the prediction.

    Each hold is matched, in mission order, to the nearest later point of the planned
    ``path_enu`` (k, 3) horizontally. Empty without an origin to place the items.
    """
    import numpy as np

    from pso_mission.mavlink.mission import MavCmd
    from pso_mission.model.geodesy import geodetic_to_enu

    if origin is None:
        return {}
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    holds: dict[int, float] = {}
    after = 1
    for item in mission.items:
        if int(item.command) != int(MavCmd.NAV_LOITER_TIME) or not item.param1 > 0 or after >= len(path):
            continue
        xy = geodetic_to_enu(np.array([[item.lat_deg, item.lon_deg, origin.alt_m]]), origin)[0, :2]
        k = after + int(np.argmin(np.linalg.norm(path[after:, :2] - xy, axis=1)))
        holds[k] = holds.get(k, 0.0) + float(item.param1)
        after = k + 1
    return holds


def _print_predicted(mission: Mission, outcome, limits, scale: float, tolerance_m: float, say=print) -> None:
    """Predicted vs flown time to the serving point, both from the mission start (issue #17)."""
    from pso_mission.planning.contract import plan_from_metadata
    from pso_mission.mavlink.flighttime import predict_from_mission_start

    plan = plan_from_metadata(mission.metadata)
    if plan is None or limits is None:
        say("predicted:         n/a (no planned path in the mission file, or no vehicle parameters)")
        return
    predicted = predict_from_mission_start(
        plan.path_enu, limits, speed_m_s=plan.problem.speed_m_s, tolerance_m=tolerance_m,
        start_alt_m=outcome.mission_start_alt_m or 0.0,
        start_climb_m_s=(outcome.mission_start_climb_m_s or 0.0) / scale,  # wall m/s -> vehicle m/s
        holds_s=_mission_holds(mission, plan.path_enu, plan.problem.origin),
    ).time_to_serving_s
    if outcome.served_time_s is None or outcome.mission_start_s is None:
        say(f"to serving point:  predicted {predicted:.1f} s ({limits.autopilot.value} model), not reached")
        return
    flown = (outcome.served_time_s - outcome.mission_start_s) * scale
    error = 100.0 * (predicted - flown) / flown if flown > 0 else float("nan")
    drag = "" if limits.tracking is None else f", airframe drag {limits.tracking.drag_per_s:g} 1/s"
    say(f"to serving point:  predicted {predicted:.1f} s, flown {flown:.1f} s from the mission start "
        f"(error {error:+.1f} %; {limits.autopilot.value} model, {limits.source} parameters{drag})")


def _flight_problem(args: argparse.Namespace, mission: Mission):
    """The problem the flight is judged by: ``--scenario``'s, else the mission's plan contract (or None)."""
    from pso_mission.planning.contract import plan_from_metadata

    if args.scenario:
        from pso_mission.planning.scenario import load_scenario

        return load_scenario(args.scenario).problem
    plan = plan_from_metadata(mission.metadata)
    return None if plan is None else plan.problem


def _print_summary(summary, outcome, scale: float = 1.0, say=print, *, per_user: bool = False) -> None:
    """The flight's figures; ``per_user``: several users, whose link figures are printed per
    user instead (cli/multi.print_tour_service), not the first user's here."""
    def fmt(value: float | None, unit: str, digits: int = 1) -> str:
        return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f} {unit}"

    skipped = getattr(outcome, "samples_skipped", 0)
    samples = f"samples:           {summary.samples}" + (
        f" ({skipped} more passed over: the supervisor fell behind)" if skipped else "")
    say(f"result:            {outcome.reason}")
    say(f"time flown:        {fmt(summary.time_flown_s, 's')}")
    say(f"distance:          {fmt(summary.distance_m, 'm')}")
    say(f"energy (0.7 J/m):  {fmt(summary.energy_j, 'J')}")
    if per_user:
        _print_clearance(outcome, say)
        say(samples)
        return
    say(f"mean rate:         {fmt(summary.mean_rate_mbps, 'Mbit/s', 2)}")
    say(f"minimum rate:      {fmt(summary.min_rate_mbps, 'Mbit/s', 2)}")
    say(f"requirement held:  {100.0 * summary.fraction_requirement_met:.1f} % of the flight")
    if outcome.serve_window_s is not None and outcome.serve_window_s[1] <= outcome.serve_window_s[0]:
        say("service at hold:   not measured (no hold asked: --serve-s 0, or a tour of several users)")
    elif outcome.serve_window_s is not None:
        hold_s = (outcome.serve_window_s[1] - outcome.serve_window_s[0]) * scale
        share = "not measured" if outcome.held_share is None else f"{100.0 * outcome.held_share:.1f} %"
        say(f"service at hold:   {share} of {hold_s:.1f} s (needed {100.0 * outcome.min_share:.0f} %)")
    else:
        say("service at hold:   not measured (the serving point was not reached)")
    _print_clearance(outcome, say)
    say(f"time to serve:     {fmt(summary.time_to_serve_s, 's')}")
    say(samples)


def _print_clearance(outcome, say=print) -> None:
    if outcome.min_clearance_m is None:
        say("minimum clearance: n/a (no obstacles known)")
    elif math.isinf(outcome.min_clearance_m):
        say("minimum clearance: no obstacle within 100 m")
    else:
        say(f"minimum clearance: {outcome.min_clearance_m:.1f} m")
    if getattr(outcome, "unjudged_legs", 0):
        say(f"telemetry gaps:    {outcome.unjudged_legs} way(s) between samples, up to {outcome.longest_unjudged_m:.0f} m, "
            "too long to judge as straight: judged at their samples only")


def _run_link(args: argparse.Namespace, action):
    """Connect, run ``await action(link)``, close; the result."""
    from pso_mission.vehicle import VehicleLink

    connection = connection_from_args(args)
    options = _options(args)
    announce(connection)

    async def go():
        async with await VehicleLink.connect(connection, options) as link:
            return await action(link)

    return asyncio.run(go())


def run_status(args: argparse.Namespace) -> int:
    from pso_mission.vehicle.status import read_status

    output = Output(json_mode=args.json)
    status = _run_link(args, read_status)
    if args.json:
        output.emit({"command": "status", "ok": True, **status.to_dict()})
        return 0

    def where(point) -> str:
        return "not reported" if point is None else f"{point.lat_deg:.7f},{point.lon_deg:.7f} ({point.alt_m:.1f} m AMSL)"

    def yes_no(value) -> str:
        return "unknown" if value is None else ("yes" if value else "no")

    print(f"connection:        {status.autopilot} vehicle at {status.url}")
    print(f"mode:              {status.flight_mode or 'unknown'}")
    print(f"armed:             {yes_no(status.armed)}")
    print(f"landed state:      {status.landed_state or 'unknown'}")
    fix = "unknown" if status.gps_fix is None else f"{status.gps_fix}, {status.satellites} satellites"
    print(f"fix:               {fix}")
    alt = "" if status.alt_rel_m is None else f", {status.alt_rel_m:.1f} m above home"
    print(f"position:          {where(status.position)}{alt}")
    print(f"home:              {where(status.home)}")
    if status.mission_total is None:
        print("mission:           not reported")
    elif status.mission_total == 0:
        # MAVSDK counts the items it transferred itself: a fresh process sees 0 even while the
        # vehicle flies a mission, so 0 is no proof of an empty mission.
        print(f"mission:           item {status.mission_current}, count not reported (pso-mission download FILE reads it)")
    else:
        print(f"mission:           item {status.mission_current} of {status.mission_total}")
    _print_status_lines(status, sys.stdout, prefix="")
    return 0


def run_download(args: argparse.Namespace) -> int:
    from pso_mission.mavlink.files import write_mission
    from pso_mission.vehicle.download import download_mission

    if args.file != "-" and not args.file.endswith((".plan", ".waypoints")):
        raise InputError(f"download FILE {args.file!r} must end in .plan or .waypoints (or be '-')")

    async def action(link):
        return await download_mission(link, fence=args.fence)

    mission = _run_link(args, action)
    if args.file == "-":
        import tempfile
        from pathlib import Path

        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "mission.plan"
            write_mission(path, mission)
            sys.stdout.write(path.read_text(encoding="utf-8"))
        return 0
    write_mission(args.file, mission)
    fence = f" and {len(mission.fence)} fence zones" if args.fence else ""
    print(f"downloaded {len(mission.items)} mission items{fence} from the {mission.autopilot.value} vehicle; written to {args.file}")
    return 0


def run_command(args: argparse.Namespace) -> int:
    from pso_mission.vehicle.commands import send_command

    name = args.vehicle_command

    async def action(link):
        return await send_command(link, name)

    mode = _run_link(args, action)
    print(f"{name}: the vehicle reports mode {mode}")
    return 0


def run_sim(args: argparse.Namespace) -> int:
    from pso_mission.sim import DEFAULT_HOME, SimConfig, run_sim as run
    from pso_mission.vehicle import quiet_mavsdk

    quiet_mavsdk("ERROR")
    home = parse_lat_lon(args.home, "--home", with_alt=True) if args.home else DEFAULT_HOME
    terrain = None
    if args.terrain:
        import numpy as np

        from pso_mission.model.terrain import load_dem

        terrain = load_dem(args.terrain if len(args.terrain) > 1 else args.terrain[0])
        ground = float(terrain.ground_amsl_m(np.zeros((1, 2)), home, "home")[0])
        if args.home and args.home.count(",") < 2:
            home = GeoPoint(home.lat_deg, home.lon_deg, round(ground, 2))
        elif abs(ground - home.alt_m) > 1.0:
            raise InputError(
                f"the DEM's ground at home is {ground:.1f} m AMSL, not home's {home.alt_m:g} m: give --home "
                f"LAT,LON (its altitude is then the DEM's) or LAT,LON,{ground:.1f}"
            )
    connection = connection_from_args(args)
    if connection.kind not in ("udpin", "udpout"):
        raise InputError(f"the simulator speaks UDP only: give --connect udpout://HOST:PORT or udpin://HOST:PORT, not {args.connect}")
    config = SimConfig(
        connect_url=connection.url, home=home, autopilot=Autopilot(args.autopilot), speedup=args.speedup,
        cruise_speed_m_s=args.speed, climb_speed_m_s=args.climb, reject_seq=args.reject_seq,
        system_id=args.system_id, terrain=terrain,
    )

    # A fleet (--count N): vehicle k talks on port + k with system id --system-id + k.
    configs = [config] if args.count == 1 else [
        replace(config, connect_url=f"{connection.kind}://{connection.host}:{connection.port + k}",
                system_id=args.system_id + k)
        for k in range(args.count)
    ]
    if args.system_id + args.count - 1 > 255:
        raise InputError(f"--count {args.count} from --system-id {args.system_id} runs past system id 255")
    if configs[-1] is not config and connection.port + args.count - 1 > 65535:
        raise InputError(f"--count {args.count} from port {connection.port} runs past port 65535: give a lower port")

    def ready(sim) -> None:
        cfg = sim.config
        print(
            f"simulated {cfg.autopilot.value} multicopter at {home.lat_deg:.7f},{home.lon_deg:.7f} "
            f"({home.alt_m:g} m AMSL{'' if terrain is None else ', terrain ' + terrain.source}), "
            f"system id {cfg.system_id}, MAVLink via {cfg.connect_url}, "
            f"speedup {cfg.speedup:g}; Ctrl-C stops it",
            flush=True,
        )

    async def go() -> None:
        stop = asyncio.Event()
        _stop_on_signals(asyncio.get_running_loop(), stop)
        await asyncio.gather(*(run(cfg, duration_s=args.duration, on_ready=ready, stop=stop) for cfg in configs))

    try:
        asyncio.run(go())
    except KeyboardInterrupt:
        pass
    return 0
