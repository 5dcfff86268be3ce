"""The plan contract: one to_dict/from_dict pair, a schema version, errors that name fields."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pso_mission.model import channel as ch
from pso_mission.cli import main
from pso_mission.planning.contract import FORMAT, SCHEMA_VERSION, Plan, PlanProblem, PlanResult, obstacle_from_dict, obstacle_to_dict
from pso_mission.model.endpoint import Requirement
from pso_mission.errors import FileFormatError, InputError, PsoMissionError
from pso_mission.model.geodesy import GeoPoint
from pso_mission.planners import plan
from pso_mission.planning.scenario import load_scenario, scenario_to_dict
from pso_mission.planning.trajectory import TrajectoryOptions, build_trajectory
from pso_mission.model.world import Clearance, Cylinder, Prism, World

from strategies import json_values


@pytest.fixture(scope="module")
def full_plan() -> Plan:
    """paper-2 with a raised clearance, a time limit and a margin, planned and smoothed."""
    problem = replace(load_scenario("paper-2").problem, serving_margin_m=4.0, time_limit_s=30.0,
                      world=load_scenario("paper-2").problem.world.with_clearance(Clearance(3.0, 2.0)))
    result = plan(problem, "direct", rng=3)
    trajectory = build_trajectory(result.path_enu, problem.world, TrajectoryOptions(climb_limit_deg=90.0))
    return Plan(problem, result, trajectory)


def test_round_trip_through_json_is_exact(full_plan):
    data = json.loads(json.dumps(full_plan.to_dict(), allow_nan=False))
    back = Plan.from_dict(data)
    assert back == full_plan
    assert back.problem == full_plan.problem  # every problem field, obstacles and channel included
    assert np.array_equal(back.path_enu, full_plan.trajectory.path_enu)
    assert back.to_dict() == data


def test_top_level_layout(full_plan):
    data = full_plan.to_dict()
    assert set(data) == {"format", "schema_version", "problem", "result", "trajectory"}
    assert data["format"] == FORMAT and data["schema_version"] == SCHEMA_VERSION
    assert {"origin", "user_enu", "requirement", "serving_margin_m", "clearance_m", "obstacles", "channel"} <= set(data["problem"])


def test_the_planning_time_is_not_part_of_the_plan(full_plan):
    slower = replace(full_plan, result=replace(full_plan.result, planning_time_s=99.0))
    assert slower.to_dict() == full_plan.to_dict()


@pytest.mark.parametrize("version", [None, 0, SCHEMA_VERSION + 1, "1"])
def test_unknown_or_old_schema_versions_are_one_line_errors(full_plan, version):
    data = dict(full_plan.to_dict(), schema_version=version)
    with pytest.raises(FileFormatError, match="schema_version") as info:
        Plan.from_dict(data)
    assert "\n" not in str(info.value)


def test_errors_name_the_field_with_its_path(full_plan):
    data = full_plan.to_dict()
    cases = [
        (("problem", "requirement"), {"min_plos": 1.5}, r"problem\.requirement\.min_plos 1\.5 must be in \(0, 1\]"),
        (("problem", "climb_limit_deg"), 95, r"problem\.climb_limit_deg 95"),
        (("problem", "start_enu"), [1, 2], r"problem\.start_enu must be a list of 3"),
        (("problem", "origin"), {"lat_deg": 91, "lon_deg": 0}, r"problem\.origin 91,0 is out of range"),
        (("problem", "channel"), {"b1": -1.0}, r"b1"),
        (("problem", "unknown_key"), 1, r"problem\.unknown_key is not a problem field"),
        (("result", "path_enu"), [[0, 0]], r"result\.path_enu"),
        (("trajectory", "method"), 3, r"trajectory\.method"),
    ]
    for (part, key), value, pattern in cases:
        broken = json.loads(json.dumps(data))
        broken[part][key] = value
        with pytest.raises(FileFormatError, match=pattern):
            Plan.from_dict(broken)


def test_obstacles_serialise_once_and_read_the_shorthands():
    circle = Cylinder((1.0, 2.0), 3.0, 4.0, "mast")
    prism = Prism(((0.0, 0.0), (4.0, 0.0), (0.0, 3.0)), 12.0)
    for obstacle in (circle, prism):
        assert obstacle_from_dict(json.loads(json.dumps(obstacle_to_dict(obstacle)))) == obstacle
    square = obstacle_from_dict({"type": "square", "center": [10, 20], "radius": 5, "height": 7})
    rectangle = obstacle_from_dict({"type": "rectangle", "center": [10, 20], "size": [10, 10], "height": 7})
    assert square == rectangle and sorted(square.vertices_m) == [(5, 15), (5, 25), (15, 15), (15, 25)]
    with pytest.raises(FileFormatError, match=r"obstacles\[3\]: unknown type 'blob'"):
        obstacle_from_dict({"type": "blob", "height": 1}, "obstacles[3]")


def test_problem_fields_are_checked_when_it_is_built():
    base = load_scenario("paper-2").problem
    for field, value, name in [("climb_limit_deg", 95.0, "climb_limit_deg"), ("speed_m_s", 0.0, "speed_m_s"),
                               ("serving_margin_m", -1.0, "serving_margin_m"), ("altitude_m", -5.0, "altitude_m"),
                               ("altitude_limits_m", (900.0, 800.0), "altitude_limits_m")]:
        with pytest.raises(InputError) as info:
            replace(base, **{field: value})
        assert info.value.field == name and str(info.value).startswith(name)


def test_a_problem_posed_in_local_metres_has_no_origin():
    problem = PlanProblem(World(), (0.0, 0.0, 10.0), (100.0, 0.0, 0.0), ch.preset("default"),
                          Requirement("min_plos", 0.5), 50.0)
    data = problem.to_dict()
    assert data["origin"] is None and PlanProblem.from_dict(data) == problem


def test_user_is_kept_as_one_user_enu():
    """Several users come as a ``users`` list beside ``user_enu`` (schema 2, tests/test_multi_contract.py);
    a one-user problem has none, and a bare position is not a user: refused, not ignored."""
    data = load_scenario("paper-2").problem.to_dict()
    assert data["users"] == []
    with pytest.raises(FileFormatError, match=r"users\[0\] must be a JSON object"):
        PlanProblem.from_dict(dict(data, users=[data["user_enu"]]))


def test_a_scenario_file_is_the_problem_dict_with_a_name():
    scenario = load_scenario("paper-3")
    data = scenario_to_dict(scenario)
    problem_keys = set(scenario.problem.to_dict())
    assert {k: data[k] for k in problem_keys} == scenario.problem.to_dict()
    assert set(data) - problem_keys == {"format", "version", "name", "description", "paper_table5"}


def test_scenario_errors_name_fields_not_flags(tmp_path, capsys):
    data = scenario_to_dict(load_scenario("paper-2"))
    data["requirement"] = {"min_plos": 1.5}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    assert main(["plan", "--scenario", str(path)]) == 2
    err = capsys.readouterr().err
    assert "requirement.min_plos 1.5 must be in (0, 1]" in err and "--min-plos" not in err


def test_flags_are_named_for_flag_input(capsys):
    code = main(["plan", "--home", "47.397742,8.545594,488", "--user", "47.399,8.547", "--min-plos", "1.5"])
    err = capsys.readouterr().err
    assert code == 2 and "--min-plos 1.5 must be in (0, 1]" in err and "requirement." not in err
    code = main(["plan", "--home", "47.397742,8.545594,488", "--user", "47.399,8.547", "--climb-limit", "95"])
    err = capsys.readouterr().err
    assert code == 2 and "--climb-limit 95" in err


def test_plan_result_reads_back_its_info():
    result = PlanResult(np.zeros((2, 3)), "x", True, "ok", nit=3, nfev=9, seed=4, info={"a": np.int64(2), "b": [1.5]})
    back = PlanResult.from_dict(json.loads(json.dumps(result.to_dict())))
    assert back == result and back.info == {"a": 2, "b": [1.5]}


@settings(max_examples=150, deadline=None)
@given(part=st.sampled_from(["problem", "result", "trajectory"]), value=json_values)
def test_mutated_part_raises_only_our_errors(full_plan, part, value):
    data = full_plan.to_dict()
    data[part] = value
    try:
        Plan.from_dict(data)
    except PsoMissionError as exc:
        assert "\n" not in str(exc)


def test_origin_moves_nothing_local():
    problem = load_scenario("paper-1").problem
    moved = replace(problem, origin=GeoPoint(-33.86, 151.21, 5.0))  # southern hemisphere, east
    assert PlanProblem.from_dict(moved.to_dict()) == moved
    assert moved.region == problem.region


def test_the_trajectory_dict_holds_every_field_of_the_trajectory(full_plan):
    """A field added to Trajectory must be added to the contract (and its schema version) too."""
    from dataclasses import fields

    from pso_mission.planning.trajectory import Trajectory

    assert set(full_plan.to_dict()["trajectory"]) == {f.name for f in fields(Trajectory)}
    # (obstacle_scope is written only when a plan file leaves obstacles out: tests/test_carry.py;
    # a reader that does not know it refuses such a file, naming the field.)
    assert set(full_plan.to_dict()["problem"]) - {"origin"} >= {
        f.name for f in fields(PlanProblem) if f.name not in ("world", "origin", "obstacle_scope")}


def test_fly_refuses_a_mission_of_another_schema_version_in_one_line(tmp_path, capsys):
    mission_file = tmp_path / "m.plan"
    assert main(["plan", "--home", "-33.8568,151.2153,5", "--user", "-33.8555,151.2170", "--out", str(mission_file)]) == 0
    data = json.loads(mission_file.read_text())
    data["pso_mission"]["metadata"]["plan"]["schema_version"] = SCHEMA_VERSION + 1
    mission_file.write_text(json.dumps(data))
    capsys.readouterr()
    code = main(["fly", str(mission_file), "--connect", "udpin://127.0.0.1:9"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "schema_version" in err and len(err.splitlines()) == 1
