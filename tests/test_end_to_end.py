"""The whole chain on the built-in vehicle: home from the vehicle, plan among the city's
buildings, write the .plan, upload, verify, fly to the serving point, log the link."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from vehicle_support import sim_running

from independent import collisions
from pso_mission.cli import main
from pso_mission.files import read_mission
from pso_mission.geojson import load_obstacles
from pso_mission.mission import GeoPoint
from pso_mission.world import Clearance, World

CITY = Path(__file__).resolve().parent.parent / "missions" / "city" / "city.geojson"
HOME = GeoPoint(47.397742, 8.545594, 488.0)
USER = "47.4008448,8.5499654"


def test_plan_from_vehicle_home_then_fly_it(tmp_path, capsys):
    plan_file = tmp_path / "m.plan"
    report_file = tmp_path / "r.json"
    log = tmp_path / "flight.csv"
    speedup = 10.0
    with sim_running(home=HOME, speedup=speedup, cruise_speed_m_s=10.0) as (url, _sim):
        code = main(["plan", "--connect", url, "--user", USER, "--obstacles", str(CITY), "--out", str(plan_file),
                     "--report", str(report_file)])
        assert code == 0, capsys.readouterr().err
        code = main(["fly", str(plan_file), "--connect", url, "--log", str(log), "--time-scale", str(speedup),
                     "--flight-timeout", "120"])
        out, err = capsys.readouterr()
    assert code == 0, out + err
    report = json.loads(report_file.read_text())
    # The plan started at the vehicle's home and avoids every building with clearance (shapely).
    assert abs(report["origin"]["lat_deg"] - HOME.lat_deg) < 1e-7 and abs(report["origin"]["lon_deg"] - HOME.lon_deg) < 1e-7
    world = World(load_obstacles(CITY, HOME), Clearance(5.0, 5.0))
    assert collisions(world, report["path_enu"]) == []
    assert abs(read_mission(plan_file).metadata["user"]["lat_deg"] - float(USER.split(",")[0])) < 1e-7
    with open(log, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows, "no telemetry logged"
    # At the serving point the requirement holds.
    assert rows[-1]["requirement_met"] in ("1", "True", "true")
    assert "reached the serving point" in out
