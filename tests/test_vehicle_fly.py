"""``pso-mission fly`` against the built-in simulated vehicle."""

from __future__ import annotations

import math

import pytest
from vehicle_support import HOME, fly_on_sim, line_mission, mission_file, plan_metadata, sim_running

from pso_mission.cli import main
from pso_mission.model.endpoint import Requirement
from pso_mission.errors import VehicleError
from pso_mission.vehicle.flightlog import read_csv
from pso_mission.mavlink.mission import Autopilot

USER = {"lat_deg": HOME.lat_deg + 9e-4, "lon_deg": HOME.lon_deg + 2e-4, "alt_m": HOME.alt_m}


def haversine_m(lat1, lon1, lat2, lon2, radius_m=6371008.8):
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2 * radius_m * math.asin(math.sqrt(a))


def read_log(path):
    """The log's rows as dicts of numbers, through the log's own reader."""
    log = read_csv(path)
    return [{name: values[i] for name, values in log.columns.items()} for i in range(len(log))]


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_fly_reaches_the_serving_point_and_logs_every_sample(tmp_path, capsys, autopilot):
    mission = line_mission(3, metadata=plan_metadata(USER, Requirement("min_plos", 0.5)))
    mission_path = mission_file(tmp_path, mission)
    log = tmp_path / "flight.csv"
    speedup = 8.0
    with sim_running(autopilot=autopilot, speedup=speedup) as (url, sim):
        # The user is 36 m from the hold at 13 m: P_LoS stays below 0.5 there, so the
        # hold is measured (5 s) but not required to serve.
        code = main(["fly", mission_path, "--connect", url, "--log", str(log), "--time-scale", str(speedup),
                     "--flight-timeout", "60", "--serve-s", "5", "--min-share", "0"])
        lat, lon, alt, mode, _ = sim.sim.state_snapshot()
    out = capsys.readouterr().out
    assert code == 0, out
    hold = mission.items[-1]
    # The vehicle itself is at the serving point (the hold), not only the tool's belief.
    assert haversine_m(lat, lon, hold.lat_deg, hold.lon_deg) < 2.0 and abs(alt - hold.z) < 2.0
    rows = read_log(log)
    assert len(rows) >= 10
    times = [float(r["time_s"]) for r in rows]
    assert times == sorted(times)
    for r in rows[:: max(1, len(rows) // 10)]:
        ground = haversine_m(float(r["lat_deg"]), float(r["lon_deg"]), USER["lat_deg"], USER["lon_deg"])
        height = HOME.alt_m + float(r["alt_rel_m"]) - USER["alt_m"]
        assert float(r["distance_to_user_m"]) == pytest.approx(math.hypot(ground, height), rel=1e-3, abs=0.05)
        assert float(r["elevation_deg"]) == pytest.approx(math.degrees(math.atan2(height, ground)), abs=0.05)
    last = rows[-1]
    assert haversine_m(float(last["lat_deg"]), float(last["lon_deg"]), hold.lat_deg, hold.lon_deg) < 2.5
    assert "reached the serving point" in out
    # Flown distance: at least the straight line from home up to the hold, not absurdly more.
    flown = float(next(line for line in out.splitlines() if line.startswith("distance:")).split()[1])
    straight = math.hypot(haversine_m(HOME.lat_deg, HOME.lon_deg, hold.lat_deg, hold.lon_deg), hold.z)
    assert 0.9 * straight < flown < 1.5 * straight + 10.0


def test_fly_without_a_user_position_is_bad_input(tmp_path, capsys):
    mission_path = mission_file(tmp_path, line_mission(2))
    code = main(["fly", mission_path, "--connect", "udpin://127.0.0.1:9"])
    assert code == 2 and "--user" in capsys.readouterr().err


def test_fly_that_cannot_reach_the_point_in_time_fails(tmp_path, capsys):
    mission = line_mission(3, spacing_deg=5e-3, metadata=plan_metadata(USER))  # about 1.7 km
    mission_path = mission_file(tmp_path, mission)
    log = tmp_path / "f.csv"
    with sim_running(speedup=2.0) as (url, _sim):
        code = main(["fly", mission_path, "--connect", url, "--flight-timeout", "3", "--log", str(log)])
    captured = capsys.readouterr()
    assert code == VehicleError.exit_code
    assert "not reached" in captured.err
    assert read_log(log), "the log is written even when the flight fails"


def test_fly_logs_rate_and_obstacle_blocking_from_the_plan(tmp_path, capsys):
    import numpy as np
    import pymap3d

    from pso_mission.model.world import Cylinder

    # Local frame at home; the user 100 m north; a 12 m tower half way, on the ray's path.
    lat, lon, alt = pymap3d.enu2geodetic(0.0, 100.0, 0.0, HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
    user = {"lat_deg": float(lat), "lon_deg": float(lon), "alt_m": float(alt)}
    tower = Cylinder((0.0, 50.0), 3.0, 12.0)
    mission = line_mission(3, spacing_deg=1.5e-4, alt_m=12.0, metadata=plan_metadata(user, obstacles=[tower]))
    mission_path = mission_file(tmp_path, mission)
    log = tmp_path / "f.csv"
    with sim_running(speedup=4.0) as (url, _sim):
        code = main(["fly", mission_path, "--connect", url, "--log", str(log), "--time-scale", "4", "--serve-s", "2",
                     "--min-share", "0"])
    assert code == 0, capsys.readouterr().err
    rows = read_log(log)
    assert all(math.isfinite(r["rate_mbps"]) for r in rows)

    def crosses_tower(r):
        e, n, u = pymap3d.geodetic2enu(r["lat_deg"], r["lon_deg"], HOME.alt_m + r["alt_rel_m"],
                                       HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
        t = np.linspace(0.0, 1.0, 4001)
        pts = np.array([0.0, 100.0, float(alt) - HOME.alt_m]) + t[:, None] * (np.array([e, n, u]) - [0.0, 100.0, float(alt) - HOME.alt_m])
        inside = (np.hypot(pts[:, 0], pts[:, 1] - 50.0) < 3.0) & (pts[:, 2] < 12.0)
        return bool(inside.any())

    expected = [crosses_tower(r) for r in rows]
    got = [r["ray_blocked"] == 1.0 for r in rows]
    assert any(expected) and not all(expected), "the flight must pass both blocked and clear positions"
    agree = sum(a == b for a, b in zip(expected, got))
    assert agree >= len(rows) - 1  # a sample grazing the tower's edge may differ in a sampled check


def test_fly_refuses_a_vehicle_whose_home_is_not_the_planned_one(tmp_path, capsys):
    mission = line_mission(1, metadata=plan_metadata(USER))
    mission_path = mission_file(tmp_path, mission)
    elsewhere = type(HOME)(HOME.lat_deg + 1e-3, HOME.lon_deg, HOME.alt_m)  # 111 m north
    with sim_running(home=elsewhere, speedup=8.0) as (url, sim):
        code = main(["fly", mission_path, "--connect", url, "--flight-timeout", "20"])
        _, _, alt, mode, _ = sim.sim.state_snapshot()
    err = capsys.readouterr().err
    assert code == VehicleError.exit_code
    assert "111 m from the mission's planned home (tolerance 5 m)" in err and "plan --connect" in err
    assert abs(alt) < 0.05, "refused before arming: the vehicle never left the ground"


def test_fly_fails_when_the_vehicle_stops_making_progress(tmp_path, capsys):
    # 1 cm/s: in mission mode, yet going nowhere (as PX4 does with a mission it judged invalid).
    mission = line_mission(2, speed_m_s=0.01, metadata=plan_metadata(USER))
    mission_path = mission_file(tmp_path, mission)
    with sim_running(speedup=1.0) as (url, _sim):
        code = main(["fly", mission_path, "--connect", url, "--stall-timeout", "2", "--flight-timeout", "30"])
    err = capsys.readouterr().err
    assert code == VehicleError.exit_code and "no progress for 2 s" in err


@pytest.mark.parametrize("requirement", [["--min-plos", "0.75"], ["--min-rate-fraction", "0.9"],
                                         ["--min-rate-mbps", "15"]])
def test_fly_a_mission_planned_with_each_requirement_kind(tmp_path, capsys, requirement):
    """``plan --out`` then ``fly`` of the written file: the flight is judged by the plan's own requirement."""
    import pymap3d

    lat, lon, _ = pymap3d.enu2geodetic(60.0, 90.0, 0.0, HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
    mission_file, log = tmp_path / "m.plan", tmp_path / "f.csv"
    home = f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m:g}"
    code = main(["plan", "--home", home, "--user", f"{lat:.7f},{lon:.7f}", *requirement, "--out", str(mission_file)])
    assert code == 0, capsys.readouterr().err
    flown, out = fly_on_sim(capsys, mission_file, log, flight_timeout_s=60)
    assert flown.requirement.kind.value == requirement[0][2:].replace("-", "_")
    assert flown.requirement.value == float(requirement[1])
    # The vehicle holds at the serving point, a margin inside the region: there the requirement holds.
    assert flown["requirement_met"][-1] == 1.0 and flown["requirement_met"][0] == 0.0
    held = float(next(line for line in out.splitlines() if line.startswith("requirement held:")).split()[2])
    assert 0.0 < held < 100.0
