import json

import pytest
from hypothesis import given, settings, strategies as st

from pso_mission.errors import FileFormatError, InputError, PsoMissionError
from pso_mission.planning.scenario import load_scenario, scenario_from_dict, scenario_names, scenario_to_dict
from pso_mission.model.world import Cylinder

from strategies import json_values

# docs/model.md §6 Table 4: (type, centre, radius, heights I, II, III)
TABLE4 = [
    ("square", (275, 575), 150, (800, 100, 600)),
    ("square", (675, 575), 15, (900, 400, 600)),
    ("square", (375, 1275), 150, (900, 300, 500)),
    ("square", (625, 975), 150, (800, 300, 500)),
    ("square", (1650, 575), 150, (900, 300, 300)),
    ("square", (1275, 775), 150, (800, 150, 300)),
    ("square", (600, 1700), 200, (900, 300, 300)),
    ("square", (1700, 1600), 200, (800, 500, 1700)),
    ("square", (975, 1075), 150, (900, 300, 1150)),
    ("circle", (1500, 1200), 100, (500, 500, 500)),
    ("circle", (900, 400), 100, (400, 250, 500)),
    ("circle", (1200, 1400), 10, (400, 400, 400)),
]


def test_builtin_names():
    assert {"paper-1", "paper-2", "paper-3"} <= set(scenario_names())


@pytest.mark.parametrize("number", [1, 2, 3])
def test_paper_scenarios_hold_table4(number):
    s = load_scenario(f"paper-{number}")
    assert len(s.problem.world.obstacles) == 12
    for obstacle, (kind, centre, radius, heights) in zip(s.problem.world.obstacles, TABLE4):
        assert obstacle.height_m == heights[number - 1]
        if kind == "circle":
            assert isinstance(obstacle, Cylinder)
            assert obstacle.center_m == centre and obstacle.radius_m == radius
        else:
            xs = [v[0] for v in obstacle.vertices_m]
            ys = [v[1] for v in obstacle.vertices_m]
            assert (min(xs), max(xs)) == (centre[0] - radius, centre[0] + radius)
            assert (min(ys), max(ys)) == (centre[1] - radius, centre[1] + radius)
    assert s.problem.requirement.to_dict() == {"min_plos": 0.83}
    assert s.problem.world.clearance.horizontal_m == 0 and s.problem.world.clearance.vertical_m == 0
    assert s.problem.channel.mu_los == 3.0 and s.problem.channel.mu_nlos == 23.0
    assert s.problem.start_enu == ((50, 50, 800) if number == 1 else (50, 50, 0))
    assert s.problem.user_enu == ((1650, 1900, 0) if number == 3 else (1950, 1950, 0))


@pytest.mark.parametrize("name", ["paper-1", "paper-2", "paper-3"])
def test_round_trip(name):
    s = load_scenario(name)
    assert scenario_from_dict(json.loads(json.dumps(scenario_to_dict(s)))) == s


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(InputError, match="paper-1"):
        load_scenario("paper-7")


def test_bad_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(FileFormatError, match="not valid JSON"):
        load_scenario(bad)
    good = scenario_to_dict(load_scenario("paper-1"))
    for key in ("origin", "requirement", "start_enu"):
        broken = dict(good)
        del broken[key]
        with pytest.raises(FileFormatError, match=key):
            scenario_from_dict(broken)
    broken = dict(good, obstacles=[{"type": "circle", "center": [0, 0], "radius": 5, "height": -3}])
    with pytest.raises(FileFormatError, match=r"obstacles\[0\]\.height"):
        scenario_from_dict(broken)


@settings(max_examples=200, deadline=None)
@given(data=json_values)
def test_reader_raises_only_our_errors(data):
    try:
        scenario_from_dict(data)
    except PsoMissionError:
        pass


@settings(max_examples=200, deadline=None)
@given(key=st.sampled_from(["origin", "start_enu", "user_enu", "altitude_m", "obstacles", "requirement", "channel", "clearance_m", "energy", "area_m", "altitude_limits_m", "speed_m_s"]), value=json_values)
def test_mutated_field_raises_only_our_errors(key, value):
    data = scenario_to_dict(load_scenario("paper-2"))
    data[key] = value
    try:
        scenario_from_dict(data)
    except PsoMissionError:
        pass
