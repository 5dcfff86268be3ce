"""A three-user sequential mission flown end to end on the built-in vehicle: each user is
served at its requirement for its whole hold, measured from the flight log per user."""

from __future__ import annotations

import json

import numpy as np
import pymap3d
import pytest
from vehicle_support import HOME, sim_running

from independent import collisions, flown_way
from pso_mission.cli import main
from pso_mission.vehicle.flightlog import read_csv
from pso_mission.multi.flightservice import flown_service
from pso_mission.model.world import World

# Three users 150-250 m from home, apart enough that no hover point serves them all at 40 m.
USERS = [(HOME.lat_deg + 1.6e-3, HOME.lon_deg + 0.4e-3), (HOME.lat_deg + 0.6e-3, HOME.lon_deg + 3.2e-3),
         (HOME.lat_deg - 1.2e-3, HOME.lon_deg + 1.5e-3)]


def _columns(path):
    return read_csv(path).columns  # the flight log's own reader


@pytest.mark.parametrize("then", ["rtl"])
def test_three_users_in_turn_each_served_for_its_hold(tmp_path, capsys, then):
    mission, report, log = tmp_path / "m.plan", tmp_path / "r.json", tmp_path / "flight.csv"
    user_args = [a for lat, lon in USERS for a in ("--user", f"{lat},{lon}")]
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}", *user_args, "--altitude", "40",
                 "--serve", "sequential", "--hold-s", "4", "--then", then, "--out", str(mission), "--report", str(report)])
    assert code == 0, capsys.readouterr().err
    data = json.loads(report.read_text())
    assert collisions(World(), np.array(data["uavs"][0]["path_enu"])) == []
    speedup = 10.0
    with sim_running(speedup=speedup) as (url, _sim):
        code = main(["fly", str(mission), "--connect", url, "--log", str(log), "--time-scale", str(speedup),
                     "--flight-timeout", "120"])
    out = capsys.readouterr().out
    assert code == 0, out
    served = flown_service(_columns(log), data)
    assert sorted(s.name for s in served) == ["u1", "u2", "u3"]
    for s in served:
        assert s.served, s
        assert s.held_s >= 4.0 - 1.5 and s.min_plos >= 0.75


def _independent_min_separation(tracks, step_s=0.05):
    """Closest approach of two logged tracks while both are above 0.5 m, on a fine common
    time grid with numpy's interpolation (not the product's closest-approach algebra)."""
    spans = []
    for t, enu in tracks:
        up = np.nonzero(enu[:, 2] > 0.5)[0]
        spans.append((t[up[0]], t[up[-1]]))
    lo, hi = max(s[0] for s in spans), min(s[1] for s in spans)
    if hi <= lo:
        return np.inf
    grid = np.arange(lo, hi, step_s)
    at = [np.column_stack([np.interp(grid, t, enu[:, k]) for k in range(3)]) for t, enu in tracks]
    return float(np.min(np.linalg.norm(at[0] - at[1], axis=1)))


def test_two_uav_fleet_flies_at_once_with_one_fly(tmp_path, capsys):
    """``sim --count 2`` (two vehicles, consecutive ports, system ids 1 and 2) and one ``fly`` of the
    fleet's report: both missions uploaded, verified and flown at once, the planned launch delay
    kept, every user served for its hold (from each UAV's log, per user), the separation measured."""
    import socket
    import subprocess
    import sys

    from vehicle_support import free_udp_port

    from pso_mission.model.geodesy import geodetic_to_enu
    from pso_mission.model.geodesy import GeoPoint

    users = USERS + [(HOME.lat_deg + 0.2e-3, HOME.lon_deg - 2.2e-3)]
    user_args = [a for lat, lon in users for a in ("--user", f"{lat},{lon}")]
    out, report = tmp_path / "f.plan", tmp_path / "r.json"
    # Time separation: one altitude for both, the second launch delayed by the plan.
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}", *user_args, "--altitude", "40",
                 "--uavs", "2", "--fleet-separation", "time", "--hold-s", "4", "--then", "rtl", "--out", str(out),
                 "--report", str(report)])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    data = json.loads(report.read_text())
    delays = [u["launch_delay_s"] for u in data["uavs"]]
    for u in data["uavs"]:
        assert collisions(World(), np.array(u["path_enu"])) == []
    port = free_udp_port()
    while True:  # two consecutive free ports
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                probe.bind(("127.0.0.1", port + 1))
            break
        except OSError:
            port = free_udp_port()
    speedup = 10
    sim = subprocess.Popen([sys.executable, "-m", "pso_mission", "sim", "--count", "2", "--speedup", str(speedup),
                            "--duration", "90", "--connect", f"udpout://127.0.0.1:{port}"], stdout=subprocess.PIPE, text=True)
    try:
        lines = [sim.stdout.readline() for _ in range(2)]
        assert "system id 1" in lines[0] + lines[1] and "system id 2" in lines[0] + lines[1]
        code = main(["fly", str(report), "--connect", f"udpin://127.0.0.1:{port}", "--log", str(tmp_path / "l.csv"),
                     "--time-scale", str(speedup), "--flight-timeout", "90"])
        printed = capsys.readouterr()
        assert code == 0, printed.out + printed.err
    finally:
        sim.terminate()
        sim.wait(timeout=30)
        sim.stdout.close()
    names, tracks, origin = [], [], GeoPoint(**data["origin"])
    for u in range(2):
        columns = _columns(tmp_path / f"l-uav{u + 1}.csv")
        for s in flown_service(columns, data, uav=u):
            assert s.served, s
            names.append(s.name)
        # each user's rate from this UAV is logged, and agrees with the channel at the logged positions
        assert all(f"rate_mbps_{n}" in columns for n in ("u1", "u2", "u3", "u4"))
        enu = geodetic_to_enu(np.column_stack([columns["lat_deg"], columns["lon_deg"],
                                               origin.alt_m + columns["alt_rel_m"]]), origin)
        tracks.append((columns["time_s"], enu))
        up = np.nonzero(enu[:, 2] > 0.5)[0]
        # the launch delay is kept: this UAV leaves the ground no earlier than planned on the fleet's clock
        assert columns["time_s"][up[0]] >= delays[u] - 0.5
    assert sorted(names) == ["u1", "u2", "u3", "u4"]
    measured = _independent_min_separation(tracks)
    assert measured >= data["separation_m"] - 0.05
    assert "separation UAV 1-2: closest" in printed.out
    reported = float(printed.out.split("separation UAV 1-2: closest ")[1].split(" m")[0])
    assert reported == pytest.approx(measured, abs=0.2)
    assert "per user (from the logs)" in printed.out
    pytest.importorskip("matplotlib")
    for u in range(2):  # each user's link over each flight, from the log (the UAV is found from the log)
        figure = tmp_path / f"l{u}.png"
        assert main(["plot", str(tmp_path / f"l-uav{u + 1}.csv"), "--report", str(report), "--out", str(figure)]) == 0
        assert figure.stat().st_size > 10_000


def test_a_fleet_whose_second_vehicle_is_missing_launches_none(tmp_path, capsys):
    """One fly for two missions, the second vehicle absent: the first is uploaded but never
    takes off (the fleet is released only when every vehicle is ready), and fly fails (exit 4)."""
    from vehicle_support import free_udp_port

    users = USERS + [(HOME.lat_deg + 0.2e-3, HOME.lon_deg - 2.2e-3)]
    user_args = [a for lat, lon in users for a in ("--user", f"{lat},{lon}")]
    assert main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}", *user_args, "--altitude", "40",
                 "--uavs", "2", "--hold-s", "4", "--then", "rtl", "--out", str(tmp_path / "f.plan")]) == 0
    capsys.readouterr()
    with sim_running(speedup=10.0) as (url, sim):
        code = main(["fly", str(tmp_path / "f-uav1.plan"), str(tmp_path / "f-uav2.plan"), "--connect",
                     f"{url},udpin://127.0.0.1:{free_udp_port()}", "--connect-timeout", "2", "--time-scale", "10"])
        _, _, alt, mode, _ = sim.sim.state_snapshot()
        armed = sim.sim._state.armed
    err = capsys.readouterr().err
    assert code == 4, err
    assert "UAV 2" in err.splitlines()[-1] and "heartbeat" in err.splitlines()[-1]
    assert not armed and alt < 0.1, (alt, mode)


def _small_city(seed):
    """Three users among tall buildings in a 500 m city (hold 4 s each, then back above home);
    the local frame's origin 30 m south-west of the vehicle's home, where the tour starts."""
    from pso_mission.model import channel as ch
    from pso_mission.model.citygen import random_city
    from pso_mission.model.endpoint import Requirement
    from pso_mission.model.world import Clearance
    from pso_mission.multi.serve import ServeProblem
    from pso_mission.multi.users import GroundUser

    rng = np.random.default_rng(seed)
    xy = rng.uniform(100, 425, (3, 2))
    world = random_city(np.random.default_rng(seed), 14, 500.0, keep_clear_m=[(30, 30, 30)] + [(x, y, 12) for x, y in xy],
                        clearance=Clearance(5, 5), height_range_m=(60, 120), coverage=0.3)
    users = tuple(GroundUser((float(x), float(y), 0.0), f"u{i + 1}") for i, (x, y) in enumerate(xy))
    return ServeProblem.of(world, (30.0, 30.0, 10.0), users, ch.preset("default"), Requirement("min_plos", 0.75), 50.0,
                           climb_limit_deg=30.0, serving_margin_m=3.0, hold_s=4.0, then="rtl", origin=_city_origin())


def _city_origin():
    from pso_mission.model.geodesy import GeoPoint, enu_to_geodetic

    lat, lon, alt = enu_to_geodetic(np.array([[-30.0, -30.0, 0.0]]), HOME)[0]
    return GeoPoint(float(lat), float(lon), float(alt))


def test_a_smoothed_city_tour_flies_clear_and_serves_each_user(tmp_path, capsys):
    """A three-user tour round buildings (legs smoothed, #15) flown on the built-in vehicle: the
    logged track (what the vehicle really flew, corners cut within the acceptance radius)
    collision-free by the independent checker, no corner stop in the mission, and every user
    served at the requirement for its hold, from the log."""
    from vehicle_support import fly_on_sim, mission_file

    from pso_mission.mavlink.missionbuild import MissionOptions, build_mission, mission_metadata
    from pso_mission.multi.flightservice import Stop, log_enu, measure_service, stops_to_metadata
    from pso_mission.planning.contract import Plan, PlanResult
    from pso_mission.multi.serve import plan_tour, tour_corner_radii

    problem = _small_city(0)
    plan = plan_tour(problem, rng=np.random.default_rng(0))
    radii = tour_corner_radii(problem.world, plan.path_enu, plan.hold_index, 2.0)
    assert not np.any(radii == 0)  # the planner's own legs have 25 corner stops in this city
    metadata = mission_metadata(Plan(problem.problem, PlanResult(plan.path_enu, "multi", True, "several users")),
                                serve="sequential", stops=stops_to_metadata(plan.services))
    mission = build_mission(plan.path_enu, problem.origin, MissionOptions(hold_s=4.0, then="rtl", speed_m_s=problem.speed_m_s),
                            world=problem.world, metadata=metadata, holds_s=plan.holds_by_path_index, corner_radius_m=radii)
    log, _ = fly_on_sim(capsys, mission_file(tmp_path, mission), tmp_path / "f.csv", speedup=40.0, flight_timeout_s=300.0,
                        acceptance_radius_m=2.0)
    columns = log.columns
    enu = log_enu(columns, problem.origin)
    airborne = enu[:, 2] > 0.5
    # Between two logged samples the vehicle flew through the waypoints it reached in between
    # (a log taken on a busy machine at 40x has samples tens of metres apart, round corners).
    waypoints = {i: np.array(pymap3d.geodetic2enu(it.lat_deg, it.lon_deg, problem.origin.alt_m + it.z,
                                                  problem.origin.lat_deg, problem.origin.lon_deg, problem.origin.alt_m))
                 for i, it in enumerate(mission.items) if (it.x != 0 or it.y != 0) and it.frame in (3, 6)}
    way = flown_way(enu[airborne], np.asarray(columns["mission_item"])[airborne], waypoints)
    assert collisions(problem.world, way) == []
    stops = [Stop(s.name, tuple(s.point_enu), s.hold_s) for s in plan.services]
    served = measure_service(columns["time_s"], enu, stops, problem.users, problem.channel, problem.requirement,
                             problem.altitude_m)
    assert [s.name for s in served] == [s.name for s in plan.services]
    for s in served:
        assert s.served and s.held_s >= 4.0 - 1.0 and s.min_plos >= 0.75, s


def test_a_fleet_whose_first_vehicle_arms_late_is_re_timed(tmp_path, capsys):
    """Two UAVs on one altitude, time-separated, UAV 1 (which UAV 2 follows) refusing to arm
    for its first seconds (the sim's ``arm_delay_s``, pre-arm checks running late): UAV 2's
    mission start follows UAV 1's real one by the planned delay instead of the wall clock, and
    every pair's separation, measured from the logs by independent interpolation, keeps the
    planned one; both logs are on the release's clock."""
    from pso_mission.model.geodesy import GeoPoint, geodetic_to_enu

    users = USERS + [(HOME.lat_deg + 0.2e-3, HOME.lon_deg - 2.2e-3)]
    user_args = [a for lat, lon in users for a in ("--user", f"{lat},{lon}")]
    out, report = tmp_path / "f.plan", tmp_path / "r.json"
    assert main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}", *user_args, "--altitude", "40",
                 "--uavs", "2", "--fleet-separation", "time", "--hold-s", "4", "--then", "rtl", "--out", str(out),
                 "--report", str(report)]) == 0
    capsys.readouterr()
    data = json.loads(report.read_text())
    delays = [u["launch_delay_s"] for u in data["uavs"]]
    assert delays[0] == 0 and delays[1] > 0
    speedup = 20.0
    late_s = 6.0  # vehicle seconds; the link retries the arm once a wall second, so it is later still
    with sim_running(speedup=speedup, arm_delay_s=late_s, heartbeat_hz=5) as (url1, _), \
            sim_running(speedup=speedup, system_id=2, heartbeat_hz=5) as (url2, _):
        code = main(["fly", str(report), "--connect", f"{url1},{url2}", "--log", str(tmp_path / "l.csv"),
                     "--time-scale", str(speedup), "--flight-timeout", "120"])
    printed = capsys.readouterr()
    assert code == 0, printed.out + printed.err
    origin = GeoPoint(**data["origin"])
    tracks, takeoff = [], []
    for u in range(2):
        columns = _columns(tmp_path / f"l-uav{u + 1}.csv")
        assert all(s.served for s in flown_service(columns, data, uav=u))
        enu = geodetic_to_enu(np.column_stack([columns["lat_deg"], columns["lon_deg"],
                                               origin.alt_m + columns["alt_rel_m"]]), origin)
        tracks.append((columns["time_s"], enu))
        # the moment it climbs past 3 m (above the take-off hover: its mission under way)
        takeoff.append(float(np.interp(3.0, enu[:, 2][: np.argmax(enu[:, 2])], columns["time_s"][: np.argmax(enu[:, 2])])))
    assert takeoff[0] >= late_s - 0.5  # UAV 1 was late on the release's clock
    assert takeoff[1] - takeoff[0] >= delays[1] - 1.0  # and UAV 2 was re-timed after it
    assert _independent_min_separation(tracks) >= data["separation_m"] - 0.05
    assert "re-timed" in printed.err
