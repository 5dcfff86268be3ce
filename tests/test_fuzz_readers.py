"""Property tests: every reader answers arbitrary input with our own errors only."""

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from pso_mission.errors import PsoMissionError
from pso_mission.mavlink.files import mission_from_plan_dict, mission_from_waypoints_text, read_mission
from pso_mission.model.geojson import load_obstacles, obstacles_from_geojson
from pso_mission.model.geodesy import GeoPoint

from strategies import json_values, mutated

ROOT = Path(__file__).resolve().parent.parent
CITY = ROOT / "missions" / "city"
ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)
PLAN = json.loads((CITY / "city-px4.plan").read_text())
WAYPOINTS = (CITY / "city-ardupilot.waypoints").read_text()
GEOJSON = json.loads((CITY / "city.geojson").read_text())
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def only_our_errors(fn, *args):
    try:
        fn(*args)
    except PsoMissionError as exc:
        message = str(exc)
        assert message and "\n" not in message


@FUZZ
@given(data=mutated(PLAN))
def test_plan_reader_mutated(data):
    only_our_errors(mission_from_plan_dict, data)


@FUZZ
@given(data=json_values)
def test_plan_reader_arbitrary_json(data):
    only_our_errors(mission_from_plan_dict, data)


@FUZZ
@given(cut=st.integers(0, len(WAYPOINTS)), junk=st.text(max_size=30), where=st.integers(0, len(WAYPOINTS)))
def test_waypoints_reader_truncated_and_spliced(cut, junk, where):
    text = WAYPOINTS[:cut]
    text = text[:where] + junk + text[where:]
    only_our_errors(mission_from_waypoints_text, text)


@FUZZ
@given(data=mutated(GEOJSON))
def test_geojson_reader_mutated(data):
    only_our_errors(obstacles_from_geojson, data, ORIGIN)


@FUZZ
@given(raw=st.binary(max_size=300), suffix=st.sampled_from([".plan", ".waypoints", ".geojson"]))
def test_file_readers_on_arbitrary_bytes(tmp_path_factory, raw, suffix):
    path = tmp_path_factory.mktemp("fuzz") / f"f{suffix}"
    path.write_bytes(raw)
    if suffix == ".geojson":
        only_our_errors(load_obstacles, path, ORIGIN)
    else:
        only_our_errors(read_mission, path)
