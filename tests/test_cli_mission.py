"""``pso-mission plan --home/--user --out``: one command from two coordinates to a mission."""

import json
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from independent import collisions
from cli_support import HOME, HOME_ARG, USER_ARG, run
from pso_mission.planning.contract import Plan, plan_from_metadata
from pso_mission.mavlink.files import read_mission, sidecar_path
from pso_mission.model.geodesy import enu_to_geodetic, geodetic_to_enu
from pso_mission.model.geojson import load_obstacles
from pso_mission.mavlink.mission import Autopilot, MavCmd, MavFrame
from pso_mission.model.world import Clearance, Cylinder, World

ROOT = Path(__file__).resolve().parent.parent
CITY = ROOT / "missions" / "city"


def flown_enu(mission):
    """Local positions of the nav items (take-off first), from the file's integers."""
    flown = (MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT, MavCmd.NAV_SPLINE_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TIME)
    nav = [i for i in mission.items if i.command in flown]
    assert all(i.frame is MavFrame.GLOBAL_RELATIVE_ALT for i in nav)
    geo = np.array([[i.lat_deg, i.lon_deg, mission.home.alt_m + i.z] for i in nav])
    return geodetic_to_enu(geo, HOME)


def test_two_coordinates_give_a_valid_mission_and_state_the_defaults(capsys, tmp_path):
    out = tmp_path / "m.plan"
    code, stdout, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--out", out)
    assert code == 0, err
    for needle in ("altitude 60 m", "clearance 5 m", "speed 10 m/s", "climb limit 30 deg", "P_LoS >= 0.75"):
        assert needle in stdout
    mission = read_mission(out)
    assert mission.autopilot is Autopilot.PX4
    assert mission.items[0].command is MavCmd.NAV_TAKEOFF and mission.items[-1].command is MavCmd.NAV_LOITER_UNLIM
    assert (mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m) == (HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
    problem = plan_from_metadata(mission.metadata).problem
    assert problem.requirement.to_dict() == {"min_plos": 0.75} and problem.altitude_m == 60
    assert problem.origin == HOME and problem.world.clearance == Clearance(5, 5) and problem.speed_m_s == 10
    user_lat, user_lon, _ = enu_to_geodetic(problem.user, HOME)[0]
    assert (user_lat, user_lon) == pytest.approx(tuple(float(v) for v in USER_ARG.split(",")), abs=1e-7)


def test_city_mission_avoids_every_building_and_the_report_is_what_is_flown(capsys, tmp_path):
    out, report = tmp_path / "city.plan", tmp_path / "r.json"
    geojson = CITY / "city.geojson"
    code, _, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles", geojson,
                       "--fence", "--out", out, "--report", report)
    assert code == 0, err
    data = json.loads(report.read_text())
    path = Plan.from_dict(data["plan"]).path_enu
    world = World.of(load_obstacles(geojson, HOME), Clearance(5, 5))
    assert collisions(world, path) == []
    assert collisions(World.of(world.obstacles), path[[1, -1]]) != []  # the straight line would hit
    mission = read_mission(out)
    assert np.allclose(flown_enu(mission), path[1:], atol=0.03)
    assert data["plos_endpoint"] >= 0.75 and mission.fence
    # One contract: the report and the mission file carry the same plan, unchanged.
    assert mission.metadata["plan"] == data["plan"]
    # The file carries the city's buildings within reach of the flight (#16), in the file's
    # order; every one left out lies wholly outside that region (shapely, independently).
    carried = plan_from_metadata(mission.metadata).problem
    scope = carried.obstacle_scope
    region = Polygon(scope.region_enu)
    assert region.contains(LineString(path[:, :2]).buffer(0.9 * scope.margin_m))  # the ring: a polygon of the grown hull
    near = [o for o in world.obstacles if _footprint(o).intersects(region)]
    assert list(carried.world.obstacles) == near and len(near) + scope.n_left_out == len(world.obstacles)
    assert 0 < scope.n_left_out < len(world.obstacles)


def _footprint(obstacle):
    if isinstance(obstacle, Cylinder):
        return Point(obstacle.center_m).buffer(obstacle.radius_m)
    return Polygon(obstacle.vertices_m)


def test_waypoints_output_defaults_to_ardupilot_with_sidecar(capsys, tmp_path):
    out = tmp_path / "m.waypoints"
    code, stdout, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--out", out,
                            "--hold-s", "30", "--then", "rtl")
    assert code == 0, err
    mission = read_mission(out)
    assert mission.autopilot is Autopilot.ARDUPILOT and sidecar_path(out).is_file()
    assert [i.command for i in mission.items[-2:]] == [MavCmd.NAV_LOITER_TIME, MavCmd.NAV_RETURN_TO_LAUNCH]
    assert plan_from_metadata(mission.metadata).trajectory is not None


def test_same_seed_same_file(capsys, tmp_path):
    texts = []
    for name in ("a.plan", "b.plan"):
        path = tmp_path / name
        assert run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles", CITY / "city.geojson",
                   "--seed", "5", "--out", path)[0] == 0
        texts.append(path.read_text())
    assert texts[0] == texts[1]


def test_scenario_out_uses_the_scenario_origin(capsys, tmp_path):
    out = tmp_path / "p2.plan"
    code, stdout, err = run(capsys, "plan", "--scenario", "paper-2", "--out", out)
    assert code == 0, err
    assert "energy (J)" in stdout and "mission:" in stdout
    mission = read_mission(out)
    from pso_mission.planning.scenario import load_scenario

    scenario = load_scenario("paper-2")
    home_enu = geodetic_to_enu(np.array([[mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m]]), scenario.problem.origin)[0]
    assert np.allclose(home_enu, [scenario.problem.start_enu[0], scenario.problem.start_enu[1], 0], atol=0.01)


def _city_file(tmp_path, features):
    path = tmp_path / "c.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def _box(x, y, half, height):
    ring = [[x - half, y - half], [x + half, y - half], [x + half, y + half], [x - half, y + half]]
    geo = enu_to_geodetic(np.array([[a, b, 0.0] for a, b in ring]), HOME)
    coords = [[float(lon), float(lat)] for lat, lon, _ in geo]
    return {"type": "Feature", "properties": {"height": height},
            "geometry": {"type": "Polygon", "coordinates": [coords + coords[:1]]}}


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--out", "x.plan", "--spline"], "ArduPilot only"),
        (["--out", "x.plan", "--then", "rtl"], "--hold-s"),
        (["--out", "x.kml"], ".plan"),
        (["--fence"], "--out"),
        (["--min-plos", "0.8", "--min-rate-mbps", "3"], "not allowed"),
    ],
)
def test_bad_mission_options_are_one_line_exit_2(capsys, tmp_path, argv, needle):
    argv = [a if not a.startswith("x.") else str(tmp_path / a) for a in argv]
    code, _, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, *argv)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_home_or_user_inside_a_building_is_a_clear_error(capsys, tmp_path):
    geojson = _city_file(tmp_path, [_box(0, 0, 10, 20), _box(300, 300, 10, 20)])
    code, _, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles", geojson)
    assert code == 2 and "--home is inside obstacle 0" in err
    geojson = _city_file(tmp_path, [_box(330, 345, 10, 20)])
    code, _, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles", geojson)
    assert code == 2 and "--user is inside obstacle 0" in err
    geojson = _city_file(tmp_path, [_box(13, 0, 10, 20)])
    code, _, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles", geojson)
    assert code == 2 and "clearance" in err


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["plan", "--home", HOME_ARG], "--user"),
        (["plan", "--scenario", "paper-1", "--obstacles", "x.geojson"], "--obstacles"),
        (["plan", "--scenario", "paper-1", "--home", HOME_ARG], "not allowed"),
        (["plan", "--home", "147.3,8.5", "--user", USER_ARG], "swap"),
        (["plan", "--home", HOME_ARG, "--user", HOME_ARG.rsplit(",", 1)[0]], "same position"),
    ],
)
def test_bad_positions_and_combinations(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    assert code == 2 and needle in err and "Traceback" not in err


@pytest.mark.parametrize("name", ["open.plan", "city-px4.plan", "city-ardupilot.waypoints", "city-ardupilot-spline.plan"])
def test_committed_examples_read_and_avoid_the_city(name):
    mission = read_mission(CITY / name)
    world = World.of(load_obstacles(CITY / "city.geojson", HOME), Clearance(5, 5))
    plan = plan_from_metadata(mission.metadata)
    path = plan.path_enu
    if plan.problem.world.obstacles:
        assert collisions(world, path) == []
    else:  # open.plan: planned without obstacles
        assert name == "open.plan"
    assert np.allclose(flown_enu(mission), path[1:], atol=0.03)


def test_scenario_starting_in_the_air_takes_off_to_the_start(capsys, tmp_path):
    out, report = tmp_path / "p1.waypoints", tmp_path / "r.json"
    code, _, err = run(capsys, "plan", "--scenario", "paper-1", "--out", out, "--report", report)
    assert code == 0, err
    mission = read_mission(out)
    data = json.loads(report.read_text())
    path = Plan.from_dict(data["plan"]).path_enu
    assert np.allclose(path[0], [50, 50, 0]) and np.allclose(path[1], [50, 50, 800])
    assert mission.items[0].command is MavCmd.NAV_TAKEOFF and mission.items[0].z == pytest.approx(800, abs=0.01)
    from pso_mission.planning.scenario import load_scenario

    world = load_scenario("paper-1").problem.world
    assert collisions(world, path) == []
    assert data["plos_endpoint"] >= 0.83 - 1e-9
