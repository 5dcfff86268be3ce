import json

import pytest

from pso_mission.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_paper1_prints_table_and_writes_report(capsys, tmp_path):
    report = tmp_path / "r.json"
    code, out, err = run(capsys, "plan", "--scenario", "paper-1", "--planner", "paper", "--report", str(report))
    assert code == 0, err
    for label in ("energy (J)", "distance (m)", "time (s)", "rate (Mbit/s)", "P_LoS at endpoint"):
        assert label in out
    data = json.loads(report.read_text())
    for key in ("plan", "endpoint_enu", "distance_m", "energy_j", "time_s", "plos_endpoint", "rate_mbps_endpoint",
                "rate_fraction_endpoint"):
        assert key in data
    problem, result = data["plan"]["problem"], data["plan"]["result"]
    assert set(problem["origin"]) == {"lat_deg", "lon_deg", "alt_m"}
    assert result["planner"] == "paper" and result["seed"] == 0 and data["planning_time_s"] > 0
    assert data["plan"]["trajectory"] is None  # no mission, no trajectory: the planner's path is flown
    assert result["path_enu"][0] == problem["start_enu"] and result["path_enu"][-1] == data["endpoint_enu"]
    assert data["energy_j"] == pytest.approx(0.7 * data["distance_m"])
    assert data["time_s"] == pytest.approx(data["distance_m"] / 46)
    assert data["plos_endpoint"] >= 0.83


@pytest.mark.parametrize("planner", ["paper", "direct"])
def test_same_seed_same_report(capsys, tmp_path, planner):
    reports = []
    for name in ("a.json", "b.json"):
        path = tmp_path / name
        assert run(capsys, "plan", "--scenario", "paper-2", "--planner", planner, "--seed", "42", "--report", str(path))[0] == 0
        data = json.loads(path.read_text())
        data.pop("planning_time_s")
        reports.append(data)
    assert reports[0] == reports[1]


def test_link_json_reproduces_table2_row(capsys):
    code, out, _ = run(capsys, "link", "--scenario", "paper-1", "--at", "1700,1700,800", "--json")
    assert code == 0
    data = json.loads(out)
    assert abs(data["plos"] - 0.8225) < 1e-4
    assert abs(100 * data["rate_fraction"] - 96.68) < 0.02
    assert data["rate_mbps"] > 0


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["plan", "--scenario", "paper-9"], "unknown scenario"),
        (["link", "--scenario", "paper-1", "--at", "1,2"], "X,Y,Z"),
        (["plan", "--scenario", "paper-1", "--planner", "nope"], "unknown planner"),
        (["plan", "--scenario", "paper-1", "--report", "/nonexistent-dir/r.json"], "does not exist"),
        (["plan"], "--scenario"),
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, argv, needle):
    code, out, err = run_or_exit(capsys, argv)
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def run_or_exit(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_time_limit_bounds_planning_and_writes_nothing(capsys, tmp_path):
    out = tmp_path / "m.plan"
    code, _, err = run_or_exit(capsys, ["plan", "--scenario", "paper-2", "--planner", "paper", "--time-limit", "1e-9",
                                        "--out", str(out), "--report", str(tmp_path / "r.json")])
    assert code == 3
    assert "time limit" in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
