"""Coordinates as people type them (#13 item 1): ``--home -35.36,149.16`` with a space.

Every ``LAT,LON[,ALT]`` and ``X,Y,Z`` option of every command is found by its metavar,
so an option added later is covered too; real plans around ArduPilot's default SITL
home (Australia), west of Greenwich and across the antimeridian are checked with the
independent shapely judge.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pymap3d
import pytest

from independent import collisions
from pso_mission.cli import build_parser, main
from pso_mission.planning.contract import Plan
from pso_mission.model.geojson import load_obstacles
from pso_mission.model.geodesy import GeoPoint
from pso_mission.model.world import Clearance, World

COORDINATE_METAVARS = ("LAT,LON", "X,Y,Z")


def _coordinate_options():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    found = []
    for name, command in sub.choices.items():
        for action in command._actions:
            if action.option_strings and any(m in str(action.metavar or "") for m in COORDINATE_METAVARS):
                found.append((name, action.option_strings[-1], str(action.metavar)))
    return found, sub.choices


OPTIONS, COMMANDS = _coordinate_options()


def test_the_coordinate_options_are_found():
    names = {(c, o) for c, o, _ in OPTIONS}
    assert {("plan", "--home"), ("plan", "--user"), ("sim", "--home"), ("fly", "--user"), ("link", "--at")} <= names


def _value(metavar: str) -> str:
    if "X,Y,Z" in metavar:
        return "-100,-50.5,60"
    return "-35.363261,-149.165230,584" if "ALT" in metavar else "-35.363261,-149.165230"


@pytest.mark.parametrize("command,option,metavar", OPTIONS)
def test_every_coordinate_option_takes_a_negative_value_after_a_space(command, option, metavar):
    parser = COMMANDS[command]
    argv = [command]
    for action in parser._actions:  # fill what the command requires, besides the option under test
        if not action.option_strings and action.dest != "help":
            argv.append("m.plan")
        elif action.required and option not in action.option_strings:
            argv += [action.option_strings[0], "paper-1"]
    value = _value(metavar)
    args = build_parser().parse_args(argv + [option, value])
    action = next(a for a in parser._actions if option in a.option_strings)
    # A repeatable option (plan --user, --uav-home) collects its values in a list.
    expected = [value] if isinstance(action, argparse._AppendAction) else value
    assert getattr(args, action.dest) == expected


def test_dashes_that_are_options_stay_options(capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["plan", "--home", "--user", "1,2"])
    assert info.value.code == 2 and "expected one argument" in capsys.readouterr().err
    assert build_parser().parse_args(["link", "--scenario", "paper-1", "--at=-1,2,3"]).at == "-1,2,3"


def _building(home: GeoPoint, centre_enu, half_m: float, height_m: float) -> dict:
    cx, cy = centre_enu
    ring = [(cx - half_m, cy - half_m), (cx + half_m, cy - half_m), (cx + half_m, cy + half_m), (cx - half_m, cy + half_m)]
    positions = []
    for x, y in ring + ring[:1]:
        lat, lon, _ = pymap3d.enu2geodetic(x, y, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
        lon = (float(lon) + 180.0) % 360.0 - 180.0
        positions.append([round(lon, 9), round(float(lat), 9)])
    return {"type": "Feature", "properties": {"name": "block", "height": height_m},
            "geometry": {"type": "Polygon", "coordinates": [positions]}}


PLACES = {
    # ArduPilot's default SITL home (CMAC, Canberra): south and east.
    "ardupilot-sitl": GeoPoint(-35.363261, 149.165230, 584.0),
    # West of Greenwich, north: Cape Canaveral; south and west: Rio de Janeiro.
    "west-north": GeoPoint(28.396837, -80.605659, 3.0),
    "west-south": GeoPoint(-22.951916, -43.210487, 10.0),
    # A few hundred metres east of the antimeridian (Fiji, Taveuni), the user across it.
    "antimeridian": GeoPoint(-16.80, 179.998, 5.0),
}


@pytest.mark.parametrize("place", sorted(PLACES))
def test_plan_anywhere_with_negative_coordinates_typed_after_a_space(place, capsys, tmp_path):
    home = PLACES[place]
    user_enu = (420.0, 330.0) if place == "antimeridian" else (330.0, -300.0)  # antimeridian: user at 179.9W
    lat, lon, _ = pymap3d.enu2geodetic(*user_enu, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
    lon = (float(lon) + 180.0) % 360.0 - 180.0
    user_arg = f"{float(lat):.7f},{lon:.7f}"
    mid = (user_enu[0] / 2, user_enu[1] / 2)
    geojson = tmp_path / "block.geojson"
    geojson.write_text(json.dumps({"type": "FeatureCollection", "features": [_building(home, mid, 40.0, 90.0)]}))
    report = tmp_path / "r.json"
    argv = ["plan", "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_m:g}", "--user", user_arg,
            "--obstacles", str(geojson), "--out", str(tmp_path / "m.plan"), "--report", str(report)]
    assert any(a.startswith("-") and a[1].isdigit() for a in argv) or place == "west-north"
    if place == "antimeridian":
        assert lon < 0 < home.lon_deg  # the flight crosses 180 degrees, and so does the block
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    plan = Plan.from_dict(json.loads(report.read_text())["plan"])
    path = plan.path_enu
    # The user as typed, located independently (pymap3d straight from the typed numbers).
    e, n, _ = pymap3d.geodetic2enu(float(lat), lon, home.alt_m, home.lat_deg, home.lon_deg, home.alt_m)
    assert np.allclose(plan.problem.user_enu[:2], [e, n], atol=0.05)
    assert np.allclose(plan.problem.user_enu[:2], user_enu, atol=0.05)
    world = World.of(load_obstacles(geojson, home), Clearance(5, 5))
    assert len(world.obstacles) == 1
    assert collisions(world, path) == []
    assert collisions(World.of(world.obstacles), path[[1, -1]]) != []  # the straight line would hit the block
