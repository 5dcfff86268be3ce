"""The whole chain on the built-in vehicle: home from the vehicle, plan among the city's
buildings, write the .plan, upload, verify, fly to the serving point, log the link."""

from __future__ import annotations

from pathlib import Path

from vehicle_support import sim_running

from independent import collisions
from pso_mission.cli import main
from pso_mission.planning.contract import plan_from_metadata
from pso_mission.mavlink.files import read_mission
from pso_mission.vehicle.flightlog import read_csv
from pso_mission.model.geodesy import GeoPoint, enu_to_geodetic
from pso_mission.model.geojson import load_obstacles
from pso_mission.report import read_report
from pso_mission.model.world import Clearance, World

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
    plan = read_report(report_file).plan
    origin = plan.problem.origin
    # The plan started at the vehicle's home and avoids every building with clearance (shapely).
    assert abs(origin.lat_deg - HOME.lat_deg) < 1e-7 and abs(origin.lon_deg - HOME.lon_deg) < 1e-7
    world = World(load_obstacles(CITY, HOME), Clearance(5.0, 5.0))
    assert collisions(world, plan.path_enu) == []
    # The mission file carries the very plan of the report.
    assert plan_from_metadata(read_mission(plan_file).metadata) == plan
    user_lat, _, _ = enu_to_geodetic(plan.problem.user, origin)[0]
    assert abs(user_lat - float(USER.split(",")[0])) < 1e-7
    flown = read_csv(log)
    assert len(flown), "no telemetry logged"
    # At the serving point the requirement holds.
    assert flown["requirement_met"][-1] == 1.0 and flown.requirement == plan.problem.requirement
    assert "reached the serving point" in out
