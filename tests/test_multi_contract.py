"""The plan contract with several users (schema version 2): round trip, old files, errors."""

import json

import numpy as np
import pytest

from pso_mission.model import channel as ch
from pso_mission.cli import main
from pso_mission.planning.contract import SCHEMA_VERSION, GroundUser, Plan, PlanProblem, PlanResult, plan_from_metadata
from pso_mission.model.endpoint import Requirement
from pso_mission.errors import FileFormatError, InputError
from pso_mission.mavlink.files import read_mission
from pso_mission.model.world import World


def _problem(users=()):
    return PlanProblem(World(), (0.0, 0.0, 10.0), users[0].position_enu if users else (100.0, 0.0, 0.0), ch.preset("default"),
                       Requirement("min_plos", 0.75), 60.0, users=tuple(users))


def _plan(problem):
    return Plan(problem, PlanResult(np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 60.0]]), "multi", True, "test", seed=3))


def test_users_round_trip_with_their_optional_fields():
    users = (GroundUser((100.0, 0.0, 0.0), "a"), GroundUser((0.0, 200.0, 0.0), "b", Requirement("min_rate_mbps", 12.0), 2.5),
             GroundUser((-50.0, -50.0, 0.0), "c", None, 1.0, 30.0))
    plan = _plan(_problem(users))
    data = json.loads(json.dumps(plan.to_dict()))
    assert data["schema_version"] == SCHEMA_VERSION == 2
    back = Plan.from_dict(data)
    assert back == plan and back.problem.users == users


def test_a_one_user_plan_has_no_users_and_version_1_files_still_read():
    data = _plan(_problem()).to_dict()
    assert data["problem"]["users"] == []
    old = json.loads(json.dumps(data))
    old["schema_version"] = 1
    del old["problem"]["users"]
    assert Plan.from_dict(old).problem.users == ()


@pytest.mark.parametrize("change,message", [
    (lambda u: u.update(weight=-1), "weight"),
    (lambda u: u.update(colour="red"), "not a user field"),
    (lambda u: u.update(requirement={"min_plos": 2}), "min_plos"),
    (lambda u: u.update(position_enu=[1, 2]), "position_enu"),
])
def test_bad_users_are_one_line_errors_naming_the_field(change, message):
    data = _plan(_problem((GroundUser((100.0, 0.0, 0.0), "a"),))).to_dict()
    change(data["problem"]["users"][0])
    with pytest.raises(FileFormatError, match=message) as info:
        Plan.from_dict(data)
    assert "\n" not in str(info.value) and "users[0]" in str(info.value)


def test_first_user_must_be_at_user_enu():
    with pytest.raises(InputError, match="users"):
        PlanProblem(World(), (0.0, 0.0, 10.0), (1.0, 1.0, 0.0), ch.preset("default"), Requirement("min_plos", 0.75), 60.0,
                    users=(GroundUser((5.0, 5.0, 0.0), "a"),))


def test_a_tour_mission_carries_every_user_in_its_plan(capsys, tmp_path):
    users = tmp_path / "u.csv"
    users.write_text("name,lat,lon,min_rate_mbps,weight\nA,47.3990,8.5460,14,\nB,47.3985,8.5480,,2\n")
    out = tmp_path / "m.plan"
    code = main(["plan", "--home", "47.397742,8.545594,488", "--users", str(users), "--serve", "sequential",
                 "--hold-s", "5", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    plan = plan_from_metadata(read_mission(out).metadata)
    names = [u.name for u in plan.problem.users]
    assert names == ["A", "B"]
    assert plan.problem.users[0].requirement == Requirement("min_rate_mbps", 14.0) and plan.problem.users[1].weight == 2.0
