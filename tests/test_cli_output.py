"""What the commands print, for people and for scripts (#14 items 1, 3 and 4).

``--json`` gives one object on stdout (parsed with json.loads), ``-`` is stdout,
``plan --user`` alone plans from the vehicle on the default connection, and the
numbers agree with each other and with the files written.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from vehicle_support import free_udp_port, line_mission, sim_running

import pso_mission.cli.plan as cli_plan
from pso_mission.mavlink.files import write_mission
from cli_support import HOME, HOME_ARG, USER_ARG, run, user_arg
from pso_mission.cli import main
from pso_mission.mavlink.files import read_mission
from pso_mission.mavlink.mission import MavCmd
from pso_mission.report import read_report


def _write_mission(monkeypatch, tmp_path, mission) -> None:
    """``mission`` as ./m.plan in a fresh working folder (the commands read a real file)."""
    write_mission(tmp_path / "m.plan", mission)
    monkeypatch.chdir(tmp_path)


def test_plan_json_is_one_object_and_agrees_with_the_files(capsys, tmp_path):
    report, plan_file = tmp_path / "r.json", tmp_path / "m.plan"
    code, out, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles",
                         "missions/city/city.geojson", "--out", plan_file, "--report", report, "--json")
    assert code == 0, err
    data = json.loads(out)  # the whole of stdout is one object
    assert data["command"] == "plan" and data["mode"] == "flight" and "settings:" in err
    written = read_report(report)
    assert data["distance_m"] == pytest.approx(written.figures["distance_m"], abs=1e-3)
    assert data["plos"] == written.figures["plos_endpoint"] and data["plos"] >= 0.75
    mission = read_mission(plan_file)
    hold = next(i for i in mission.items if i.command is MavCmd.NAV_LOITER_UNLIM)
    assert data["mission"]["items"] == len(mission.items) and data["mission"]["file"] == str(plan_file)
    assert data["serving_point"]["lat_deg"] == pytest.approx(hold.lat_deg, abs=1e-7)
    assert data["serving_point"]["alt_rel_m"] == pytest.approx(hold.z, abs=0.01)
    assert data["home"] == {"lat_deg": HOME.lat_deg, "lon_deg": HOME.lon_deg, "alt_m": 488.0, "alt_given": True,
                            "source": "--home"}
    carried = mission.metadata["plan"]["problem"]  # the obstacles within reach of the flight (#16)
    left_out = (carried.get("obstacle_scope") or {}).get("n_left_out", 0)
    assert data["obstacles"]["within_area"] == len(carried["obstacles"]) + left_out == 41
    assert data["obstacles"]["ignored"] == 0 and data["report_file"] == str(report)


def test_scenario_json_and_the_table_distance_do_not_depend_on_out(capsys, tmp_path):
    code, out, err = run(capsys, "plan", "--scenario", "paper-1", "--json")
    assert code == 0, err
    alone = json.loads(out)
    code, out, err = run(capsys, "plan", "--scenario", "paper-1", "--json", "--out", tmp_path / "p.plan")
    with_mission = json.loads(out)
    assert alone["mode"] == "scenario" and alone["mission"] is None and with_mission["mission"]["items"] > 0
    assert alone["distance_m"] == with_mission["distance_m"]
    assert "energy (J)" in err and "the mission flies" in err


def test_one_distance_whether_or_not_a_mission_is_written(capsys, tmp_path):
    code, without, _ = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles", "missions/city/city.geojson")
    code2, with_out, _ = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles", "missions/city/city.geojson",
                             "--out", tmp_path / "m.plan", "--report", tmp_path / "r.json")
    assert code == code2 == 0
    line = [ln for ln in without.splitlines() if ln.startswith("flight ")]
    assert line and line == [ln for ln in with_out.splitlines() if ln.startswith("flight ")]
    assert "take-off" in line[0] and "hold not included" in line[0]
    # The number is the flown path: take-off from the ground, climb and legs of the mission's waypoints.
    path = np.array(read_report(tmp_path / "r.json").plan.path_enu)
    flown = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    assert path[0][2] == 0.0 and f"flight {flown:.0f} m" in line[0]


def test_counts_altitudes_and_a_missing_home_altitude_are_stated(capsys, tmp_path):
    code, out, err = run(capsys, "plan", "--home", "47.397742,8.545594", "--user", user_arg(60, 40), "--out", tmp_path / "m.plan")
    assert code == 0, err
    assert "home altitude: not given, taken as 0 m above mean sea level" in out
    assert "1 waypoint," in out or "1 waypoints" not in out
    assert " 1 waypoints" not in out and " 1 items" not in out and "1 obstacles" not in out
    mission = read_mission(tmp_path / "m.plan")
    assert mission.home.alt_m == 0.0
    code, out, _ = run(capsys, "plan", "--home", HOME_ARG, "--user", user_arg(60, 40))
    assert "home altitude" not in out


def test_report_and_plan_to_stdout_with_dash(capsys, tmp_path):
    code, out, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--report", "-")
    assert code == 0, err
    data = json.loads(out)
    assert data["format"] == "pso-mission-report" and "report written to stdout" in err and "settings:" in err
    code, out, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--out", "-")
    assert code == 0, err
    (tmp_path / "from-stdout.plan").write_text(out)
    mission = read_mission(tmp_path / "from-stdout.plan")
    assert mission.items[0].command is MavCmd.NAV_TAKEOFF and not (tmp_path / "-").exists()
    assert "written to stdout" in err


def test_two_things_on_stdout_are_refused(capsys):
    code, out, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--report", "-", "--json")
    assert code == 2 and out == "" and "both write to stdout" in err and len(err.strip().splitlines()) == 1


def test_link_json_parses(capsys):
    code, out, _ = run(capsys, "link", "--scenario", "paper-1", "--at", "-100,50,60", "--json")
    data = json.loads(out)
    assert code == 0 and data["at_enu"] == [-100.0, 50.0, 60.0] and data["meets_requirement"] is False


def test_plan_user_alone_plans_from_the_vehicle_on_the_default_connection(capsys, monkeypatch, tmp_path):
    with sim_running() as (url, _sim):
        monkeypatch.setattr(cli_plan, "DEFAULT_CONNECT_URL", url)
        code, out, err = run(capsys, "plan", "--user", USER_ARG, "--out", tmp_path / "m.plan", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["home"]["source"] == "vehicle" and data["home"]["alt_given"]
    assert f"from the vehicle at {url}" in err
    # The vehicle's float32 altitude (488.0000305...) is written as the centimetres it knows.
    assert read_mission(tmp_path / "m.plan").home.alt_m == round(read_mission(tmp_path / "m.plan").home.alt_m, 2)


def test_plan_connect_writes_the_vehicles_own_autopilot_and_says_so(capsys, tmp_path):
    """An ArduPilot vehicle's heartbeat decides the items unless --autopilot is given (then both are said)."""
    from pso_mission.mavlink.mission import Autopilot

    with sim_running(autopilot=Autopilot.ARDUPILOT) as (url, _sim):
        code, out, err = run(capsys, "plan", "--connect", url, "--user", USER_ARG, "--out", tmp_path / "a.plan", "--json")
        assert code == 0, err
        assert json.loads(out)["vehicle_autopilot"] == "ardupilot"
        assert "autopilot: ArduPilot, detected from the vehicle's heartbeat" in err
        code, out, err = run(capsys, "plan", "--connect", url, "--user", USER_ARG, "--out", tmp_path / "p.plan",
                             "--autopilot", "px4")
        assert code == 0, err
        assert "heartbeat says ArduPilot, items written for PX4 as --autopilot px4 asks" in out
    # QGroundControl's firmwareType is MAV_AUTOPILOT: 3 ArduPilot (ARDUPILOTMEGA), 12 PX4 (common.xml)
    assert json.loads((tmp_path / "a.plan").read_text())["mission"]["firmwareType"] == 3
    assert json.loads((tmp_path / "p.plan").read_text())["mission"]["firmwareType"] == 12
    assert read_mission(tmp_path / "a.plan").autopilot is Autopilot.ARDUPILOT


@pytest.mark.parametrize("command", [["plan", "--user", USER_ARG], ["status"]])
def test_a_closed_tcp_port_prints_only_our_own_lines(capfd, tmp_path, command):
    """MAVSDK's own (coloured, C++-side) connect errors stay off the terminal: capfd sees file descriptors."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    extra = ["--out", str(tmp_path / "m.plan")] if command[0] == "plan" else []
    code = main([*command, "--connect", f"tcp:127.0.0.1:{port}", "--connect-timeout", "1", *extra])
    out, err = capfd.readouterr()
    assert code == 4 and out == ""
    assert "\x1b[" not in err and "Connect error" not in err, err
    lines = err.strip().splitlines()
    assert all(line.startswith("pso-mission: ") for line in lines), err
    assert lines[-1].startswith(f"pso-mission: error: no autopilot heartbeat on tcpout://127.0.0.1:{port}")
    assert not (tmp_path / "m.plan").exists()


def test_plan_user_alone_without_a_vehicle_waits_then_names_the_fix(capsys, monkeypatch, tmp_path):
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    monkeypatch.setattr(cli_plan, "DEFAULT_CONNECT_URL", url)
    start = time.monotonic()
    code, out, err = run(capsys, "plan", "--user", USER_ARG, "--connect-timeout", "2")
    elapsed = time.monotonic() - start
    lines = err.strip().splitlines()
    assert code == 4 and out == ""
    assert lines[0] == f"pso-mission: waiting for a vehicle on {url} (up to 2 s, --connect-timeout) ..."
    assert lines[-1].startswith(f"pso-mission: error: no autopilot heartbeat on {url} within 2 s")
    assert "start the vehicle" in lines[-1] and "--home LAT,LON[,ALT]" in lines[-1] and len(lines) == 2
    assert 1.9 < elapsed < 8


def test_fly_log_to_stdout(capsys, monkeypatch, tmp_path):
    _write_mission(monkeypatch, tmp_path, line_mission(2))
    with sim_running(speedup=8.0) as (url, _sim):
        # A mission planned elsewhere records no requirement: its service is not judged (--min-share 0).
        code, out, err = run(capsys, "fly", "m.plan", "--connect", url, "--user", "47.3990,8.5456", "--log", "-",
                             "--time-scale", "8", "--serve-s", "1", "--min-share", "0")
    assert code == 0, err
    header, *rows = [line for line in out.strip().splitlines() if not line.startswith("#")]
    assert header.startswith("time_s,") and len(rows) > 5 and "result:" in err and "result:" not in out


def test_several_users_json_and_mission_to_stdout(capsys, tmp_path):
    users = ["--user", USER_ARG, "--user", user_arg(-150, 120), "--serve", "sequential", "--hold-s", "10"]
    code, out, err = run(capsys, "plan", "--home", HOME_ARG, *users, "--json", "--report", tmp_path / "r.json")
    assert code == 0, err
    data = json.loads(out)
    assert data["command"] == "plan" and data["mode"] == "sequential" and len(data["users"]) == 2
    assert data == {**json.loads((tmp_path / "r.json").read_text()), "command": "plan", "mode": "sequential",
                    "report_file": str(tmp_path / "r.json")}
    code, out, err = run(capsys, "plan", "--home", HOME_ARG, *users, "--out", "-")
    assert code == 0, err
    (tmp_path / "m.plan").write_text(out)
    assert sum(i.command is MavCmd.NAV_LOITER_TIME for i in read_mission(tmp_path / "m.plan").items) == 2


def test_the_summary_counts_obstacles_kept_and_ignored(capsys, tmp_path):
    data = json.loads(Path("missions/city/city.geojson").read_text())
    far = json.loads(json.dumps(data["features"][0]))
    far["properties"]["name"] = "far away"
    far["geometry"]["coordinates"] = [[[lon + 0.2, lat] for lon, lat in ring] for ring in far["geometry"]["coordinates"]]
    data["features"].append(far)  # 15 km east
    path = tmp_path / "city-and-one-far.geojson"
    path.write_text(json.dumps(data))
    code, out, err = run(capsys, "plan", "--home", HOME_ARG, "--user", USER_ARG, "--obstacles", path,
                         "--report", tmp_path / "r.json")
    assert code == 0, err
    assert "obstacles: 41 obstacles within the planning area, 1 outside it ignored (city-and-one-far.geojson)" in out
    problem = read_report(tmp_path / "r.json").plan.problem
    # The report carries those within reach of the flight and says how many it left out, of which file (#16).
    scope = problem.obstacle_scope
    assert len(problem.world.obstacles) + (scope.n_left_out if scope else 0) == 41 and problem.world.area_m is not None
    if scope is not None:
        import hashlib

        assert (scope.source, scope.source_sha256) == (path.name, hashlib.sha256(path.read_bytes()).hexdigest())
    (x0, x1), (y0, y1) = problem.world.area_m
    assert x0 <= 0 <= x1 and y0 <= 0 <= y1 and x1 >= problem.user_enu[0] + 1000 and y1 >= problem.user_enu[1] + 1000
