"""Bad input through the CLI: one line naming the problem, exit 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pso_mission.cli import main

HOME = "47.397742,8.545594,488"
USER = "47.4008448,8.5499654"
CITY = Path(__file__).resolve().parent.parent / "missions" / "city"


def run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def feature(coords, **props):
    return {"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [coords]}}


SQUARE = [[8.5460, 47.3980], [8.5462, 47.3980], [8.5462, 47.3982], [8.5460, 47.3982], [8.5460, 47.3980]]
BOWTIE = [[8.5460, 47.3980], [8.5462, 47.3982], [8.5462, 47.3980], [8.5460, 47.3982], [8.5460, 47.3980]]
GEOJSON_CASES = {
    "empty": ("", "empty"),
    "malformed": ("{\"type\": \"FeatureCollection\", \"features\": [", "JSON"),
    "negative-height": (json.dumps({"type": "FeatureCollection", "features": [feature(SQUARE, height=-4)]}), "height"),
    "text-height": (json.dumps({"type": "FeatureCollection", "features": [feature(SQUARE, height="tall")]}), "height"),
    "self-intersecting": (json.dumps({"type": "FeatureCollection", "features": [feature(BOWTIE, height=10)]}), "self-intersect"),
    "nan": (json.dumps({"type": "FeatureCollection", "features": [feature([[float("nan"), 47.398]] + SQUARE[1:], height=10)]}), "NaN"),
    "duplicate": (json.dumps({"type": "FeatureCollection", "features": [feature(SQUARE[:2] + SQUARE[1:], height=10)]}), "repeat"),
}


@pytest.mark.parametrize("case", sorted(GEOJSON_CASES))
def test_bad_obstacle_files(capsys, tmp_path, case):
    text, needle = GEOJSON_CASES[case]
    path = tmp_path / "o.geojson"
    path.write_text(text)
    out_file = tmp_path / "m.plan"
    code, _, err = run(capsys, ["plan", "--home", HOME, "--user", USER, "--obstacles", str(path), "--out", str(out_file)])
    assert code == 2, err
    assert needle.lower() in err.lower(), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out_file.exists()


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["plan", "--home", "91,8.5", "--user", USER], "latitude"),
        (["plan", "--home", "8.5,200", "--user", USER], "longitude"),
        (["plan", "--home", "abc,def", "--user", USER], "LAT,LON"),
        (["plan", "--home", HOME, "--user", "47.4,nan"], "not a number"),
        (["plan", "--home", HOME, "--user", USER, "--altitude", "-5"], "positive"),
        (["plan", "--home", HOME, "--user", USER, "--altitude", "39000"], "above 10000 m"),
        (["plan", "--home", HOME, "--user", USER, "--min-plos", "0.99"], "relax the requirement"),
        (["plan", "--home", HOME, "--user", USER, "--min-plos", "0.8", "--min-rate-mbps", "5"], "not allowed"),
        (["plan", "--scenario", "paper-4"], "unknown scenario"),
        (["plan", "--home", HOME, "--user", USER, "--out", "/nonexistent-dir/m.plan"], "does not exist"),
        (["plan", "--home", HOME, "--user", USER, "--planner", "astar"], "unknown planner"),
    ],
)
def test_bad_values(capsys, argv, needle):
    code, _, err = run(capsys, argv)
    assert code in (2, 3), err
    assert needle in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    "name,text,needle",
    [
        ("bad.plan", "{\"fileType\": \"Plan\"", "JSON"),
        ("old.plan", json.dumps({"fileType": "Plan", "version": 2, "groundStation": "x", "mission": {}, "geoFence": {}, "rallyPoints": {}}), "version"),
        ("nofence.plan", None, "geoFence"),
        ("cut.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39", "line"),
        ("wrong.waypoints", "QGC WPL 100\n", "QGC WPL 110"),
    ],
)
def test_bad_mission_files_for_upload(capsys, tmp_path, name, text, needle):
    path = tmp_path / name
    if text is None:
        plan = json.loads((CITY / "city-px4.plan").read_text())
        del plan["geoFence"]
        text = json.dumps(plan)
    path.write_text(text)
    code, _, err = run(capsys, ["upload", str(path), "--connect", "udpin://127.0.0.1:9", "--connect-timeout", "0.5"])
    assert code == 2, err
    assert needle in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_failed_run_keeps_the_good_file(capsys, tmp_path):
    out_file = tmp_path / "m.plan"
    assert run(capsys, ["plan", "--home", HOME, "--user", USER, "--out", str(out_file)])[0] == 0
    good = out_file.read_bytes()
    code, _, _ = run(capsys, ["plan", "--home", HOME, "--user", USER, "--min-plos", "0.99", "--out", str(out_file)])
    assert code == 3
    assert out_file.read_bytes() == good
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan"]


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["plan", "--home", "-35.3,", "149.1", "--user", "-35.30,149.11"], "write -35.3,149.1 without spaces"),
        (["plan", "--home", "-35.3", ",149.1", "--user", "-35.30,149.11"], "write -35.3,149.1 without spaces"),
        (["plan", "--home=-35.3,", "149.1", "--user", "-35.30,149.11"], "write -35.3,149.1 without spaces"),
        (["plan", "--home", "47.397742,", "8.545594", "--user", USER], "write 47.397742,8.545594 without spaces"),
        (["plan", "--home", HOME, "--user", "-35.30,", "149.11"], "--user got '-35.30,'"),
        (["plan", "--home", "-35.3,149.1,nan", "--user", "-35.30,149.11"], "--home altitude 'nan' is not a number"),
        (["plan", "--home", "-35.3,abc", "--user", "-35.30,149.11"], "--home '-35.3,abc' is not LAT,LON"),
        (["link", "--scenario", "paper-1", "--at", "-100,", "50,", "60"], "write -100,50,60 without spaces"),
        (["link", "--scenario", "paper-1", "--at", "-100", ",50", ",60"], "write -100,50,60 without spaces"),
        (["link", "--scenario", "paper-1", "--at", "-inf,0,60"], "--at '-inf,0,60' is not X,Y,Z"),
    ],
)
def test_a_split_or_odd_coordinate_is_named_with_its_fix(capsys, tmp_path, argv, needle):
    """Typed as a person would (a space after the comma, a southern latitude): not argparse's "expected one argument"."""
    out_file = tmp_path / "m.plan"
    if argv[0] == "plan":
        argv = [*argv, "--out", str(out_file)]
    code, out, err = run(capsys, argv)
    assert code == 2, err
    assert needle in err and "expected one argument" not in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and not out
    assert not out_file.exists()


def test_a_negative_coordinate_without_spaces_still_plans(capsys, tmp_path):
    code, _, err = run(capsys, ["plan", "--home", "-35.3632621,149.1652374,584", "--user", "-35.3605,149.1680",
                                "--out", str(tmp_path / "m.plan")])
    assert code == 0, err


def test_a_scenario_user_outside_its_area_is_bad_input(capsys, tmp_path):
    from pso_mission.planning.scenario import scenario_names

    data = json.loads(scenario_names()["paper-1"].read_text())
    (x0, x1), _ = data["area_m"]
    data["user_enu"] = [x1 + 500.0, data["user_enu"][1], 0.0]
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data))
    report = tmp_path / "r.json"
    code, out, err = run(capsys, ["plan", "--scenario", str(path), "--report", str(report)])
    assert code == 2, err
    assert "user_enu" in err and "outside the planning area" in err and "widen area_m" in err
    assert len(err.strip().splitlines()) == 1 and not report.exists()
