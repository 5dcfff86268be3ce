"""plan with several users through main(argv): together, sequential, a fleet; users files;
bad input as one line with exit 2, no common point with exit 3. Every flown path is
checked by tests/independent.py."""

import json

import numpy as np
import pytest

from pso_mission.cli import main
from pso_mission.mavlink.files import read_mission
from pso_mission.mavlink.mission import MavCmd
from pso_mission.model.geodesy import GeoPoint
from pso_mission.multi.users import read_users, users_from_records
from pso_mission.model.world import Clearance, World

from independent import collisions

HOME = "47.397742,8.545594,488"
USERS = ["47.4008448,8.5499654", "47.4012,8.5504", "47.4002,8.5492"]
CITY = "missions/city/city.geojson"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _world(report):
    from pso_mission.planning.contract import obstacle_from_dict

    obstacles = tuple(obstacle_from_dict(o) for o in report["obstacles"])
    c = report["clearance_m"]
    return World(obstacles, Clearance(c["horizontal"], c["vertical"]))


def _users_args():
    return [a for u in USERS for a in ("--user", u)]


def test_together_finds_an_altitude_and_writes_one_hold(capsys, tmp_path):
    out_plan, report = tmp_path / "m.plan", tmp_path / "r.json"
    code, out, err = run(capsys, "plan", "--home", HOME, *_users_args(), "--obstacles", CITY, "--hold-s", "10",
                         "--then", "rtl", "--out", str(out_plan), "--report", str(report))
    assert code == 0, err
    assert "no point at 60 m serves all 3 users" in out and "at " in out
    data = json.loads(report.read_text())
    assert data["mode"] == "together"
    services = data["services"]
    assert all(s["plos"] >= 0.75 for s in services)
    path = np.array(data["uavs"][0]["path_enu"])
    assert collisions(_world(data), path) == []
    mission = read_mission(out_plan)
    holds = [i for i in mission.items if i.command == MavCmd.NAV_LOITER_TIME]
    assert len(holds) == 1 and holds[0].param1 == 10.0
    assert mission.items[-1].command == MavCmd.NAV_RETURN_TO_LAUNCH


def test_sequential_from_a_csv_one_hold_per_user(capsys, tmp_path):
    users = tmp_path / "users.csv"
    users.write_text("name,lat,lon,min_plos,weight,hold_s\nA,47.4008448,8.5499654,,1,\nB,47.4012,8.5504,0.8,2,\n"
                     "C,47.4002,8.5492,,,5\n")
    out_plan, report = tmp_path / "m.waypoints", tmp_path / "r.json"
    code, out, err = run(capsys, "plan", "--home", HOME, "--users", str(users), "--obstacles", CITY, "--serve", "sequential",
                         "--hold-s", "10", "--then", "land", "--out", str(out_plan), "--report", str(report))
    assert code == 0, err
    data = json.loads(report.read_text())
    uav = data["uavs"][0]
    by_name = {s["name"]: s for s in uav["services"]}
    assert sorted(by_name) == ["A", "B", "C"]
    assert by_name["A"]["hold_s"] == 10 and by_name["B"]["hold_s"] == 20 and by_name["C"]["hold_s"] == 5
    assert by_name["B"]["plos"] >= 0.8 and by_name["A"]["plos"] >= 0.75
    assert collisions(_world(data), np.array(uav["path_enu"])) == []
    mission = read_mission(out_plan)
    holds = [i for i in mission.items if i.command == MavCmd.NAV_LOITER_TIME]
    assert sorted(h.param1 for h in holds) == [5.0, 10.0, 20.0]
    assert mission.items[-1].command == MavCmd.NAV_LAND
    for name in ("A", "B", "C"):
        assert name in out


def test_fleet_writes_one_mission_per_uav(capsys, tmp_path):
    out_plan, report = tmp_path / "f.plan", tmp_path / "r.json"
    code, out, err = run(capsys, "plan", "--home", HOME, *_users_args(), "--user", "47.3990,8.5440", "--obstacles", CITY,
                         "--uavs", "2", "--hold-s", "5", "--then", "rtl", "--out", str(out_plan), "--report", str(report))
    assert code == 0, err
    data = json.loads(report.read_text())
    assert data["mode"] == "fleet" and len(data["uavs"]) == 2
    assert data["lower_bound_s"] <= data["makespan_s"] and data["min_separation_m"] >= 10.0
    world = _world(data)
    files = sorted(tmp_path.glob("f-uav*.plan"))
    assert [f.name for f in files] == ["f-uav1.plan", "f-uav2.plan"]
    served = []
    for uav, f in zip(data["uavs"], files):
        assert collisions(world, np.array(uav["path_enu"])) == []
        served += uav["order"]
        mission = read_mission(f)
        assert sum(i.command == MavCmd.NAV_LOITER_TIME for i in mission.items) == len(uav["order"])
    assert sorted(served) == ["u1", "u2", "u3", "u4"]


@pytest.mark.parametrize("argv,message", [
    (["--users", "missing.csv"], "cannot read users file"),
    (["--serve", "sequential", "--user", USERS[0], "--user", USERS[1]], "--hold-s"),
    (["--uavs", "0", "--user", USERS[0]], "--uavs 0"),
    (["--user", USERS[0], "--user", USERS[1], "--altitude-range", "50"], "--altitude-range"),
    (["--user", USERS[0], "--user", USERS[0] + ",3"], "--user"),
])
def test_bad_input_is_one_line_exit_2(capsys, argv, message):
    code, out, err = run(capsys, "plan", "--home", HOME, *argv)
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


def test_no_common_point_anywhere_is_exit_3_and_suggests_a_tour(capsys):
    code, out, err = run(capsys, "plan", "--home", HOME, "--user", USERS[0], "--user", "47.41,8.56", "--out", "-")
    assert code == 3
    assert "--serve sequential" in err
    # said once, on the error line (it was printed as progress too), and nothing written
    assert (out + err).count("serves all 2 users") == 1 and err.strip().splitlines()[-1].startswith("pso-mission: error: no point")
    assert "<mission" not in out and "fileType" not in out


@pytest.mark.parametrize("text,message", [
    ("lat,lon,colour\n1,2,red\n", "unknown column"),
    ("lat,lon\n91,2\n", "latitude"),
    ("lat,lon,weight\n1,2,-1\n", "weight"),
    ("lat,lon,min_plos,min_rate_mbps\n1,2,0.8,3\n", "at most one"),
    ("name,lon\nA,2\n", "lat and lon"),
    ("lat,lon\n", "no users"),
])
def test_users_file_errors(tmp_path, text, message):
    from pso_mission.errors import InputError

    path = tmp_path / "u.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_users(path)


def test_users_csv_and_geojson_agree(tmp_path):
    csv_path = tmp_path / "u.csv"
    csv_path.write_text("name,lat_deg,lon_deg,min_rate_mbps,weight\nA,-35.36,149.16,12.5,2\nB,-35.361,149.17,,\n")
    geo_path = tmp_path / "u.geojson"
    geo_path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [149.16, -35.36]},
         "properties": {"name": "A", "min_rate_mbps": 12.5, "weight": 2}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [149.17, -35.361]}, "properties": {"name": "B"}},
    ]}))
    a, b = read_users(csv_path), read_users(geo_path)
    assert a == b
    origin = GeoPoint(-35.363261, 149.165230, 584.0)
    users = users_from_records(a, origin)
    assert users[0].requirement.value == 12.5 and users[0].weight == 2.0 and users[1].requirement is None
    # Southern hemisphere, east of the origin: x > 0 for B, y > 0 for both.
    assert users[1].position_enu[0] > 0 and users[0].position_enu[1] > 0
    from pso_mission.multi.users import GroundUser

    assert GroundUser.from_dict(users[0].to_dict()) == users[0]


def test_plot_of_a_fleet_report(capsys, tmp_path):
    pytest.importorskip("matplotlib")
    report = tmp_path / "r.json"
    code, _, err = run(capsys, "plan", "--home", HOME, *_users_args(), "--uavs", "2", "--hold-s", "5",
                       "--report", str(report))
    assert code == 0, err
    figure = tmp_path / "r.png"
    code, out, err = run(capsys, "plot", str(report), "--out", str(figure))
    assert code == 0, err
    assert figure.stat().st_size > 10_000 and "figure written" in out


def test_tour_figure_has_a_colour_and_a_legend_entry_per_user_and_flight_legend_fits(tmp_path, capsys):
    """The rate panel of a tour: one colour per user and every user in its legend; the flight
    figure's legend lies inside the saved figure (it used to be cut off)."""
    pytest.importorskip("matplotlib")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from pso_mission.multi.figures import flight_users_figure, tour_figure

    report = tmp_path / "r.json"
    lat, lon, _ = (float(v) for v in HOME.split(","))
    users = [a for k in range(4) for a in ("--user", f"{lat + 1.5e-3 * np.cos(k * 1.6)},{lon + 2.2e-3 * np.sin(k * 1.6)}")]
    assert main(["plan", "--home", HOME, *users, "--serve", "sequential", "--hold-s", "5",
                 "--report", str(report)]) == 0
    capsys.readouterr()
    data = json.loads(report.read_text())
    fig = tour_figure(data)
    rate_ax = fig.axes[1]
    from matplotlib.colors import to_rgba

    colours = {tuple(np.round(to_rgba(line.get_color()), 3)) for line in rate_ax.get_lines()
               if line.get_label() in {u["name"] for u in data["users"]}}
    assert len(colours) == 4
    legend = rate_ax.get_legend()
    assert legend is not None and sorted(t.get_text() for t in legend.get_texts()) == ["u1", "u2", "u3", "u4"]
    # A flight along the planned path (sampled), as a log would have it: the legend must fit in the figure.
    path = np.asarray(data["uavs"][0]["path_enu"])
    from pso_mission.model.geodesy import enu_to_geodetic

    dense = np.vstack([np.linspace(a, b, 20) for a, b in zip(path[:-1], path[1:])])
    geo = enu_to_geodetic(dense, GeoPoint(**data["origin"]))
    columns = {"time_s": np.arange(len(dense), dtype=float), "lat_deg": geo[:, 0], "lon_deg": geo[:, 1],
               "alt_rel_m": dense[:, 2]}
    flight = flight_users_figure(columns, data)
    canvas = FigureCanvasAgg(flight)
    canvas.draw()
    box = flight.bbox
    legends = flight.legends + [ax.get_legend() for ax in flight.axes if ax.get_legend() is not None]
    assert legends
    for leg in legends:
        extent = leg.get_window_extent(canvas.get_renderer())
        assert extent.x0 >= box.x0 - 1 and extent.x1 <= box.x1 + 1 and extent.y0 >= box.y0 - 1 and extent.y1 <= box.y1 + 1

