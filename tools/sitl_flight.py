"""Fly pso-mission against a real SITL and print the flight figures of issue #11.

For one autopilot (ArduCopter SITL or PX4 SITL with SIH) this starts the simulator and runs,
each as its own ``python -m pso_mission`` process, printing every command and its exit code:

1. preflight refusals: a mission planned for a home 111 m away; a second ``fly`` while the
   vehicle still holds at the serving point;
2. a city mission planned from the vehicle's home (``missions/city/city.geojson``), flown
   with ``fly --log``: the summary's service share at the hold and minimum clearance, and
   an independent check of the logged track against the buildings (shapely footprints);
3. ``--rounds`` rounds of upload, fly, status, download, hold and a return home (the last
   round lands at the serving point instead) on the same vehicle, counting the exit codes;
   then a ``fly`` from where it landed, which preflight must refuse (it stands away from the
   planned home), and the home the vehicle reports there.

With ``--tour`` it flies issue #15's case instead: three users in the city, planned in turn
from the vehicle's home (``plan --serve sequential --hold-s 10 --then rtl``), flown with
``fly --log`` and followed until it has landed at home; each user's service as the log shows
it (``fly``'s per-user table, and :func:`pso_mission.multi.flightservice.flown_service` of the
report), and the logged track's clearance from the buildings judged by shapely alone.

Run it in a loopback-only network namespace (PX4 and ArduPilot bind ports on every interface)::

    flock SITL.lock unshare -n sh -c 'ip link set lo up; python tools/sitl_flight.py ...'

Examples (run real SITL only under the team's SITL lock)::

    python tools/sitl_flight.py px4 --px4-dir PX4/build/px4_sitl_default
    python tools/sitl_flight.py ardupilot --ardupilot-bin ARDUPILOT/build/sitl/bin/arducopter
    python tools/sitl_flight.py px4 --px4-dir PX4/build/px4_sitl_default --tour --speedup 10
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # the SITL launcher the opt-in tests use

from pso_mission.model.geodesy import GeoPoint  # noqa: E402
from sitl_support import start_ardupilot, start_px4, stop  # noqa: E402

CITY = ROOT / "missions" / "city" / "city.geojson"
USER = "47.4008448,8.5499654"
HOME = GeoPoint(47.397742, 8.545594, 488.0)
#: Issue #15's tour: three users among the city's buildings, too far apart for one hover point.
TOUR_USERS = ("47.4008448,8.5499654", "47.3995,8.5480", "47.4022,8.5525")
TOUR_HOLD_S = 10.0


def run(argv, *, quiet: bool = False, timeout_s: float = 900.0) -> tuple[int, str, str]:
    """``python -m pso_mission ARGV`` from the project root; (exit code, stdout, stderr)."""
    cmd = [sys.executable, "-m", "pso_mission", *map(str, argv)]
    if not quiet:
        print("$ pso-mission " + " ".join(map(str, argv)), flush=True)
    try:
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return -1, "", "timed out"
    if not quiet:
        last = [line for line in proc.stderr.strip().splitlines() if line.startswith("pso-mission:")][-1:]
        print(f"  {time.strftime('%H:%M:%S')} exit {proc.returncode} {last[0] if last else ''}", flush=True)
        if proc.returncode not in (0, 4) or (proc.returncode and not last):
            # Not one line of ours: show what ended it (a traceback, MAVSDK's abort).
            for line in proc.stderr.strip().splitlines()[-12:]:
                print(f"    | {line}", flush=True)
    return proc.returncode, proc.stdout, proc.stderr


def status(url: str) -> dict:
    code, out, _ = run(["status", "--connect", url, "--json", "--connect-timeout", "30"], quiet=True)
    return json.loads(out) if code == 0 and out.strip() else {}


def wait_for(url: str, predicate, timeout_s: float, what: str) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        s = status(url)
        if s and predicate(s):
            return s
        time.sleep(1.0)
    raise SystemExit(f"the vehicle did not become {what} within {timeout_s:g} s: {status(url)}")


def logged_clearance_m(log: Path, mission_file: Path) -> float:
    """Smallest clearance of the logged track from the mission's obstacles, judged by shapely alone.

    Clearance = max(horizontal distance to the footprint, height above the top), per the plan's band.
    """
    import numpy as np
    import pymap3d
    import shapely
    from shapely.geometry import Point, Polygon

    from pso_mission.mavlink.files import read_mission

    from pso_mission.planning.contract import plan_from_metadata
    from pso_mission.model.world import Cylinder

    mission = read_mission(mission_file)
    problem = plan_from_metadata(mission.metadata).problem
    o = problem.origin
    origin = {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m}
    shapes, heights = [], []
    for ob in problem.world.obstacles:
        if isinstance(ob, Cylinder):
            shapes.append(Point(ob.center_m).buffer(ob.radius_m, quad_segs=64))
        else:
            shapes.append(Polygon(ob.vertices_m))
        heights.append(float(ob.height_m))
    with open(log, newline="") as fh:
        rows = [r for r in csv.DictReader(line for line in fh if not line.startswith("#"))]
    best = float("inf")
    for r in rows:
        alt_rel = float(r["alt_rel_m"])
        if alt_rel < 1.0:
            continue  # on the ground at home
        e, n, _ = pymap3d.geodetic2enu(float(r["lat_deg"]), float(r["lon_deg"]), origin["alt_m"],
                                       origin["lat_deg"], origin["lon_deg"], origin["alt_m"])
        z = mission.home.alt_m + alt_rel - origin["alt_m"]
        side = shapely.distance(np.array(shapes, dtype=object), Point(float(e), float(n))).astype(float)
        best = min(best, float(np.min(np.maximum(side, z - np.array(heights)))))
    return best


def service_rows(out: str) -> list[str]:
    """``fly``'s per-user table (its lines after ``per user (from the log):``), stripped."""
    lines = out.splitlines()
    at = next((i for i, line in enumerate(lines) if line.startswith("per user (from the log)")), None)
    if at is None:
        return []
    rows = []
    for line in lines[at + 1:]:
        if not line.startswith("  "):
            break
        rows.append(line.strip())
    return rows


def fly_tour(url: str, autopilot: str, work: Path, link: list, scale: list, cmd: list) -> dict[str, object]:
    """Issue #15 on a real autopilot: plan the three-user tour from the vehicle's home, fly it,
    wait until it has landed at home; the figures (exit codes, each user's service, clearance)."""
    from pso_mission.multi.flightservice import flown_service
    from pso_mission.vehicle.flightlog import read_csv

    ext = "waypoints" if autopilot == "ardupilot" else "plan"
    fence = ["--fence"] if autopilot == "ardupilot" else []
    mission, report, log = work / f"tour.{ext}", work / "tour.json", work / "tour.csv"
    users = [a for u in TOUR_USERS for a in ("--user", u)]
    figures: dict[str, object] = {}
    code, out, err = run(["plan", "--connect", url, *users, "--obstacles", CITY, "--serve", "sequential",
                          "--hold-s", f"{TOUR_HOLD_S:g}", "--then", "rtl", "--autopilot", autopilot, *fence,
                          "--out", mission, "--report", report])
    print(err, flush=True)
    if code != 0:
        raise SystemExit(f"tour plan failed (exit {code})")
    data = json.loads(report.read_text())
    figures["tour_order"] = [s["name"] for s in data["uavs"][0]["services"]]
    code, out, err = run(["fly", mission, *link, *fence, *scale, "--log", log, "--flight-timeout", "900"])
    print(out, flush=True)
    figures["tour_exit"] = code
    figures["tour_error"] = err.strip().splitlines()[-1] if code and err.strip() else ""
    figures["tour_result"] = summary_line(out, "result")
    figures["tour_service_table"] = service_rows(out)
    figures["tour_min_clearance_fly"] = summary_line(out, "minimum clearance")
    if log.exists():
        served = flown_service(read_csv(log).columns, data)
        figures["tour_service"] = {s.name: {"served": s.served, "share": round(s.share, 3), "held_s": round(s.held_s, 1),
                                            "min_plos": round(s.min_plos, 3), "min_rate_mbps": round(s.min_rate_mbps, 2)}
                                   for s in served}
        figures["tour_all_served"] = all(s.served for s in served) and len(served) == len(TOUR_USERS)
        figures["tour_min_clearance_log_shapely_m"] = round(logged_clearance_m(log, mission), 2)
    landed = wait_for(url, lambda s: s.get("armed") is False and s.get("on_ground"), 600.0, "landed after the tour")
    home, at = landed.get("home") or {}, landed.get("position") or {}
    if home and at:
        import math

        dn = (at["lat_deg"] - home["lat_deg"]) * 111_195.0
        de = (at["lon_deg"] - home["lon_deg"]) * 111_195.0 * math.cos(math.radians(home["lat_deg"]))
        figures["tour_landed_from_home_m"] = round(math.hypot(dn, de), 1)
    return figures


def summary_line(out: str, key: str) -> str:
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith(key)), "n/a")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("autopilot", choices=["px4", "ardupilot"])
    parser.add_argument("--px4-dir", type=Path, help="PX4 build folder (build/px4_sitl_default)")
    parser.add_argument("--ardupilot-bin", type=Path, help="arducopter SITL binary")
    parser.add_argument("--speedup", type=float, default=5.0)
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--tour", action="store_true",
                        help="fly issue #15's three-user tour (plan --serve sequential) instead of the issue #11 cases")
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix=f"sitl-{args.autopilot}-"))
    console = None
    if args.autopilot == "px4":
        proc, console, url = start_px4(args.px4_dir, args.speedup, work)
    else:
        proc, url = start_ardupilot(args.ardupilot_bin, HOME, args.speedup, work)
    figures: dict[str, object] = {"autopilot": args.autopilot, "speedup": args.speedup}
    scale = ["--time-scale", str(args.speedup)]
    link = ["--connect", url, "--connect-timeout", "60", "--retries", "15", "--timeout", "30"]
    cmd = ["--connect", url, "--connect-timeout", "60"]  # status, hold, rtl, land take no transfer options
    try:
        ready = wait_for(url, lambda s: s.get("home") and s.get("position") and s.get("has_fix") is not False, 180.0, "ready (home, position, fix)")
        home = ready["home"]
        print(f"vehicle ready: home {home['lat_deg']:.7f},{home['lon_deg']:.7f} ({home['alt_m']:.1f} m)", flush=True)
        if args.tour:
            figures.update(fly_tour(url, args.autopilot, work, link, scale, cmd))
            return 0 if figures["tour_exit"] == 0 and figures.get("tour_all_served") else 1
        ext = "waypoints" if args.autopilot == "ardupilot" else "plan"
        fence = ["--fence"] if args.autopilot == "ardupilot" else []

        # 1a. preflight: a mission planned 111 m away from the vehicle's home
        far = work / f"far.{ext}"
        code, _, err = run(["plan", "--home", f"{home['lat_deg'] + 1e-3},{home['lon_deg']},{home['alt_m']}",
                            "--user", f"{home['lat_deg'] + 1.5e-3},{home['lon_deg']}", "--autopilot", args.autopilot,
                            "--out", far])
        code, _, err = run(["fly", far, *link, *scale, "--flight-timeout", "300"])
        figures["refused_far_home"] = (code, err.strip().splitlines()[-1] if err.strip() else "")

        # 2. the city mission from the vehicle's home
        city = work / f"city.{ext}"
        log = work / "city.csv"
        code, _, err = run(["plan", "--connect", url, "--user", USER, "--obstacles", CITY, "--autopilot", args.autopilot,
                            *fence, "--out", city])
        if code != 0:
            raise SystemExit(f"plan failed: {err}")
        code, out, err = run(["fly", city, *link, *fence, *scale, "--log", log, "--flight-timeout", "600"])
        print(out, flush=True)
        figures["city_exit"] = code
        figures["city_result"] = summary_line(out, "result")
        figures["city_service"] = summary_line(out, "service at hold")
        figures["city_min_clearance_fly"] = summary_line(out, "minimum clearance")
        figures["city_min_clearance_log_shapely_m"] = round(logged_clearance_m(log, city), 2) if log.exists() else None

        # 1b. preflight: a second fly while the vehicle holds at the serving point
        code, _, err = run(["fly", city, *link, *scale, "--flight-timeout", "300"])
        figures["refused_in_air"] = (code, err.strip().splitlines()[-1] if err.strip() else "")
        code, _, _ = run(["rtl", *cmd])
        wait_for(url, lambda s: s.get("armed") is False and s.get("on_ground"), 600.0, "landed")

        # 3. rounds on the same vehicle
        line = work / f"line.{ext}"
        code, _, err = run(["plan", "--connect", url, "--user", f"{home['lat_deg'] + 6e-4},{home['lon_deg']}",
                            "--autopilot", args.autopilot, "--altitude", "20", "--out", line])
        codes: list[tuple[int, str, int]] = []
        shares: list[str] = []
        started = time.monotonic()
        for k in range(args.rounds):
            # Each round returns home (RTL), where the next one's fly starts, as tests/test_vehicle_repeat.py
            # does; the last one lands at the serving point, from where fly must refuse (preflight).
            steps = [["upload", line, *link], ["fly", line, *link, *scale, "--serve-s", "3", "--flight-timeout", "300"],
                     ["status", *cmd], ["download", work / f"back{k}.{ext}", *link], ["hold", *cmd],
                     ["land" if k == args.rounds - 1 else "rtl", *cmd]]
            for step in steps:
                code, out, _ = run(step)
                codes.append((k, step[0], code))
                if step[0] == "fly":
                    shares.append(summary_line(out, "service at hold"))
            wait_for(url, lambda s: s.get("armed") is False and s.get("on_ground"), 600.0, "landed")
        figures["rounds"] = args.rounds
        figures["round_commands"] = len(codes)
        figures["round_nonzero"] = [c for c in codes if c[2] != 0]
        figures["round_fly_exit0"] = sum(1 for _, name, code in codes if name == "fly" and code == 0)
        figures["round_upload_exit0"] = sum(1 for _, name, code in codes if name == "upload" and code == 0)
        figures["round_service_at_hold"] = shares
        figures["rounds_wall_s"] = round(time.monotonic() - started, 1)
        if args.rounds:
            # 1c. preflight: landed away from the planned home (its home moved there on PX4, not on ArduPilot)
            code, _, err = run(["fly", line, *link, *scale, "--serve-s", "3", "--flight-timeout", "300"])
            figures["refused_landed_elsewhere"] = (code, err.strip().splitlines()[-1] if err.strip() else "")
            after = status(url)
            figures["home_after_landing_elsewhere"] = after.get("home")
            figures["position_after_landing_elsewhere"] = after.get("position")
    finally:
        stop(proc)
        if console is not None:
            console.close()
        print("\nFIGURES " + json.dumps(figures, default=str, indent=1), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
