"""Predicted vs flown flight time to the serving point (issue #17).

Flies a set of planned missions -- flat (one level leg), climbing (the climb ramp to
80 m), corners (a spline through a zig-zag: many waypoints), and the shipped city
mission -- on the built-in vehicle imitating ArduCopter and PX4, and on real ArduCopter
and PX4 SITL where a binary is given. For each flight it prints the mission, the
vehicle, the prediction of :mod:`pso_mission.mavlink.flighttime` with the vehicle's own
parameters (read over MAVLink), the time flown, and the error; and, as the named peer,
the paper's time ``distance / speed``.

Times run from the moment the vehicle enters mission mode (after the take-off to a
couple of metres that ``fly`` commands first) until it is on the serving item within
2 m of the serving point -- what ``pso-mission fly`` calls reached; the prediction starts
there too, at rest at that height. Real SITL
times are the vehicle's own clock (``GLOBAL_POSITION_INT.time_boot_ms``), so a busy
machine slowing a lock-stepped simulator changes nothing; the built-in vehicle's are
wall seconds times its speed-up.

    python tools/bench_flight_time.py                       # built-in vehicle only
    python tools/bench_flight_time.py \\
        --ardupilot-bin PATH/arducopter --px4-dir PATH/build/px4_sitl_default

Real SITL runs must hold the SITL lock (PX4 binds fixed ports).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # the SITL launcher the opt-in tests use

from pso_mission.mavlink import flighttime as ft  # noqa: E402
from pso_mission.planning.contract import plan_from_metadata  # noqa: E402
from pso_mission.mavlink.files import read_mission  # noqa: E402
from pso_mission.mavlink.mission import Autopilot  # noqa: E402
from pso_mission.model.geodesy import GeoPoint  # noqa: E402
from pso_mission.mavlink.missionbuild import MissionOptions, build_mission  # noqa: E402
from pso_mission.planning.trajectory import TrajectoryOptions, build_trajectory  # noqa: E402
from pso_mission.vehicle import LinkOptions, VehicleLink, fly, quiet_mavsdk  # noqa: E402
from pso_mission.vehicle.flight import FlightOptions  # noqa: E402
from pso_mission.vehicle.items import adapt_items, serving_index  # noqa: E402
from pso_mission.model.world import World  # noqa: E402
from sitl_support import start_ardupilot, start_px4, stop  # noqa: E402
from vehicle_support import free_udp_port  # noqa: E402

HOME = GeoPoint(47.397742, 8.545594, 488.0)
SPEED_M_S = 10.0
TOLERANCE_M = 2.0

#: Planner polylines (local metres) the missions are planned from, as ``plan`` would.
SHAPES = {
    "flat": np.array([[0.0, 0.0, 30.0], [400.0, 0.0, 30.0]]),
    "climbing": np.array([[0.0, 0.0, 0.0], [450.0, 120.0, 80.0]]),
    "corners": np.array([[0.0, 0.0, 0.0], [90.0, 0.0, 40.0], [90.0, 90.0, 40.0], [180.0, 90.0, 40.0],
                         [180.0, 180.0, 40.0], [270.0, 180.0, 40.0]]),
}


def _ardupilot_items(mission):
    """Work around two echoes of the built-in vehicle that differ from ArduCopter's storage
    (the read-back check models ArduCopter, the built-in vehicle does not yet): a waypoint's
    param2 (ArduCopter ignores it, using WPNAV_RADIUS, and reads it back 0) is sent as 0,
    and altitudes go to quarter metres, which survive ArduCopter's truncation to
    centimetres exactly. The flight is the same within 12.5 cm."""
    from dataclasses import replace

    from pso_mission.mavlink.mission import MavCmd

    items = tuple(
        replace(i, param2=0.0 if i.command == MavCmd.NAV_WAYPOINT else i.param2, z=round(i.z * 4.0) / 4.0)
        for i in mission.items
    )
    return replace(mission, items=items)


def planned(name: str, autopilot: Autopilot, home: GeoPoint):
    """(mission, flown path (k, 3) in metres from home, speed) for one bench mission."""
    mission, path, speed = _planned(name, autopilot, home)
    if autopilot is Autopilot.ARDUPILOT:
        mission = _ardupilot_items(mission)
    return mission, path, speed


def _planned(name: str, autopilot: Autopilot, home: GeoPoint):
    if name == "city":
        file = ROOT / "missions" / "city" / ("city-ardupilot.waypoints" if autopilot is Autopilot.ARDUPILOT else "city-px4.plan")
        mission = read_mission(file)
        plan = plan_from_metadata(mission.metadata)  # the plan contract the file carries
        return mission, np.asarray(plan.trajectory.path_enu, dtype=float), float(plan.problem.speed_m_s)
    trajectory = build_trajectory(SHAPES[name], World(), TrajectoryOptions())
    path = trajectory.path_enu
    mission = build_mission(path, home, MissionOptions(autopilot=autopilot, speed_m_s=SPEED_M_S))
    return mission, path, SPEED_M_S


# ------------------------------------------------------------------ vehicles
class Vehicle:
    """A vehicle process: ``start()`` -> (url, home or None = read it), ``stop()``."""

    def __init__(self, kind: str, autopilot: Autopilot, speedup: float, workdir: Path, args) -> None:
        self.kind, self.autopilot, self.speedup, self.workdir, self.args = kind, autopilot, speedup, workdir, args
        self.proc: subprocess.Popen | None = None
        self.console = None

    @property
    def label(self) -> str:
        return {"sim": f"built-in ({self.autopilot.value})", "ardupilot": "ArduCopter SITL", "px4": "PX4 SITL"}[self.kind]

    @property
    def vehicle_clock(self) -> bool:
        return self.kind != "sim"

    def start(self) -> tuple[str, GeoPoint | None]:
        if self.kind == "sim":
            port = free_udp_port()
            cmd = [sys.executable, "-m", "pso_mission", "sim", "--autopilot", self.autopilot.value,
                   "--speedup", str(self.speedup), "--connect", f"udpout://127.0.0.1:{port}"]
            self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            return f"udpin://127.0.0.1:{port}", HOME
        if self.kind == "ardupilot":
            self.proc, url = start_ardupilot(self.args.ardupilot_bin, HOME, self.speedup, self.workdir,
                                             defaults=self.args.ardupilot_defaults, instance=7)
            return url, HOME
        self.proc, self.console, url = start_px4(self.args.px4_dir, self.speedup, self.workdir,
                                                 work=self.workdir / f"px4-{time.monotonic_ns()}")
        return url, None

    def stop(self) -> None:
        if self.proc is not None:
            stop(self.proc)
            self.proc = None
        if self.console is not None:
            self.console.close()
            self.console = None


# ------------------------------------------------------------------ one flight
async def fly_once(vehicle: Vehicle, name: str, *, log_dir: Path | None) -> dict:
    url, home = vehicle.start()
    try:
        options = LinkOptions(connect_timeout_s=90.0, transfer_timeout_s=30.0, retries=15, arm_timeout_s=180.0)
        async with await VehicleLink.connect(url, options) as link:
            vehicle_home = await link.home(timeout_s=120.0)
            home = vehicle_home if home is None else home
            mission, path, speed = planned(name, vehicle.autopilot, vehicle_home)
            limits = await link.flight_limits()
            items = adapt_items(mission, link.autopilot)
            target_index = serving_index(items)
            target = items[target_index]
            track: list[tuple[float, float, float, float, int]] = []  # (t_s, east, north, up, current)
            state = {"current": 0}
            import pymap3d
            from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync

            direct = MavlinkDirectAsync(link._system)  # the vehicle's own clock
            t0 = time.monotonic()

            state["mission_mode"] = False

            def in_mission(custom_mode: int) -> bool:
                if link.autopilot is Autopilot.ARDUPILOT:
                    return custom_mode == 3  # AUTO
                return (custom_mode >> 16) & 0xFF == 4 and (custom_mode >> 24) & 0xFF == 4  # AUTO.MISSION

            async def watch(message: str) -> None:
                async for msg in direct.subscribe_message(message):
                    fields = json.loads(msg.fields_json)
                    if message == "MISSION_CURRENT":
                        state["current"] = int(fields.get("seq", 0))
                        continue
                    if message == "HEARTBEAT":
                        if msg.component_id == 1 if hasattr(msg, "component_id") else True:
                            state["mission_mode"] = state["mission_mode"] or in_mission(int(fields.get("custom_mode", 0)))
                        continue
                    t_s = fields["time_boot_ms"] / 1000.0 if vehicle.vehicle_clock else (time.monotonic() - t0) * vehicle.speedup
                    e, n, u = pymap3d.geodetic2enu(fields["lat"] / 1e7, fields["lon"] / 1e7,
                                                   vehicle_home.alt_m + fields["relative_alt"] / 1000.0,
                                                   vehicle_home.lat_deg, vehicle_home.lon_deg, vehicle_home.alt_m)
                    track.append((t_s, float(e), float(n), float(u), state["current"] if state["mission_mode"] else -1))

            watchers = [asyncio.ensure_future(watch(m)) for m in ("GLOBAL_POSITION_INT", "MISSION_CURRENT", "HEARTBEAT")]
            try:
                outcome = await fly(link, mission, FlightOptions(timeout_s=900.0, tolerance_m=TOLERANCE_M, stall_s=120.0, min_share=0.0))
                await asyncio.sleep(0.5)
            finally:
                for w in watchers:
                    w.cancel()
                await asyncio.gather(*watchers, return_exceptions=True)
            if not outcome.reached:
                raise RuntimeError(f"{name} on {vehicle.label}: {outcome.reason}")
            arr = np.array([row[:4] for row in track])
            current = np.array([row[4] for row in track])
            # The clock starts when the vehicle enters mission mode (after its own take-off to
            # a couple of metres, which may wait for the autopilot's checks); it is predicted
            # from there, at rest, along the rest of the planned path.
            lift = np.flatnonzero(current >= 0)
            t_lift = float(arr[lift[0], 0])
            start_alt_m = float(arr[lift[0], 3])
            i = lift[0]
            climb = (arr[i, 3] - arr[i - 1, 3]) / (arr[i, 0] - arr[i - 1, 0]) if i > 0 and arr[i, 0] > arr[i - 1, 0] else 0.0
            prediction = ft.predict_from_mission_start(path, limits, speed_m_s=speed, start_alt_m=start_alt_m,
                                                       start_climb_m_s=float(climb), tolerance_m=TOLERANCE_M)
            predicted_s = prediction.time_to_serving_s
            # the named peer: the same parameters with an airframe that follows its setpoints exactly
            ideal = replace(limits, tracking=None)
            predicted_ideal_s = ft.predict_from_mission_start(
                path, ideal, speed_m_s=speed, start_alt_m=start_alt_m, start_climb_m_s=float(climb),
                tolerance_m=TOLERANCE_M).time_to_serving_s
            e, n, u = pymap3d.geodetic2enu(target.lat_deg, target.lon_deg, vehicle_home.alt_m + target.z,
                                           vehicle_home.lat_deg, vehicle_home.lon_deg, vehicle_home.alt_m)
            near = np.linalg.norm(arr[:, 1:4] - np.array([e, n, u], dtype=float), axis=1) <= TOLERANCE_M
            served = np.flatnonzero(near & (current >= target_index) & (np.arange(len(arr)) > lift[0]))
            if not served.size:
                served = np.flatnonzero(near & (np.arange(len(arr)) > lift[0]))
            flown_s = float(arr[served[0], 0]) - t_lift
            if log_dir is not None:
                log_dir.mkdir(parents=True, exist_ok=True)
                stem = f"{name}-{vehicle.kind}-{vehicle.autopilot.value}"
                np.savetxt(log_dir / f"{stem}.csv", np.column_stack([arr, current]), delimiter=",",
                           header="t_s,east_m,north_m,up_m,mission_current", comments="")
            distance = ft.predict_flight(path, limits, speed_m_s=speed).distance_m
            return {
                "mission": name, "vehicle": vehicle.label, "autopilot": link.autopilot.value,
                "distance_m": distance, "paper_s": distance / speed, "predicted_s": predicted_s, "flown_s": flown_s,
                "error_pct": 100.0 * (predicted_s - flown_s) / flown_s,
                "predicted_ideal_s": predicted_ideal_s,
                "ideal_error_pct": 100.0 * (predicted_ideal_s - flown_s) / flown_s,
                "paper_error_pct": 100.0 * (distance / speed - flown_s) / flown_s,
                "limits": ft.format_limits(limits),
            }
    finally:
        vehicle.stop()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--missions", default="flat,climbing,corners,city", help="comma-separated (default all)")
    p.add_argument("--ardupilot-bin", help="arducopter SITL binary")
    p.add_argument("--ardupilot-defaults", help="copter.parm (default: found in the binary's source tree)")
    p.add_argument("--px4-dir", help="PX4 SITL build folder (bin/px4, etc), SIH quadrotor")
    p.add_argument("--no-sim", action="store_true", help="skip the built-in vehicle")
    p.add_argument("--speedup", type=float, default=5.0, help="simulators' speed-up (default 5)")
    p.add_argument("--log-dir", help="write each flight's track here")
    p.add_argument("--json", help="write the rows here")
    args = p.parse_args(argv)
    quiet_mavsdk("ERROR")
    names = [n.strip() for n in args.missions.split(",") if n.strip()]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        vehicles = []
        if not args.no_sim:
            vehicles += [Vehicle("sim", Autopilot.ARDUPILOT, args.speedup, work, args), Vehicle("sim", Autopilot.PX4, args.speedup, work, args)]
        if args.ardupilot_bin:
            vehicles.append(Vehicle("ardupilot", Autopilot.ARDUPILOT, args.speedup, work, args))
        if args.px4_dir:
            vehicles.append(Vehicle("px4", Autopilot.PX4, args.speedup, work, args))
        rows = []
        print(f"{'mission':9} {'vehicle':22} {'dist m':>7} {'paper s':>8} {'predicted s':>12} {'flown s':>8} {'error %':>8} "
              f"{'paper err %':>11} {'no-drag s':>10} {'err %':>6}", flush=True)
        for vehicle in vehicles:
            for name in names:
                try:
                    row = asyncio.run(fly_once(vehicle, name, log_dir=Path(args.log_dir) if args.log_dir else None))
                except Exception as exc:  # report and go on with the others
                    print(f"{name:9} {vehicle.label:22} failed: {exc}", flush=True)
                    continue
                rows.append(row)
                print(f"{row['mission']:9} {row['vehicle']:22} {row['distance_m']:7.0f} {row['paper_s']:8.1f} {row['predicted_s']:12.1f} "
                      f"{row['flown_s']:8.1f} {row['error_pct']:+8.1f} {row['paper_error_pct']:+11.1f} "
                      f"{row['predicted_ideal_s']:10.1f} {row['ideal_error_pct']:+6.1f}", flush=True)
        for label in dict.fromkeys(r["vehicle"] for r in rows):
            print(f"{label}: {next(r['limits'] for r in rows if r['vehicle'] == label)}")
        if rows:
            worst = max(abs(r["error_pct"]) for r in rows)
            print(f"worst prediction error {worst:.1f} % over {len(rows)} flights (airframe following its setpoints "
                  f"exactly: {max(abs(r['ideal_error_pct']) for r in rows):.1f} %; paper's d/v: "
                  f"{max(abs(r['paper_error_pct']) for r in rows):.1f} %)")
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
