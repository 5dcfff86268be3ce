"""Opt-in: upload and fly against real ArduPilot and PX4 SITL.

Set ``PSO_MISSION_ARDUPILOT_BIN`` to an ``arducopter`` SITL binary (its parameter
defaults are taken from the source tree it was built in, or from
``PSO_MISSION_ARDUPILOT_DEFAULTS``), and/or ``PSO_MISSION_PX4_DIR`` to a PX4 SITL build
folder (``build/px4_sitl_default``, with ``bin/px4`` and ``etc``; SIH quadrotor, no
Gazebo). Each test starts the simulator, flies to the serving point with
``pso-mission fly`` and checks the log, then stops the simulator.
"""

from __future__ import annotations

import csv
import math
import os
import signal
import subprocess
from pathlib import Path

import pytest
from vehicle_support import free_udp_port, line_mission, plan_metadata

import pso_mission.cli.vehicle as cli_vehicle
from pso_mission.cli import main
from pso_mission.mission import FenceZone, GeoPoint, Mission

ARDUPILOT_BIN = os.environ.get("PSO_MISSION_ARDUPILOT_BIN")
PX4_DIR = os.environ.get("PSO_MISSION_PX4_DIR")
SPEEDUP = 5


def haversine_m(lat1, lon1, lat2, lon2, radius_m=6371008.8):
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2 * radius_m * math.asin(math.sqrt(a))


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def fly_and_check(tmp_path, monkeypatch, url: str, home: GeoPoint, capsys) -> None:
    user = {"lat_deg": home.lat_deg + 8e-4, "lon_deg": home.lon_deg, "alt_m": home.alt_m}
    # 15.3 m: not a whole number of centimetres in float32, as real plans are not.
    base = line_mission(3, spacing_deg=2e-4, alt_m=15.3, speed_m_s=5.0, home=home,
                        metadata=plan_metadata(user, home=home))
    # An exclusion circle well clear of the path (60 m east), and an inclusion polygon around everything.
    fence = (
        FenceZone(inclusion=False, center_deg=(home.lat_deg + 3e-4, home.lon_deg + 6.6e-4), radius_m=10.0),
        FenceZone(inclusion=True, vertices_deg=(
            (home.lat_deg - 1e-3, home.lon_deg - 1e-3), (home.lat_deg - 1e-3, home.lon_deg + 1e-3),
            (home.lat_deg + 2e-3, home.lon_deg + 1e-3), (home.lat_deg + 2e-3, home.lon_deg - 1e-3),
        )),
    )
    mission = Mission(items=base.items, home=home, fence=fence, metadata=base.metadata)
    monkeypatch.setattr(cli_vehicle, "read_mission_file", lambda path: mission)
    log = tmp_path / "flight.csv"
    code = main([
        "fly", "m.plan", "--connect", url, "--fence", "--log", str(log), "--time-scale", str(SPEEDUP),
        "--connect-timeout", "60", "--retries", "15", "--timeout", "30", "--flight-timeout", "300",
        "--arrival-radius", "3",
    ])
    out = capsys.readouterr()
    assert code == 0, out.err
    with open(log, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 20
    hold = mission.items[-1]
    last = rows[-1]
    assert haversine_m(float(last["lat_deg"]), float(last["lon_deg"]), hold.lat_deg, hold.lon_deg) < 3.5
    assert abs(float(last["alt_rel_m"]) - hold.z) < 3.0
    assert max(float(r["alt_rel_m"]) for r in rows) < hold.z + 5.0


def _ardupilot(tmp_path, home: GeoPoint):
    """Start ArduCopter SITL at ``home`` sending to a fresh loopback port; (process, ground URL)."""
    binary = Path(ARDUPILOT_BIN).resolve()
    defaults = os.environ.get("PSO_MISSION_ARDUPILOT_DEFAULTS")
    if not defaults:
        candidate = binary.parents[3] / "Tools" / "autotest" / "default_params" / "copter.parm"
        defaults = str(candidate) if candidate.exists() else None
    if not defaults:
        pytest.skip("no copter.parm found: set PSO_MISSION_ARDUPILOT_DEFAULTS")
    port = free_udp_port()
    cmd = [
        str(binary), "--model", "quad", "--speedup", str(SPEEDUP), "-w", "--defaults", defaults,
        "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_m},0", "--serial0", f"udpclient:127.0.0.1:{port}",
        "--serial1", "none", "--serial2", "none", "-I", "6",
    ]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return proc, f"udpin://127.0.0.1:{port}"


@pytest.mark.skipif(not ARDUPILOT_BIN, reason="set PSO_MISSION_ARDUPILOT_BIN to an arducopter SITL binary to run")
def test_ardupilot_sitl_upload_and_fly(tmp_path, monkeypatch, capsys):
    home = GeoPoint(-35.3632621, 149.1652374, 584.0)
    proc, url = _ardupilot(tmp_path, home)
    try:
        fly_and_check(tmp_path, monkeypatch, url, home, capsys)
    finally:
        stop(proc)


@pytest.mark.skipif(not ARDUPILOT_BIN, reason="set PSO_MISSION_ARDUPILOT_BIN to an arducopter SITL binary to run")
def test_ardupilot_sitl_flies_a_planned_city_mission(tmp_path, capsys):
    """plan (home from the vehicle, buildings, fence) -> .waypoints -> upload -> fly -> log."""
    home = GeoPoint(47.397742, 8.545594, 488.0)
    city = Path(__file__).resolve().parent.parent / "missions" / "city" / "city.geojson"
    mission_file = tmp_path / "city.waypoints"
    log = tmp_path / "flight.csv"
    proc, url = _ardupilot(tmp_path, home)
    try:
        code = main(["plan", "--connect", url, "--user", "47.4008448,8.5499654", "--obstacles", str(city),
                     "--autopilot", "ardupilot", "--fence", "--out", str(mission_file)])
        assert code == 0, capsys.readouterr().err
        code = main(["fly", str(mission_file), "--connect", url, "--fence", "--log", str(log),
                     "--time-scale", str(SPEEDUP), "--retries", "15", "--timeout", "30", "--flight-timeout", "400",
                     "--arrival-radius", "2"])
        out = capsys.readouterr()
        assert code == 0, out.out + out.err
    finally:
        stop(proc)
    with open(log, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 20
    assert rows[-1]["requirement_met"] in ("1", "True", "true")


def _px4(tmp_path):
    """Start PX4 SITL (SIH quadrotor) with its console in tmp_path; (process, console file).

    SIH's home parameters changed type across PX4 versions (degrees vs 1e-7 degrees):
    the simulator keeps its own home, and the tests read it back from the vehicle.
    """
    build = Path(PX4_DIR).resolve()
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SIM_SPEED_FACTOR=str(SPEEDUP))
    console = open(tmp_path / "px4-console.log", "w")  # kept for diagnosis
    proc = subprocess.Popen([str(build / "bin" / "px4"), "-d", str(build / "etc"), "-w", str(tmp_path / "px4")],
                            cwd=build, env=env, stdout=console, stderr=subprocess.STDOUT)
    return proc, console


@pytest.mark.skipif(not PX4_DIR, reason="set PSO_MISSION_PX4_DIR to a PX4 SITL build folder (bin/px4, etc) to run")
def test_px4_sitl_upload_and_fly(tmp_path, monkeypatch, capsys):
    proc, console = _px4(tmp_path)
    try:
        from pso_mission.vehicle import LinkOptions, read_home

        url = "udpin://127.0.0.1:14540"
        home = read_home(url, options=LinkOptions(connect_timeout_s=60.0))
        fly_and_check(tmp_path, monkeypatch, url, home, capsys)
    finally:
        stop(proc)
        console.close()


@pytest.mark.skipif(not PX4_DIR, reason="set PSO_MISSION_PX4_DIR to a PX4 SITL build folder (bin/px4, etc) to run")
@pytest.mark.xfail(strict=False, reason=(
    "open: on a PX4 main-branch SITL build (Aug 2026) the vehicle passed the city mission's second waypoint "
    "within 0.2 m, kept reporting it as current and flew on along that leg past the serving point; the same "
    "build flies missions/city/open.plan and the line mission to the end"))
def test_px4_sitl_flies_a_planned_city_mission(tmp_path, capsys):
    """plan (home from the vehicle, buildings) -> .plan -> upload -> fly -> log, on PX4."""
    city = Path(__file__).resolve().parent.parent / "missions" / "city" / "city.geojson"
    mission_file, log = tmp_path / "city.plan", tmp_path / "flight.csv"
    proc, console = _px4(tmp_path)
    url = "udpin://127.0.0.1:14540"
    try:
        code = main(["plan", "--connect", url, "--user", "47.4008448,8.5499654", "--obstacles", str(city),
                     "--autopilot", "px4", "--out", str(mission_file)])
        assert code == 0, capsys.readouterr().err
        code = main(["fly", str(mission_file), "--connect", url, "--log", str(log),
                     "--time-scale", str(SPEEDUP), "--flight-timeout", "300", "--arrival-radius", "2"])
        out = capsys.readouterr()
        assert code == 0, out.out + out.err
    finally:
        stop(proc)
        console.close()
    with open(log, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 20
    assert rows[-1]["requirement_met"] in ("1", "True", "true")
