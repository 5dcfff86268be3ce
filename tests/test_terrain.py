"""Terrain (#13 item 3): DEMs read with rasterio, buildings on the ground, clearance above it,
altitudes in each mission frame. Every DEM is written by the test itself
(tests/terrain_support.py); paths are judged by an independent sampler of the file.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from terrain_support import IndependentGround, clearance_violation_m, write_dem

from pso_mission.model import channel as ch
from pso_mission.cli import main
from pso_mission.planning.contract import Plan, PlanProblem
from pso_mission.model.endpoint import Requirement
from pso_mission.errors import InputError
from pso_mission.mavlink.mission import Autopilot, MavCmd, MavFrame
from pso_mission.model.geodesy import GeoPoint
from pso_mission.mavlink.missionbuild import MissionOptions
from pso_mission.pipeline import plan_mission, problem_over_terrain
from pso_mission.report import read_report
from pso_mission.model.terrain import TerrainGrid, load_dem
from pso_mission.model.world import Clearance, World, rectangle

HOME = GeoPoint(47.3977, 8.5456, 0.0)
SOUTH_HOME = GeoPoint(-35.363261, 149.165230, 0.0)  # ArduPilot's SITL home, southern and eastern hemisphere


def hill(base_m=500.0, height_m=70.0, at=(250.0, 0.0), sigma_m=70.0):
    def ground(e, n):
        return base_m + height_m * np.exp(-((e - at[0]) ** 2 + (n - at[1]) ** 2) / (2 * sigma_m**2))
    return ground


def valley(base_m=600.0, drop_m=80.0, start_m=150.0, end_m=350.0):
    """A plateau at home falling ``drop_m`` eastwards between ``start_m`` and ``end_m`` (a smooth step)."""
    def ground(e, n):
        s = np.clip((e - start_m) / (end_m - start_m), 0.0, 1.0)
        return base_m - drop_m * (3 * s**2 - 2 * s**3) + 0.0 * n
    return ground


def problem(home: GeoPoint, user_xy, *, obstacles=(), altitude_m=60.0, clearance_m=5.0) -> PlanProblem:
    """A flat problem as ``plan --home --user`` poses it: home at (0, 0), user on the ground."""
    return PlanProblem(
        world=World(tuple(obstacles), Clearance(clearance_m, clearance_m)), start_enu=(0.0, 0.0, 10.0),
        user_enu=(float(user_xy[0]), float(user_xy[1]), 0.0), channel=ch.preset("default"),
        requirement=Requirement("min_plos", 0.75), altitude_m=altitude_m, climb_limit_deg=30.0,
        serving_margin_m=3.0, origin=home,
    )


def independent(path, home: GeoPoint) -> IndependentGround:
    """The sampler, its origin at home on the DEM's ground as the sampler itself finds it."""
    probe = IndependentGround(path, home)
    return IndependentGround(path, GeoPoint(home.lat_deg, home.lon_deg, float(probe(np.zeros((1, 2)))[0])))


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:32632"])
def test_dem_samples_agree_with_an_independent_bilinear_sampler(tmp_path, crs):
    path = tmp_path / "dem.tif"
    write_dem(path, HOME, hill(), crs=crs, pixel_m=12.0)
    dem = load_dem(path)
    rng = np.random.default_rng(3)
    points = rng.uniform([-800, -500], [800, 500], size=(500, 2))
    mine = dem.ground_amsl_m(points, HOME)
    theirs = IndependentGround(path, HOME)(points)
    assert np.max(np.abs(mine - theirs)) < 1e-3
    # And the sampler is near the surface the DEM was made of (one pixel's bilinear error).
    assert np.max(np.abs(mine - hill()(points[:, 0], points[:, 1]))) < 3.0


def test_hill_between_home_and_user_is_kept_clear_of(tmp_path):
    path = tmp_path / "hill.tif"
    write_dem(path, HOME, hill(), pixel_m=10.0)
    ground = independent(path, HOME)
    over = problem_over_terrain(problem(HOME, (500.0, 0.0)), load_dem(path))
    assert over.origin.alt_m == pytest.approx(float(ground(np.zeros((1, 2)))[0]), abs=1e-3)
    planned = plan_mission(over, seed=0, mission=MissionOptions(autopilot="px4"))
    flown = planned.plan.trajectory.path_enu
    # The hill (70 m) rises above the cruise it would need at the start: the path keeps clear of it.
    assert clearance_violation_m(flown, ground, 5.0, 5.0) <= 1e-6
    highest = ground(flown[:, :2]) - ground.origin.alt_m
    assert highest.max() > 20.0, "the path runs over or beside the hill, not around the world"
    figures = planned.report.figures
    assert figures["min_height_above_ground_m"] >= 5.0 - 1e-6
    assert figures["home_ground_amsl_m"] == pytest.approx(ground.origin.alt_m, abs=1e-3)
    assert figures["endpoint_height_above_ground_m"] == pytest.approx(
        flown[-1, 2] + ground.origin.alt_m - float(ground(flown[-1:, :2])[0]), abs=0.05)


def test_user_in_a_valley_below_home_is_served_from_above_its_own_ground(tmp_path):
    path = tmp_path / "valley.tif"
    write_dem(path, SOUTH_HOME, valley(), pixel_m=10.0)
    ground = independent(path, SOUTH_HOME)
    over = problem_over_terrain(problem(SOUTH_HOME, (500.0, 40.0)), load_dem(path))
    user_ground = float(ground(np.array([[500.0, 40.0]]))[0]) - ground.origin.alt_m
    assert user_ground == pytest.approx(-80.0, abs=0.5)
    assert over.user_enu[2] == pytest.approx(user_ground, abs=1e-3)
    assert over.altitude_m - over.user_enu[2] == pytest.approx(60.0)
    planned = plan_mission(over, seed=0, mission=MissionOptions(autopilot="ardupilot", altitude_frame="amsl"))
    flown = planned.plan.trajectory.path_enu
    assert clearance_violation_m(flown, ground, 5.0, 5.0) <= 1e-6
    # Served 60 m above the user's ground: 20 m below home, in the channel's own terms too.
    end = flown[-1]
    assert end[2] == pytest.approx(user_ground + 60.0, abs=1e-6)
    elevation = math.degrees(math.atan2(end[2] - user_ground, math.hypot(end[0] - 500.0, end[1] - 40.0)))
    c = over.channel
    plos = min(c.b1 * max(elevation - c.zeta_deg, 0.0) ** c.b2, 1.0)  # docs/model.md §2
    assert planned.report.figures["plos_endpoint"] == pytest.approx(plos, abs=1e-9)
    # Frame 0: altitudes above mean sea level, home's ground from the DEM plus the local height.
    hold = next(i for i in planned.mission.items if i.command is MavCmd.NAV_LOITER_UNLIM)
    assert hold.frame is MavFrame.GLOBAL
    assert hold.z == pytest.approx(ground.origin.alt_m + end[2], abs=0.05)


@pytest.mark.parametrize("crs", ["EPSG:32632"])
def test_a_dem_in_a_projected_crs_plans_the_same_ground(tmp_path, crs):
    path = tmp_path / "utm.tif"
    write_dem(path, HOME, hill(height_m=60.0), crs=crs, pixel_m=15.0)
    ground = independent(path, HOME)
    over = problem_over_terrain(problem(HOME, (500.0, 60.0)), load_dem(path))
    assert over.world.terrain.crs == crs
    planned = plan_mission(over, seed=1, mission=MissionOptions(autopilot="ardupilot", altitude_frame="terrain"))
    flown = planned.plan.trajectory.path_enu
    assert clearance_violation_m(flown, ground, 5.0, 5.0) <= 1e-6
    # Frame 10: each waypoint's height above the ground under it.
    positions = [i for i in planned.mission.items if i.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM)]
    assert all(i.frame is MavFrame.GLOBAL_TERRAIN_ALT for i in positions)
    expected = flown[2:, 2] + ground.origin.alt_m - ground(flown[2:, :2])
    # The plan's ground is bilinear between its cell corners: off the DEM's own bilinear
    # surface by at most cell^2 / 8 times the curvature per axis (the hill's is 60 / 70^2).
    cell = over.world.terrain.cell_m
    assert np.allclose([i.z for i in positions], expected, atol=0.2 + 2 * cell**2 / 8 * 60.0 / 70.0**2)


def test_buildings_stand_on_the_ground_under_them(tmp_path):
    path = tmp_path / "hill.tif"
    write_dem(path, HOME, hill(), pixel_m=10.0)
    ground = independent(path, HOME)
    tower = rectangle((220.0, 20.0), (20.0, 20.0), 25.0, "tower")  # on the hill's flank
    over = problem_over_terrain(problem(HOME, (500.0, 0.0), obstacles=[tower]), load_dem(path))
    placed = over.world.obstacles[0]
    xs, ys = np.meshgrid(np.linspace(210, 230, 21), np.linspace(10, 30, 21))
    footprint_max = float(ground(np.column_stack([xs.ravel(), ys.ravel()])).max()) - ground.origin.alt_m
    assert placed.height_m == 25.0 and placed.base_m >= footprint_max - 1e-6
    assert placed.base_m <= footprint_max + 5.0  # no more than a pixel's slope higher
    top = placed.base_m + placed.height_m + 5.0
    bare_terrain = World((placed,), over.world.clearance)
    assert bare_terrain.points_blocked(np.array([[220.0, 20.0, top - 0.1]]))[0]
    assert not bare_terrain.points_blocked(np.array([[220.0, 20.0, top + 0.1]]))[0]


def test_dem_errors_are_one_line_naming_the_problem(tmp_path):
    small = tmp_path / "small.tif"
    write_dem(small, HOME, hill(), half_size_m=(250.0, 300.0))
    with pytest.raises(InputError, match=r"does not cover the planning area .* ends \d+ m short on the east side"):
        problem_over_terrain(problem(HOME, (200.0, 0.0)), load_dem(small))
    with pytest.raises(InputError, match=r"does not cover the user at 47.39\d+,8.55\d+: it lies \d+ m outside"):
        problem_over_terrain(problem(HOME, (500.0, 0.0)), load_dem(small))
    holed = tmp_path / "holed.tif"
    write_dem(holed, HOME, hill(), nodata_box=(300.0, -20.0, 340.0, 20.0))
    with pytest.raises(InputError, match="no data in the planning area near 47.39"):
        problem_over_terrain(problem(HOME, (500.0, 0.0)), load_dem(holed))
    bare = tmp_path / "nocrs.tif"
    import rasterio.errors
    with pytest.warns(rasterio.errors.NotGeoreferencedWarning) if False else _nothing():
        write_dem(bare, HOME, hill(), declare_crs=False)
    with pytest.raises(InputError, match="declares no coordinate reference system"):
        load_dem(bare)
    (tmp_path / "text.tif").write_text("not a raster")
    with pytest.raises(InputError, match="cannot be read as a raster"):
        load_dem(tmp_path / "text.tif")


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_an_srtm_hgt_tile_is_read_with_its_posts(tmp_path):
    """SRTM3: 1201 x 1201 big-endian int16 posts, north-west first, one degree square."""
    posts = np.full((1201, 1201), 400, dtype=">i2")
    posts[600, 300] = 900  # lat 47.5, lon 8.25
    tile = tmp_path / "N47E008.hgt"
    posts.tofile(tile)
    dem = load_dem(tile)
    at = GeoPoint(47.5, 8.25, 0.0)
    assert dem.ground_amsl_m(np.zeros((1, 2)), at)[0] == pytest.approx(900.0, abs=1e-6)
    east = dem.ground_amsl_m(np.array([[30.0, 0.0]]), at)[0]  # half a post spacing (about 62.6 m) east
    assert 400.0 < east < 900.0


def test_the_terrain_travels_with_the_plan_and_old_plans_still_read(tmp_path):
    path = tmp_path / "hill.tif"
    write_dem(path, HOME, hill(), pixel_m=20.0)
    over = problem_over_terrain(problem(HOME, (500.0, 0.0), obstacles=[rectangle((100.0, 80.0), (10.0, 10.0), 12.0)]),
                                load_dem(path))
    planned = plan_mission(over, seed=0, mission=MissionOptions())
    data = json.loads(json.dumps(planned.plan.to_dict()))
    again = Plan.from_dict(data)
    assert again == planned.plan
    assert again.problem.world.terrain == over.world.terrain
    assert again.problem.world.obstacles[0].base_m == over.world.obstacles[0].base_m
    # A plan without the terrain key (before terrain) reads as flat ground.
    del data["problem"]["terrain"]
    for o in data["problem"]["obstacles"]:
        o.pop("base", None)
    flat = Plan.from_dict(data)
    assert flat.problem.world.terrain is None and flat.problem.world.obstacles[0].base_m == 0.0
    with pytest.raises(Exception, match="terrain"):
        TerrainGrid.from_dict({**planned.plan.to_dict()["problem"]["terrain"], "top_m": [[1.0]]})


def test_plan_terrain_cli_prints_the_ground_and_the_frame(tmp_path, capsys):
    path = tmp_path / "hill.tif"
    write_dem(path, HOME, hill(), pixel_m=15.0)
    lat, lon = HOME.lat_deg, HOME.lon_deg + 500.0 / (111_320.0 * math.cos(math.radians(HOME.lat_deg)))
    report = tmp_path / "r.json"
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},480", "--user", f"{lat:.7f},{lon:.7f}",
                 "--terrain", str(path), "--out", str(tmp_path / "m.waypoints"), "--report", str(report),
                 "--altitude-frame", "terrain"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "terrain: hill.tif (EPSG:4326): home's ground 500.1 m AMSL" in out
    assert "home's given 480 m AMSL is replaced by the DEM's ground" in out
    assert "altitudes: frame 10 (GLOBAL_TERRAIN_ALT)" in out
    assert read_report(report).figures["ground_model"] == "dem hill.tif (EPSG:4326)"
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg}", "--user", f"{lat:.7f},{lon:.7f}",
                 "--out", str(tmp_path / "m.plan")])
    out, err = capsys.readouterr()
    assert code == 0 and "the ground is taken as flat at home's altitude (0 m AMSL)" in out
    assert "altitudes: frame 3 (GLOBAL_RELATIVE_ALT), metres above home" in out
    # Frame 10 is ArduPilot's; PX4 refuses it, and without a DEM there is no ground to measure from.
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg}", "--user", f"{lat:.7f},{lon:.7f}",
                 "--terrain", str(path), "--out", str(tmp_path / "x.plan"), "--altitude-frame", "terrain"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--altitude-frame terrain (frame 10) is flown by ArduPilot only" in err and "\n" not in err
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg}", "--user", f"{lat:.7f},{lon:.7f}",
                 "--out", str(tmp_path / "x.waypoints"), "--altitude-frame", "terrain"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "needs --terrain FILE" in err
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg}", "--user", f"{lat:.7f},{lon:.7f}",
                 "--terrain", str(tmp_path / "missing.tif")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "missing.tif does not exist" in err and not (tmp_path / "x.plan").exists()


@pytest.mark.parametrize("frame, autopilot", [("amsl", "px4"), ("terrain", "ardupilot")])
def test_plan_terrain_then_fly_it_on_the_built_in_vehicle_over_a_hill(tmp_path, capsys, frame, autopilot):
    """``plan --terrain`` to a mission in frame 0 (AMSL) or 10 (above terrain), flown on the
    built-in vehicle (frame 10 with the DEM given to the vehicle, as ``sim --terrain`` does);
    the log carries the ground and the heights follow the DEM."""
    from vehicle_support import HOME as SIM_HOME, fly_on_sim

    path = tmp_path / "hill.tif"
    hill_one = hill(base_m=SIM_HOME.alt_m, height_m=45.0, at=(170.0, 40.0), sigma_m=45.0)
    rise = hill(base_m=0.0, height_m=25.0, at=(320.0, 90.0), sigma_m=70.0)  # the user stands 25 m up

    def ground_fn(e, n):
        return hill_one(e, n) + rise(e, n)

    write_dem(path, SIM_HOME, ground_fn, half_size_m=(600.0, 500.0), pixel_m=10.0)
    ground = independent(path, SIM_HOME)
    assert ground.origin.alt_m == pytest.approx(SIM_HOME.alt_m, abs=0.05)
    import pymap3d

    lat, lon, _ = pymap3d.enu2geodetic(300.0, 80.0, 0.0, SIM_HOME.lat_deg, SIM_HOME.lon_deg, 0.0)
    mission_file, log, report = tmp_path / "m.plan", tmp_path / "f.csv", tmp_path / "r.json"
    home = f"{SIM_HOME.lat_deg},{SIM_HOME.lon_deg},{SIM_HOME.alt_m:g}"
    code = main(["plan", "--home", home, "--user", f"{lat:.7f},{lon:.7f}", "--terrain", str(path),
                 "--altitude", "40", "--out", str(mission_file), "--report", str(report),
                 "--altitude-frame", frame, "--autopilot", autopilot])
    assert code == 0, capsys.readouterr().err
    assert f"frame {'0' if frame == 'amsl' else '10'}" in capsys.readouterr().out
    planned = read_report(report).plan
    assert clearance_violation_m(planned.path_enu, ground, 5.0, 5.0) <= 1e-6
    config = {"autopilot": Autopilot(autopilot)}
    if frame == "terrain":
        config["terrain"] = load_dem(path)
    flown, out = fly_on_sim(capsys, mission_file, log, flight_timeout_s=90, **config)
    east, north, _ = pymap3d.geodetic2enu(flown["lat_deg"], flown["lon_deg"], 0.0, SIM_HOME.lat_deg, SIM_HOME.lon_deg, 0.0)
    under = ground(np.column_stack([east, north]))
    # The log's ground is the DEM's (through the plan's grid), its height above ground follows.
    assert np.max(np.abs(flown["ground_amsl_m"] - under)) < 1.0
    height = SIM_HOME.alt_m + flown["alt_rel_m"] - under
    assert np.allclose(flown["height_above_ground_m"], height, atol=1.0)
    # Airborne (beyond the take-off column) the vehicle stayed above the ground; it holds 40 m
    # above the user's ground (25 m above home's): the frame's altitudes were flown as meant.
    away = np.hypot(east, north) > 8.0
    assert away.any() and np.min(height[away]) > 2.0
    user_ground = float(ground(np.array([[300.0, 80.0]]))[0])
    assert user_ground - SIM_HOME.alt_m > 20.0
    assert SIM_HOME.alt_m + flown["alt_rel_m"][-1] - user_ground == pytest.approx(40.0, abs=2.0)
    assert flown["requirement_met"][-1] == 1.0
    # The live watch judged the terrain too (there are no buildings): its smallest clearance
    # is a height above the ground, no more than the log's lowest one away from take-off.
    watched = float(out.split("minimum clearance: ")[1].split(" m")[0])
    assert 2.5 < watched <= np.min(flown["height_above_ground_m"][away]) + 0.1


def test_the_plot_altitude_profile_shows_the_terrain(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from pso_mission import plot
    from pso_mission.report import Report

    path = tmp_path / "hill.tif"
    write_dem(path, HOME, hill(), pixel_m=20.0)
    planned = plan_mission(problem_over_terrain(problem(HOME, (500.0, 0.0)), load_dem(path)), seed=0,
                           mission=MissionOptions())
    report = Report.from_dict(json.loads(json.dumps(planned.report.to_dict())))
    fig = plot.report_figure(report)
    profile_axes = next(ax for ax in fig.axes if ax.get_title() == "altitude profile")
    terrain = [c for c in profile_axes.collections if c.get_label().startswith("terrain (hill.tif)")]
    assert len(terrain) == 1
    # The drawn terrain is the DEM's ground under the path (independently sampled), to a pixel's error.
    ground = independent(path, HOME)
    vertices = terrain[0].get_paths()[0].vertices
    highest_drawn = vertices[:, 1].max()
    flown = report.plan.path_enu
    dense_xy = np.vstack([np.linspace(a, b, 50)[:, :2] for a, b in zip(flown[:-1], flown[1:])])
    assert highest_drawn == pytest.approx(float(ground(dense_xy).max()) - ground.origin.alt_m, abs=1.5)
    import matplotlib.pyplot as plt

    plt.close(fig)


@pytest.mark.parametrize("serve", ["together", "sequential"])
def test_several_users_on_their_own_ground_one_hover_point_or_in_turn(tmp_path, serve):
    """#13 item 4: with a DEM, several users each stand on their own ground; the one serving
    altitude is --altitude above the highest user's ground; the path keeps clear of the
    terrain and every user gets the requirement from its own ground (all independently sampled)."""
    import pymap3d

    path = tmp_path / "hills.tif"
    first, rise = hill(height_m=70.0, at=(220.0, 0.0)), hill(base_m=0.0, height_m=30.0, at=(470.0, 90.0), sigma_m=60.0)
    write_dem(path, HOME, lambda e, n: first(e, n) + rise(e, n), pixel_m=10.0)
    ground = independent(path, HOME)
    positions = np.array([[460.0, 80.0], [480.0, -60.0]])
    argv = ["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg}", "--terrain", str(path), "--report", str(tmp_path / "r.json")]
    for e, n in positions:
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, HOME.lat_deg, HOME.lon_deg, 0.0)
        argv += ["--user", f"{lat:.7f},{lon:.7f}"]
    if serve == "sequential":
        argv += ["--serve", "sequential", "--hold-s", "5"]
    assert main(argv) == 0
    report = json.loads((tmp_path / "r.json").read_text())
    users_ground = ground(positions) - ground.origin.alt_m
    assert users_ground[0] > 25.0 > abs(users_ground[1])
    assert [u["position_enu"][2] for u in report["users"]] == pytest.approx(users_ground, abs=0.05)
    assert report["origin"]["alt_m"] == pytest.approx(ground.origin.alt_m, abs=0.01)
    uav = report["uavs"][0]
    flown = np.array(uav["path_enu"])
    assert clearance_violation_m(flown, ground, 5.0, 5.0) <= 1e-6
    if serve == "sequential":
        assert uav["altitude_m"] == pytest.approx(60.0 + users_ground.max(), abs=0.05)
    c = ch.preset("default")
    for service, (e, n), z_user in zip(sorted(uav["services"], key=lambda s: s["name"]), positions, users_ground):
        point = np.array(service["point_enu"])
        elevation = math.degrees(math.atan2(point[2] - z_user, math.hypot(point[0] - e, point[1] - n)))
        plos = min(c.b1 * max(elevation - c.zeta_deg, 0.0) ** c.b2, 1.0)  # docs/model.md §2
        assert plos >= 0.75 - 1e-6 and service["plos"] == pytest.approx(plos, abs=0.01)


@pytest.mark.parametrize("separation", ["layers", "time"])
def test_a_fleet_over_terrain_flies_each_tour_over_the_dem(tmp_path, separation):
    """#15 with #13: ``--uavs 2 --terrain``: each UAV's tour is planned over the DEM as the
    single-UAV ``--serve sequential --terrain`` is (users on their own ground, the altitude above
    the highest user's, every path clear of the terrain by the independent sampler), every user
    served by one UAV at the requirement from its own ground, one mission per UAV."""
    import pymap3d

    path = tmp_path / "hills.tif"
    first, rise = hill(height_m=70.0, at=(220.0, 0.0)), hill(base_m=0.0, height_m=30.0, at=(470.0, 90.0), sigma_m=60.0)
    write_dem(path, HOME, lambda e, n: first(e, n) + rise(e, n), pixel_m=10.0)
    ground = independent(path, HOME)
    positions = np.array([[460.0, 80.0], [480.0, -60.0], [150.0, -250.0], [-200.0, 150.0]])
    argv = ["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg}", "--terrain", str(path), "--uavs", "2", "--hold-s", "5",
            "--fleet-separation", separation, "--then", "rtl", "--out", str(tmp_path / "f.plan"),
            "--report", str(tmp_path / "r.json")]
    for e, n in positions:
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, HOME.lat_deg, HOME.lon_deg, 0.0)
        argv += ["--user", f"{lat:.7f},{lon:.7f}"]
    assert main(argv) == 0
    report = json.loads((tmp_path / "r.json").read_text())
    users_ground = ground(positions) - ground.origin.alt_m
    assert [u["position_enu"][2] for u in report["users"]] == pytest.approx(users_ground, abs=0.05)
    c = ch.preset("default")
    served = []
    assert len(report["uavs"]) == 2 and all(uav["services"] for uav in report["uavs"])
    for uav in report["uavs"]:
        flown = np.array(uav["path_enu"])
        assert clearance_violation_m(flown, ground, 5.0, 5.0) <= 1e-6
        assert uav["altitude_m"] >= 60.0 + users_ground.max() - 0.05
        for service in uav["services"]:
            i = int(service["name"][1:]) - 1
            point = np.array(service["point_enu"])
            (e, n), z_user = positions[i], users_ground[i]
            elevation = math.degrees(math.atan2(point[2] - z_user, math.hypot(point[0] - e, point[1] - n)))
            assert min(c.b1 * max(elevation - c.zeta_deg, 0.0) ** c.b2, 1.0) >= 0.75 - 1e-6  # docs/model.md §2
            served.append(service["name"])
    assert sorted(served) == ["u1", "u2", "u3", "u4"]
    assert (tmp_path / "f-uav1.plan").exists() and (tmp_path / "f-uav2.plan").exists()


def test_terrain_with_a_home_per_uav_is_refused_not_ignored(tmp_path, capsys):
    path = tmp_path / "hill.tif"
    write_dem(path, HOME, hill(), pixel_m=20.0)
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg}", "--user", "47.3980,8.5480",
                 "--user", "47.3985,8.5470", "--terrain", str(path), "--uavs", "2", "--hold-s", "5",
                 "--uav-home", f"{HOME.lat_deg},{HOME.lon_deg}", "--uav-home", "47.3980,8.5470"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--terrain flies a fleet from one home" in err and "\n" not in err


def ridge(base_m=500.0, height_m=100.0, x_m=250.0, sigma_m=40.0, half_length_m=None, end_sigma_m=20.0):
    """A north-south ridge at east ``x_m``; with ``half_length_m`` it ends (smoothly) that far
    north and south of the x axis, else it runs across the whole DEM."""
    def ground(e, n):
        across = np.exp(-((e - x_m) ** 2) / (2 * sigma_m**2))
        if half_length_m is not None:
            beyond = np.maximum(np.abs(n) - half_length_m, 0.0)
            across = across * np.exp(-(beyond**2) / (2 * end_sigma_m**2))
        return base_m + height_m * across
    return ground


def rasterio_height_above_m(path_enu, tif, origin: GeoPoint) -> np.ndarray:
    """Height of points along the flown path (after the take-off column) above rasterio's own
    ``sample`` of the file (nearest pixel), metres: a reader independent of ours and of scipy."""
    import pymap3d
    import rasterio
    from rasterio.crs import CRS
    from rasterio.warp import transform as warp

    from terrain_support import dense

    pts = dense(np.asarray(path_enu)[1:], 2.0)
    lat, lon, alt = pymap3d.enu2geodetic(pts[:, 0], pts[:, 1], pts[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m)
    with rasterio.open(tif) as ds:
        xs, ys = warp(CRS.from_epsg(4326), ds.crs, list(lon), list(lat))
        ground = np.array([v[0] for v in ds.sample(zip(xs, ys))], dtype=float)
    return np.asarray(alt) - ground


def independent_over_line_energy_j(over: PlanProblem, ground: IndependentGround, clearance_m: float) -> float:
    """The paper's energy of one way over: the straight ground track from the start to the
    nearest serving point, its altitude the taut (upper hull) profile over the sampled
    ground + clearance within ``clearance_m`` sideways; every value from the file."""
    from pso_mission.model.energy import batch_energy_j

    start, end = over.start, over.region
    b = np.array([over.user[0], over.user[1]])
    radius = end.radius_at(over.altitude_m)
    towards = (over.start[:2] - b) / np.linalg.norm(over.start[:2] - b)
    stop = b + towards * (radius - 1.0)
    s = np.linspace(0.0, 1.0, 2001)
    xy = over.start[:2] + s[:, None] * (stop - over.start[:2])
    a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    ring = np.vstack([[0.0, 0.0], clearance_m * np.column_stack([np.cos(a), np.sin(a)])])
    top = ground((xy[:, None, :] + ring[None]).reshape(-1, 2)).reshape(len(xy), -1).max(axis=1)
    top = top - ground.origin.alt_m + clearance_m
    total = float(np.linalg.norm(stop - over.start[:2]))
    pts = np.column_stack([s * total, top])
    pts = np.vstack([[0.0, start[2]], pts[1:-1], [total, over.altitude_m]])
    hull = []
    for p in pts:
        while len(hull) >= 2 and ((hull[-1][0] - hull[-2][0]) * (p[1] - hull[-2][1])
                                  - (hull[-1][1] - hull[-2][1]) * (p[0] - hull[-2][0])) >= 0:
            hull.pop()
        hull.append(p)
    hull = np.array(hull)
    path = np.column_stack([over.start[:2] + (hull[:, :1] / total) * (stop - over.start[:2]), hull[:, 1]])
    return float(batch_energy_j(path, over.energy))


def _energy_after_takeoff_j(over: PlanProblem, flown: np.ndarray) -> float:
    from pso_mission.model.energy import batch_energy_j

    return float(batch_energy_j(flown[1:], over.energy))


def _climb_deg(path: np.ndarray) -> np.ndarray:
    d = np.diff(path[1:], axis=0)  # after the vertical take-off
    return np.degrees(np.arctan2(np.abs(d[:, 2]), np.hypot(d[:, 0], d[:, 1])))


def test_a_ridge_higher_than_both_ends_is_climbed_over_within_the_climb_limit(tmp_path):
    """#13: a ridge across the whole area, 100 m high, between take-off (10 m) and the
    serving altitude (60 m above the user): the only way is over it."""
    path = tmp_path / "ridge.tif"
    write_dem(path, SOUTH_HOME, ridge(), half_size_m=(900.0, 900.0), pixel_m=10.0)
    ground = independent(path, SOUTH_HOME)
    over = problem_over_terrain(problem(SOUTH_HOME, (500.0, 30.0)), load_dem(path))
    planned = plan_mission(over, seed=0, mission=MissionOptions(autopilot="ardupilot"))
    flown = planned.plan.trajectory.path_enu
    assert clearance_violation_m(flown, ground, 5.0, 5.0) <= 1e-6
    assert np.min(rasterio_height_above_m(flown, path, over.origin)) >= 5.0 - 1e-6
    crest = float(ground(np.array([[250.0, 0.0]]))[0]) - ground.origin.alt_m
    assert flown[:, 2].max() >= crest + 5.0 - 1e-6 > over.altitude_m, "it climbs over the ridge"
    assert np.max(_climb_deg(flown)) <= 30.0 + 1e-6
    assert flown[-1, 2] == pytest.approx(over.altitude_m, abs=1e-6), "and descends to the serving altitude"
    assert planned.report.figures["plos_endpoint"] >= 0.75
    # No worse than the straight way over, built from the file alone, over the ground the
    # plan's cells may stand for (every DEM post within a cell and a pixel diagonal more).
    reach = 5.0 + math.sqrt(2) * (over.world.terrain.cell_m + 10.0)
    assert _energy_after_takeoff_j(over, flown) <= independent_over_line_energy_j(over, ground, reach) + 1e-6


def test_a_short_high_ridge_is_gone_round_when_that_costs_less(tmp_path):
    """A ridge 300 m high but only 160 m long across the way: round its end is cheaper
    than over its crest; the plan goes round and costs less than the way over."""
    path = tmp_path / "short.tif"
    write_dem(path, HOME, ridge(height_m=300.0, half_length_m=80.0), half_size_m=(900.0, 900.0), pixel_m=10.0)
    ground = independent(path, HOME)
    over = problem_over_terrain(problem(HOME, (500.0, 0.0)), load_dem(path))
    planned = plan_mission(over, seed=0, mission=MissionOptions(autopilot="px4"))
    flown = planned.plan.trajectory.path_enu
    assert clearance_violation_m(flown, ground, 5.0, 5.0) <= 1e-6
    assert np.min(rasterio_height_above_m(flown, path, over.origin)) >= 5.0 - 1e-6
    assert np.max(_climb_deg(flown)) <= 30.0 + 1e-6
    assert flown[:, 2].max() <= over.altitude_m + 1e-6, "round the ridge, not over it"
    assert _energy_after_takeoff_j(over, flown) < independent_over_line_energy_j(over, ground, 5.0)


def _grid(rng, nx=23, ny=17, cell_m=10.0) -> TerrainGrid:
    top = rng.uniform(0.0, 50.0, (nx, ny))
    return TerrainGrid((-100.0, -80.0), cell_m, top, np.zeros((nx + 1, ny + 1)), 0.0, (0.0, 0.0), 500.0)


def test_cell_crossings_are_the_cells_a_dense_sampling_of_each_segment_meets():
    rng = np.random.default_rng(5)
    grid = _grid(rng)
    a = rng.uniform([-100, -80], [130, 90], (200, 2))
    b = rng.uniform([-100, -80], [130, 90], (200, 2))
    b[:20, 0] = a[:20, 0]  # north-south legs
    b[20:30] = a[20:30]  # points
    seg, t0, t1, i, j = grid.crossings(a, b)
    for k in range(len(a)):
        t = np.linspace(0.0, 1.0, 4001)
        p = a[k] + t[:, None] * (b[k] - a[k])
        ci = np.clip(np.floor((p[:, 0] + 100.0) / 10.0).astype(int), 0, 22)
        cj = np.clip(np.floor((p[:, 1] + 80.0) / 10.0).astype(int), 0, 16)
        sampled = set(zip(ci.tolist(), cj.tolist()))
        mine = set(zip(i[seg == k].tolist(), j[seg == k].tolist()))
        # Every sampled cell is found; a found cell the sampling missed is crossed for under 1/4000.
        assert sampled <= mine
        lengths = {(ii, jj): v - u for ii, jj, u, v in zip(i[seg == k], j[seg == k], t0[seg == k], t1[seg == k])}
        assert all(lengths[c] < 1.0 / 4000 for c in mine - sampled)
        # The pieces tile [0, 1] in order.
        pieces = np.sort(np.column_stack([t0[seg == k], t1[seg == k]]), axis=0)
        assert pieces[0, 0] == 0.0 and pieces[-1, 1] == 1.0
        assert np.allclose(pieces[1:, 0], pieces[:-1, 1])


def test_blocking_boxes_cover_exactly_the_cells_above_the_level_and_tops_are_a_max_filter():
    from shapely.geometry import box
    from shapely.ops import unary_union

    rng = np.random.default_rng(8)
    grid = _grid(rng)
    level = 35.0
    boxes, tops = grid.blocking_boxes(grid.top_m, level)
    i, j = np.nonzero(grid.top_m > level)
    cells = unary_union([box(-100 + a * 10.0, -80 + b * 10.0, -90 + a * 10.0, -70 + b * 10.0) for a, b in zip(i, j)])
    union = unary_union([box(*row) for row in boxes])
    assert union.symmetric_difference(cells).area < 1e-6
    assert sum(box(*row).area for row in boxes) == pytest.approx(cells.area)  # no overlaps
    assert len(boxes) < len(i)
    # Each box's top is its highest cell.
    for row, top in zip(boxes, tops):
        inside = [grid.top_m[a, b] for a, b in zip(i, j) if box(*row).contains(box(-100 + a * 10.0, -80 + b * 10.0,
                                                                                     -90 + a * 10.0, -70 + b * 10.0))]
        assert top == pytest.approx(max(inside))
    # The clearance-inflated tops: the highest cell within ceil(h / cell) cells, plus the vertical.
    blocking = grid.blocking_top_m(12.0, 5.0)
    k = 2
    for a in range(grid.top_m.shape[0]):
        for b in range(grid.top_m.shape[1]):
            near = grid.top_m[max(a - k, 0): a + k + 1, max(b - k, 0): b + k + 1].max()
            assert blocking[a, b] == pytest.approx(near + 5.0)


def test_the_clearance_watch_judges_the_height_above_the_plans_ground(tmp_path):
    """#13: the live watch judges each position against the DEM the plan carries, not only the buildings."""
    from scipy.interpolate import RegularGridInterpolator

    from pso_mission.vehicle.clearance_watch import TERRAIN, ClearanceWatch

    path = tmp_path / "hill.tif"
    write_dem(path, HOME, hill(), pixel_m=10.0)
    over = problem_over_terrain(problem(HOME, (500.0, 0.0)), load_dem(path))
    terrain = over.world.terrain
    watch = ClearanceWatch(over.world, over.origin)
    assert watch.margin_m == (2.5, 2.5)
    # The plan's ground, bilinear between its cell corners, by scipy's own interpolator.
    (x0, x1), (y0, y1) = terrain.bounds_m
    nx, ny = terrain.top_m.shape
    surface = RegularGridInterpolator((np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)), terrain.ground_m)
    ring = np.vstack([[0.0, 0.0], 2.5 * np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 64, endpoint=False)),
                                                         np.sin(np.linspace(0, 2 * np.pi, 64, endpoint=False))])])
    rng = np.random.default_rng(2)
    for xy in rng.uniform([100.0, -150.0], [400.0, 150.0], (40, 2)):
        ground = float(surface(xy + ring).max())
        for height in (1.0, 2.4, 2.6, 30.0):
            reading = watch.judge_enu(np.array([xy[0], xy[1], ground + height]))
            assert reading.obstacle == TERRAIN and reading.source == "the terrain"
            assert reading.clearance_m == pytest.approx(height, abs=0.05)  # 16 directions on the ring
            assert reading.too_close is (height < 2.5)
    # The take-off column starts on the ground; a building still counts beside the terrain.
    assert not watch.judge_enu(np.array([0.0, 0.0, 0.5])).too_close
    summit = float(terrain.ground_at(np.array([[250.0, 0.0]]))[0])
    with_building = problem_over_terrain(problem(HOME, (500.0, 0.0), obstacles=[rectangle((250.0, 60.0), (10, 10), 20.0)]),
                                         load_dem(path))
    watch = ClearanceWatch(with_building.world, with_building.origin)
    base = with_building.world.obstacles[0].base_m
    reading = watch.judge_enu(np.array([250.0, 60.0, base + 21.0]))
    assert reading.obstacle == 0 and reading.too_close and reading.clearance_m == pytest.approx(1.0, abs=1e-6)
    assert not watch.judge_enu(np.array([250.0, 0.0, summit + 10.0])).too_close


def test_the_built_in_vehicle_reads_each_items_altitude_in_its_frame(tmp_path):
    """Frame 0 against home's AMSL altitude, frame 10 over the DEM given to the vehicle (its
    ground independently sampled), frame 3 relative; frame 10 without terrain data: ArduPilot's
    terrain failsafe returns the vehicle home instead of flying it at a made-up height."""
    from dataclasses import replace as _replace

    from pso_mission.mavlink.mission import MavCmd as Cmd, deg_to_e7
    from pso_mission.sim import physics
    from pso_mission.sim.config import SimConfig
    from vehicle_support import HOME as SIM_HOME

    path = tmp_path / "hill.tif"
    write_dem(path, SIM_HOME, hill(base_m=SIM_HOME.alt_m, height_m=45.0, at=(170.0, 40.0), sigma_m=45.0),
              half_size_m=(600.0, 500.0), pixel_m=10.0)
    ground = independent(path, SIM_HOME)
    import pymap3d

    lat, lon, _ = pymap3d.enu2geodetic(170.0, 40.0, 0.0, SIM_HOME.lat_deg, SIM_HOME.lon_deg, 0.0)
    cfg = SimConfig(home=SIM_HOME, autopilot=Autopilot.ARDUPILOT, terrain=load_dem(path))

    def item(frame, z):
        return physics.StoredItem(1, frame, int(Cmd.NAV_WAYPOINT), 0, 1, 0, 0, 0, 0,
                                  deg_to_e7(float(lat)), deg_to_e7(float(lon)), z, 0)

    crest = float(ground(np.array([[170.0, 40.0]]))[0])
    e7 = (deg_to_e7(float(lat)) / 1e7, deg_to_e7(float(lon)) / 1e7)
    assert physics.item_alt_rel_m(cfg, item(3, 30.0), *e7) == 30.0
    assert physics.item_alt_rel_m(cfg, item(0, SIM_HOME.alt_m + 70.0), *e7) == pytest.approx(70.0)
    assert physics.item_alt_rel_m(cfg, item(10, 20.0), *e7) == pytest.approx(crest + 20.0 - SIM_HOME.alt_m, abs=0.01)
    # No terrain data: the mission's terrain item is not flown; the vehicle returns home.
    bare = _replace(cfg, terrain=None)
    away_lat, away_lon, _ = pymap3d.enu2geodetic(60.0, 0.0, 0.0, SIM_HOME.lat_deg, SIM_HOME.lon_deg, 0.0)
    s = physics.SimState(float(away_lat), float(away_lon), 20.0, armed=True, in_air=True, mode=physics.MODE_MISSION)
    s.mission = [physics.StoredItem(0, 0, int(Cmd.NAV_WAYPOINT), 1, 1, 0, 0, 0, 0, 0, 0, SIM_HOME.alt_m, 0), item(10, 20.0)]
    s.current_seq = 1
    physics.step(s, bare, 0.1)
    assert s.mode == physics.MODE_RTL


def test_sim_terrain_takes_homes_altitude_from_the_dem_or_refuses_a_home_off_its_ground(tmp_path, capsys):
    from vehicle_support import HOME as SIM_HOME

    path = tmp_path / "hill.tif"
    write_dem(path, SIM_HOME, hill(base_m=SIM_HOME.alt_m + 30.0), pixel_m=10.0)
    code = main(["sim", "--home", f"{SIM_HOME.lat_deg},{SIM_HOME.lon_deg},{SIM_HOME.alt_m:g}", "--terrain", str(path),
                 "--duration", "0.1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "the DEM's ground at home is" in err and f"not home's {SIM_HOME.alt_m:g} m" in err
    assert "\n" not in err
    code = main(["sim", "--home", f"{SIM_HOME.lat_deg},{SIM_HOME.lon_deg}", "--terrain", str(path), "--duration", "0.5",
                 "--connect", "udpout://127.0.0.1:9"])
    out = capsys.readouterr().out
    at_home = float(IndependentGround(path, SIM_HOME)(np.zeros((1, 2)))[0])
    assert code == 0 and f"({round(at_home, 2):g} m AMSL, terrain hill.tif)" in out
