"""``upload``, ``fly`` and ``sim``: the vehicle commands."""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
from dataclasses import replace

from pso_mission.errors import InputError
from pso_mission.geodesy import parse_lat_lon
from pso_mission.mission import Autopilot, GeoPoint, Mission

from .common import Output, add_connection_arguments, announce, add_json_argument, connection_from_args, link_options, positive_float, positive_int

#: MAVSDK's log levels, least to most severe (``--mavsdk-log``).
MAVSDK_LOG_LEVELS = ("DEBUG", "INFO", "WARN", "ERROR")

__all__ = ["register", "read_mission_file"]


def read_mission_file(path: str) -> Mission:
    """Read a ``.plan`` or ``.waypoints`` file (tests may replace this hook)."""
    from pso_mission.files import read_mission

    return read_mission(path)


def _link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="mission file (.plan or .waypoints)")
    add_connection_arguments(p)
    p.add_argument("--fence", action="store_true", help="upload and verify the mission's geofence too")
    p.add_argument("--timeout", type=positive_float, default=60.0, metavar="S",
                   help="time-out of one upload or download, seconds (default 60)")
    p.add_argument("--retries", type=int, default=3, metavar="N", help="attempts per transfer (default 3)")
    p.add_argument("--mavsdk-log", default="ERROR", choices=MAVSDK_LOG_LEVELS, type=str.upper, metavar="LEVEL",
                   help="show MAVSDK's own log from this level up: DEBUG (everything), INFO, WARN, "
                        "ERROR (failures only; default)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "upload", help="upload a mission to a vehicle, read it back and verify it",
        description=(
            "Upload a .plan or .waypoints mission (and, with --fence, its geofence) to the vehicle, read it back "
            "and compare every field the autopilot stores. Succeeds only when the read-back matches.\n\n"
            "example:\n  pso-mission sim &\n  pso-mission upload missions/city/city-px4.plan --fence\n"
            "  pso-mission upload mission.waypoints --connect tcp:127.0.0.1:5760 --json"
        ),
    )
    _link_arguments(p)
    add_json_argument(p, "the verified upload")
    p.set_defaults(func=run_upload)

    p = sub.add_parser(
        "fly", help="upload, arm, take off and fly a mission to its serving point, logging the link",
        description=(
            "Upload and verify the mission, arm, take off, start it and follow it to the serving point, "
            "showing item i/n, distance to go and the link rate; log every telemetry sample with its P_LoS "
            "and rate, and print a summary (time, distance, energy, rates, time served).\n\n"
            "example:\n  pso-mission sim --speedup 10 &\n"
            "  pso-mission fly mission.plan --log flight.csv --time-scale 10"
        ),
    )
    _link_arguments(p)
    p.add_argument("--log", metavar="FILE.csv", help="write every telemetry sample with its link quality here ('-': stdout)")
    p.add_argument("--user", metavar="LAT,LON", help="ground user position (default: the mission file's metadata)")
    p.add_argument(
        "--time-scale", type=positive_float, default=1.0, metavar="K",
        help="vehicle seconds per wall second, for simulators run faster than real time (default 1)",
    )
    p.add_argument("--flight-timeout", type=positive_float, default=900.0, metavar="S", help="give up after this long (wall clock, default 900)")
    p.add_argument("--stall-timeout", type=positive_float, default=60.0, metavar="S",
                   help="fail if the vehicle makes no progress for this long (wall clock, default 60)")
    p.add_argument("--arrival-radius", type=positive_float, default=2.0, metavar="M",
                   help="the serving point counts as reached within this 3D distance, metres (default 2)")
    p.add_argument(
        "--scenario", metavar="NAME|FILE",
        help="scenario whose user, requirement and obstacles judge the logged samples (default: the mission's plan)",
    )
    p.set_defaults(func=run_fly)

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
    p.set_defaults(func=run_sim)


def _options(args: argparse.Namespace):
    from pso_mission.vehicle import quiet_mavsdk

    quiet_mavsdk(args.mavsdk_log)
    return link_options(args, transfer_timeout_s=args.timeout, retries=args.retries)


def run_upload(args: argparse.Namespace) -> int:
    from pso_mission.vehicle import upload_mission

    output = Output(json_mode=args.json)
    connection = connection_from_args(args)
    options = _options(args)
    mission = read_mission_file(args.file)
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
        "duration_s": round(report.duration_s, 3),
    })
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


def run_fly(args: argparse.Namespace) -> int:
    from pso_mission import flightlog
    from pso_mission.vehicle import VehicleLink, fly

    from pso_mission.atomic import check_writable

    output = Output(stdout_files=[("--log", args.log)])
    if args.log:
        check_writable(args.log)
    connection = connection_from_args(args)
    options = _options(args)
    mission = read_mission_file(args.file)
    problem = _flight_problem(args, mission)
    user = parse_lat_lon(args.user, "--user") if args.user else None
    if problem is None and user is None:
        raise InputError("no user position: give --user LAT,LON or use a mission file planned by pso-mission")
    if problem is not None and user is not None:
        problem = flightlog.problem_for_user(problem, user)
    elif user is not None:
        user = GeoPoint(user.lat_deg, user.lon_deg, mission.home.alt_m)
    announce(connection)
    progress = _Progress()
    scale = args.time_scale
    state: dict[str, object] = {}

    async def run():
        async with await VehicleLink.connect(connection, options) as link:
            home = await link.home()
            offset_m = _horizontal_m(home, mission.home)
            if offset_m > 20.0:
                print(
                    f"pso-mission: warning: the vehicle's home is {offset_m:.0f} m from the mission's planned home; "
                    "altitudes are relative to the vehicle's home",
                    file=sys.stderr,
                )
            logger = flightlog.FlightLogger(home, problem=problem, user=user)
            state["logger"], state["home"] = logger, home
            state["limits"] = await _flight_limits(link)

            def on_sample(sample, togo_m: float) -> None:
                row = logger.add(sample.time_s * scale, sample.lat_deg, sample.lon_deg, sample.alt_rel_m, sample.mission_current)
                rate = "n/a" if math.isnan(row.rate_mbps) else f"{row.rate_mbps:.2f} Mbit/s"
                progress.show(
                    sample.time_s,
                    f"item {sample.mission_current}/{max(sample.mission_total - 1, 0)}  to go {togo_m:7.1f} m  "
                    f"alt {sample.alt_rel_m:6.1f} m  rate {rate}",
                )

            def on_upload(report) -> None:
                print(f"uploaded and verified {len(report.items)} items on the {report.autopilot.value} vehicle", file=sys.stderr)

            return await fly(
                link, mission, fence=args.fence, on_sample=on_sample, on_upload=on_upload,
                timeout_s=args.flight_timeout, tolerance_m=args.arrival_radius, stall_s=args.stall_timeout,
            )

    try:
        outcome = asyncio.run(run())
    finally:
        progress.end()
        logger = state.get("logger")
        if args.log and logger is not None:
            logger.write_csv(args.log)
    logger = state["logger"]
    served = outcome.served_time_s * scale if outcome.served_time_s is not None else None
    summary = flightlog.summarize(logger.rows, home=state["home"], served_time_s=served)
    _print_summary(summary, outcome, output.say)
    _print_predicted(mission, outcome, state.get("limits"), scale, args.arrival_radius, output.say)
    if not outcome.reached:
        from pso_mission.errors import VehicleError

        raise VehicleError(outcome.reason)
    return 0


async def _flight_limits(link):
    """The flight-time model's limits from the vehicle's parameters, printed (issue #17); None if unreadable."""
    from pso_mission.flighttime import format_limits

    try:
        limits = await link.flight_limits()
    except Exception as exc:  # the comparison is a figure, never a reason to fail a flight
        print(f"pso-mission: warning: could not read the vehicle's navigation parameters ({exc})", file=sys.stderr)
        return None
    print(format_limits(limits), file=sys.stderr)
    return limits


def _print_predicted(mission: Mission, outcome, limits, scale: float, tolerance_m: float, say=print) -> None:
    """Predicted vs flown time to the serving point, both from the mission start (issue #17)."""
    from pso_mission.contract import plan_from_metadata
    from pso_mission.flighttime import predict_from_mission_start

    plan = plan_from_metadata(mission.metadata)
    if plan is None or limits is None:
        say("predicted:         n/a (no planned path in the mission file, or no vehicle parameters)")
        return
    predicted = predict_from_mission_start(
        plan.path_enu, limits, speed_m_s=plan.problem.speed_m_s, tolerance_m=tolerance_m,
        start_alt_m=outcome.mission_start_alt_m or 0.0,
        start_climb_m_s=(outcome.mission_start_climb_m_s or 0.0) / scale,  # wall m/s -> vehicle m/s
    ).time_to_serving_s
    if outcome.served_time_s is None or outcome.mission_start_s is None:
        say(f"to serving point:  predicted {predicted:.1f} s ({limits.autopilot.value} model), not reached")
        return
    flown = (outcome.served_time_s - outcome.mission_start_s) * scale
    error = 100.0 * (predicted - flown) / flown if flown > 0 else float("nan")
    say(f"to serving point:  predicted {predicted:.1f} s, flown {flown:.1f} s from the mission start "
        f"(error {error:+.1f} %; {limits.autopilot.value} model, {limits.source} parameters)")


def _horizontal_m(a: GeoPoint, b: GeoPoint) -> float:
    import pymap3d

    e, n, _ = pymap3d.geodetic2enu(a.lat_deg, a.lon_deg, b.alt_m, b.lat_deg, b.lon_deg, b.alt_m)
    return math.hypot(float(e), float(n))


def _flight_problem(args: argparse.Namespace, mission: Mission):
    """The problem the flight is judged by: ``--scenario``'s, else the mission's plan contract (or None)."""
    from pso_mission.contract import plan_from_metadata

    if args.scenario:
        from pso_mission.scenario import load_scenario

        return load_scenario(args.scenario).problem
    plan = plan_from_metadata(mission.metadata)
    return None if plan is None else plan.problem


def _print_summary(summary, outcome, say=print) -> None:
    def fmt(value: float | None, unit: str, digits: int = 1) -> str:
        return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f} {unit}"

    say(f"result:            {outcome.reason}")
    say(f"time flown:        {fmt(summary.time_flown_s, 's')}")
    say(f"distance:          {fmt(summary.distance_m, 'm')}")
    say(f"energy (0.7 J/m):  {fmt(summary.energy_j, 'J')}")
    say(f"mean rate:         {fmt(summary.mean_rate_mbps, 'Mbit/s', 2)}")
    say(f"minimum rate:      {fmt(summary.min_rate_mbps, 'Mbit/s', 2)}")
    say(f"requirement held:  {100.0 * summary.fraction_requirement_met:.1f} % of the time")
    say(f"time to serve:     {fmt(summary.time_to_serve_s, 's')}")
    say(f"samples:           {summary.samples}")


def run_sim(args: argparse.Namespace) -> int:
    from pso_mission.sim import DEFAULT_HOME, SimConfig, run_sim as run
    from pso_mission.vehicle import quiet_mavsdk

    quiet_mavsdk("ERROR")
    home = parse_lat_lon(args.home, "--home", with_alt=True) if args.home else DEFAULT_HOME
    connection = connection_from_args(args)
    if connection.kind not in ("udpin", "udpout"):
        raise InputError(f"the simulator speaks UDP only: give --connect udpout://HOST:PORT or udpin://HOST:PORT, not {args.connect}")
    config = SimConfig(
        connect_url=connection.url, home=home, autopilot=Autopilot(args.autopilot), speedup=args.speedup,
        cruise_speed_m_s=args.speed, climb_speed_m_s=args.climb, reject_seq=args.reject_seq,
        system_id=args.system_id,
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
            f"({home.alt_m:g} m AMSL), system id {cfg.system_id}, MAVLink via {cfg.connect_url}, "
            f"speedup {cfg.speedup:g}; Ctrl-C stops it",
            flush=True,
        )

    async def go() -> None:
        import signal

        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, stop.set)
            except (NotImplementedError, RuntimeError, ValueError):
                pass  # not the main thread (tests), or no signals here
        await asyncio.gather(*(run(cfg, duration_s=args.duration, on_ready=ready, stop=stop) for cfg in configs))

    try:
        asyncio.run(go())
    except KeyboardInterrupt:
        pass
    return 0
