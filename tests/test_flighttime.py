"""The flight-time model (issue #17): closed forms, properties, and the built-in vehicle against it."""

from __future__ import annotations

import doctest
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pso_mission.mavlink import flighttime as ft
from pso_mission.errors import InputError
from pso_mission.mavlink.mission import Autopilot
from pso_mission.model.geodesy import GeoPoint
from pso_mission.mavlink.missionbuild import MissionOptions, build_mission
from pso_mission.sim import SimConfig, physics
from pso_mission.vehicle.items import adapt_items, serving_index

HOME = GeoPoint(47.397742, 8.545594, 488.0)


def test_doctests():
    assert doctest.testmod(ft).failed == 0


@given(st.floats(0, 20), st.floats(0, 20), st.floats(0.2, 10), st.floats(0.2, 20))
def test_speed_change_is_the_s_curve_closed_form(v0, v1, accel, jerk):
    t, d = ft.speed_change(v0, v1, accel, jerk)
    dv = abs(v1 - v0)
    expected = dv / accel + accel / jerk if dv >= accel**2 / jerk else 2 * math.sqrt(dv / jerk)
    assert t == pytest.approx(expected, abs=1e-12)
    assert d == pytest.approx(0.5 * (v0 + v1) * t, abs=1e-9)
    # without a jerk limit: the trapezoid's ramp
    t_inf, d_inf = ft.speed_change(v0, v1, accel)
    assert t_inf == pytest.approx(dv / accel) and d_inf == pytest.approx(abs(v1**2 - v0**2) / (2 * accel))


@given(st.floats(1, 500), st.floats(1, 15), st.floats(0.5, 5))
def test_rest_to_rest_trapezoid_and_triangle(length, v_max, accel):
    p = ft.leg_profile(length, 0.0, 0.0, v_max, accel)
    if length >= v_max**2 / accel:
        assert p.duration_s == pytest.approx(length / v_max + v_max / accel, rel=1e-9)
        assert p.v_peak_m_s == pytest.approx(v_max)
    else:
        assert p.duration_s == pytest.approx(2 * math.sqrt(length / accel), rel=1e-6)
        assert p.v_peak_m_s == pytest.approx(math.sqrt(accel * length), rel=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.5, 400), st.floats(0, 12), st.floats(0, 12), st.floats(1, 12), st.floats(0.5, 5), st.floats(0.5, 10),
    st.sampled_from(["s-curve", "distance-law"]),
)
def test_leg_profile_respects_its_limits(length, v0, v1, v_max, accel, jerk, braking):
    p = ft.leg_profile(length, v0, v1, v_max, accel, jerk, braking=braking, stop_m=1.0, dt_s=0.01)
    assert p.duration_s >= length / max(v_max, v0, v1) * (1 - 1e-9) - 1.0 / max(v_max, 1e-9)
    assert np.all(p.v_m_s <= max(v_max, 0) + 1e-9)
    assert np.all(p.v_m_s >= -1e-9)
    assert np.all(np.abs(p.a_m_s2) <= accel * (1 + 1e-9))
    assert np.all(np.diff(p.s_m) >= -1e-9)
    # the distance is the integral of the speed (an independent check of the closed forms)
    assert np.trapezoid(p.v_m_s, p.t_s) == pytest.approx(p.s_m[-1], abs=0.02 * max(p.v_peak_m_s, 1) + 1e-6)
    # while speeding up, acceleration grows no faster than the jerk limit
    up = p.t_s <= p.accel_end_s
    if up.sum() > 2:
        assert np.all(np.diff(p.a_m_s2[up]) / np.diff(p.t_s[up]) <= jerk * (1 + 1e-6) + 1e-6)


paths = st.lists(
    st.tuples(st.floats(-300, 300), st.floats(-300, 300), st.floats(5, 120)), min_size=1, max_size=6
).map(lambda pts: np.vstack([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], np.array(pts)]))


@settings(max_examples=40, deadline=None)
@given(paths, st.sampled_from(["ardupilot", "px4"]), st.floats(2, 15))
def test_prediction_never_beats_the_limits(path, autopilot, speed):
    # the autopilot's setpoints (how the airframe follows them is tested below)
    limits = replace(ft.autopilot_defaults(autopilot), tracking=None)
    p = ft.predict_flight(path, limits, speed_m_s=speed)
    seg = np.diff(path, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    keep = lengths > 1e-6
    v_legs = [ft.kinematic_limit(d, min(speed, limits.max_speed_m_s), limits.climb_speed_m_s, limits.descent_speed_m_s) for d in seg[keep]]
    lower = float(np.sum(lengths[keep] / np.array(v_legs)))
    # the last tolerance metres may remain, and PX4 switches to the next point within its
    # acceptance radius (a vertical one after the take-off): those metres are cut
    cut_m = 2.0 + (limits.acceptance_radius_m + limits.vertical_acceptance_m) * max(int(keep.sum()) - 1, 0) * (autopilot == "px4")
    assert p.time_s >= lower * (1 - 1e-6) - cut_m / min(v_legs)
    assert p.time_s >= p.distance_m / min(speed, limits.max_speed_m_s) * 0 + p.time_to_serving_s - 1e-9
    # the predicted track keeps the speed limits
    vel = np.diff(p.position_enu, axis=0) / np.diff(p.t_s)[:, None]
    slack = 1.02
    assert np.all(np.hypot(vel[:, 0], vel[:, 1]) <= min(speed, limits.max_speed_m_s) * slack + 1e-6)
    assert np.all(vel[:, 2] <= limits.climb_speed_m_s * slack + 1e-6)
    assert np.all(-vel[:, 2] <= limits.descent_speed_m_s * slack + 1e-6)


@settings(max_examples=30, deadline=None)
@given(paths, st.sampled_from(["ardupilot", "px4"]), st.floats(1.1, 3.0))
def test_prediction_is_monotone_in_distance(path, autopilot, stretch):
    from hypothesis import assume

    assume(np.linalg.norm(path[-1] - path[-2]) > 5.0)  # a last leg longer than the 2 m arrival radius
    limits = ft.autopilot_defaults(autopilot)
    longer = path.copy()
    longer[-1] = path[-2] + stretch * (path[-1] - path[-2])
    a = ft.predict_flight(path, limits, speed_m_s=10.0)
    b = ft.predict_flight(longer, limits, speed_m_s=10.0)
    assert b.time_to_serving_s >= a.time_to_serving_s - 0.05
    assert b.distance_m >= a.distance_m


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_point_on_a_straight_leg_costs_almost_nothing(autopilot):
    limits = ft.autopilot_defaults(autopilot)
    straight = np.array([[0, 0, 0], [0, 0, 10], [400, 0, 10.0]])
    split = np.array([[0, 0, 0], [0, 0, 10], [200, 0, 10], [400, 0, 10.0]])
    a = ft.predict_flight(straight, limits, speed_m_s=10.0).time_to_serving_s
    b = ft.predict_flight(split, limits, speed_m_s=10.0).time_to_serving_s
    assert b == pytest.approx(a, rel=0.01)
    # a right angle there costs seconds: the vehicle slows to turn inside the radius
    corner = np.array([[0, 0, 0], [0, 0, 10], [200, 0, 10], [200, 200, 10.0]])
    assert ft.predict_flight(corner, limits, speed_m_s=10.0).time_to_serving_s > a + 1.5


def test_climb_is_limited_as_the_issue_observed_on_arducopter():
    # A 30 deg ramp at 10 m/s asks for 5 m/s up; ArduCopter climbs at WPNAV_SPEED_UP 2.5 m/s.
    limits = ft.autopilot_defaults("ardupilot")
    ramp = np.array([[0, 0, 0], [0, 0, 10], [86.6, 0, 60.0]])
    p = ft.predict_flight(ramp, limits, speed_m_s=10.0)
    climb = np.diff(p.position_enu[:, 2]) / np.diff(p.t_s)
    assert climb.max() == pytest.approx(2.5, abs=0.01)
    assert p.time_s > 60.0 / 2.5


def test_params_in_the_autopilots_units():
    ap = ft.limits_from_params("ardupilot", {"WPNAV_SPEED": 800, "WPNAV_SPEED_UP": 300, "WPNAV_RADIUS": 150, "WPNAV_ACCEL": 200})
    assert (ap.speed_m_s, ap.climb_speed_m_s, ap.acceptance_radius_m, ap.accel_m_s2) == (8.0, 3.0, 1.5, 2.0)
    assert ap.corner_accel_m_s2 == 4.0  # WPNAV_ACCEL_C 0: twice WPNAV_ACCEL
    px4 = ft.limits_from_params("px4", {"MPC_XY_CRUISE": 7, "NAV_ACC_RAD": 3, "MPC_Z_V_AUTO_UP": float("nan")})
    assert (px4.speed_m_s, px4.acceptance_radius_m, px4.climb_speed_m_s) == (7.0, 3.0, 3.0)
    line = ft.format_limits(ap)
    assert "WPNAV_SPEED=800 cm/s" in line and "(vehicle)" in line
    assert "NAV_ACC_RAD=2 m" in ft.format_limits(ft.autopilot_defaults("px4"))
    with pytest.raises(InputError, match="climb_speed_m_s"):
        ft.limits_from_params("ardupilot", {"WPNAV_SPEED_UP": 0})


SIH = {"SIH_KDV": 1.0, "SIH_MASS": 1.0}  # PX4 SITL's SIH quadrotor (sih_params.c defaults)


def test_the_airframe_drag_caps_the_speed_where_the_tilt_limit_balances_it():
    # Independent of the cascade: at steady speed the horizontal thrust at the tilt limit,
    # g tan(MPC_TILTMAX_AIR), balances the drag (KDV / mass) v; SIH's quad: 9.81 m/s at 45 deg.
    g = 9.80665
    line = np.array([[0, 0, 30.0], [1500, 0, 30.0]])
    for kdv, tilt in ((1.0, 45.0), (1.25, 35.0)):
        limits = ft.limits_from_params("px4", {**SIH, "SIH_KDV": kdv, "MPC_TILTMAX_AIR": tilt, "MPC_XY_VEL_MAX": 20})
        p = ft.predict_flight(line, limits, speed_m_s=15.0, vertical_takeoff=False)
        speed = np.hypot(*np.diff(p.position_enu[:, :2], axis=0).T) / np.diff(p.t_s)
        assert speed.max() == pytest.approx(g * math.tan(math.radians(tilt)) / kdv, rel=0.01)
    # where the tilt leaves room the vehicle gets to its cruise speed, later than its setpoint does
    limits = ft.limits_from_params("px4", {**SIH, "SIH_KDV": 0.5})
    p = ft.predict_flight(line, limits, speed_m_s=10.0, vertical_takeoff=False)
    setpoints = ft.predict_flight(line, replace(limits, tracking=None), speed_m_s=10.0, vertical_takeoff=False)
    speed = np.hypot(*np.diff(p.position_enu[:, :2], axis=0).T) / np.diff(p.t_s)
    assert speed.max() == pytest.approx(10.0, abs=0.1)
    assert p.time_to_serving_s > setpoints.time_to_serving_s


@settings(max_examples=8, deadline=None)
@given(paths)
def test_an_airframe_without_drag_flies_its_setpoints_and_drag_only_slows_it(path):
    no_drag = ft.limits_from_params("px4", {"EKF2_MCOEF": 0.0})
    setpoints = ft.predict_flight(path, replace(no_drag, tracking=None), speed_m_s=10.0).time_to_serving_s
    # (where the setpoints' velocity jumps, at a stop cut short by the acceptance radius, it lags a little)
    assert ft.predict_flight(path, no_drag, speed_m_s=10.0).time_to_serving_s == pytest.approx(setpoints, abs=0.2 + 0.02 * setpoints)
    slow = [ft.predict_flight(path, ft.limits_from_params("px4", {**SIH, "SIH_KDV": k}), speed_m_s=10.0).time_to_serving_s
            for k in (0.3, 1.0)]
    assert setpoints - 0.2 <= slow[0] <= slow[1] + 0.2


def test_energy_along_the_profile_counts_hover_and_climb():
    limits = ft.autopilot_defaults("px4")
    flat = ft.predict_flight(np.array([[0, 0, 0], [0, 0, 10], [300, 0, 10.0]]), limits, speed_m_s=10.0)
    p_hover = float(ft.rotor_power_w(np.array([0.0]))[0])
    # between hovering for the flight time and flying it all at the most power-hungry speed seen
    speeds = np.linspace(0, 10, 101)
    assert p_hover * flat.time_to_serving_s * 0.8 < flat.energy_j < float(ft.rotor_power_w(speeds).max()) * flat.time_to_serving_s + 20 * 10


# ------------------------------------------------------------ the built-in vehicle
def fly_sim_physics(path, autopilot, speed_m_s=10.0, dt_s=0.04, **config):
    """Fly ``path`` as a planned mission on the simulated vehicle's physics; time to serving (s)."""
    mission = build_mission(path, HOME, MissionOptions(autopilot=autopilot, speed_m_s=speed_m_s))
    items = adapt_items(mission, Autopilot(autopilot))
    stored = [
        physics.StoredItem(i.seq, int(i.frame), int(i.command), int(i.current), int(i.autocontinue), i.param1,
                           i.param2, i.param3, i.param4, i.x, i.y, i.z, 0)
        for i in items
    ]
    cfg = SimConfig(home=HOME, autopilot=Autopilot(autopilot), **config)
    s = physics.SimState(HOME.lat_deg, HOME.lon_deg, 0.0, speed_m_s=cfg.cruise_speed_m_s)
    s.armed, s.in_air, s.mode, s.mission = True, True, "mission", stored
    target = serving_index(items)
    end = physics._to_enu(cfg, items[target].lat_deg, items[target].lon_deg, items[target].z)
    t, top_speed, top_climb = 0.0, 0.0, 0.0
    while t < 600:
        physics.step(s, cfg, dt_s)
        t += dt_s
        vx, vy, vz = s.vel_enu
        top_speed, top_climb = max(top_speed, math.hypot(vx, vy)), max(top_climb, vz)
        if s.current_seq >= target and np.linalg.norm(np.array(s.pos_enu) - end) <= 2.0:
            return t, top_speed, top_climb
    raise AssertionError("the simulated vehicle did not reach the serving point")


MISSIONS = {
    "flat": np.array([[0, 0, 0], [0, 0, 20], [150, 60, 20.0]]),
    "climbing": np.array([[0, 0, 0], [0, 0, 10], [60, 0, 44.6], [160, 0, 44.6]]),
    "corners": np.array([[0, 0, 0], [0, 0, 15], [40, 0, 15], [40, 40, 15], [80, 40, 15], [80, 80, 15], [120, 80, 15.0]]),
}


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
@pytest.mark.parametrize("name", sorted(MISSIONS))
def test_the_built_in_vehicle_flies_as_predicted(name, autopilot):
    path = MISSIONS[name]
    limits = SimConfig(autopilot=Autopilot(autopilot)).flight_limits()
    predicted = ft.predict_flight(path, limits, speed_m_s=10.0).time_to_serving_s
    flown, top_speed, top_climb = fly_sim_physics(path, autopilot)
    assert abs(predicted - flown) / flown <= 0.05
    assert top_speed <= 10.0 + 1e-6 and top_climb <= limits.climb_speed_m_s + 1e-6
    assert flown > ft.predict_flight(path, limits, speed_m_s=10.0).distance_m / 10.0


def test_the_built_in_vehicle_alone_matches_the_trapezoid():
    # Independent of the predictor: one level leg from rest to rest at 2 m/s^2, no jerk limit.
    import pymap3d

    from pso_mission.mavlink.mission import MavCmd, deg_to_e7

    lat, lon, _ = pymap3d.enu2geodetic(200.0, 0.0, 0.0, HOME.lat_deg, HOME.lon_deg, 0.0)
    items = [
        physics.StoredItem(0, 2, int(MavCmd.DO_CHANGE_SPEED), 1, 1, 1.0, 10.0, -1.0, 0.0, 0, 0, 0.0, 0),
        physics.StoredItem(1, 3, int(MavCmd.NAV_LOITER_UNLIM), 0, 1, 0, 0, 0, 0, deg_to_e7(float(lat)), deg_to_e7(float(lon)), 20.0, 0),
    ]
    cfg = SimConfig(home=HOME, autopilot=Autopilot.ARDUPILOT, accel_m_s2=2.0, jerk_m_s3=math.inf)
    s = physics.SimState(HOME.lat_deg, HOME.lon_deg, 20.0)
    s.armed, s.in_air, s.mode, s.mission = True, True, "mission", items
    t, dt, top = 0.0, 0.01, 0.0
    while float(np.hypot(s.pos_enu[0] - 200.0, s.pos_enu[1]) if s.pos_enu else 200.0) > 2.0 and t < 100:
        physics.step(s, cfg, dt)
        t += dt
        top = max(top, math.hypot(*s.vel_enu[:2]))
    expected = 200 / 10.0 + 10.0 / 2.0 - math.sqrt(2 * 2.0 / 2.0)  # the last 2 m are the serving tolerance
    assert t == pytest.approx(expected, abs=0.05)
    assert top == pytest.approx(10.0, abs=1e-6)


def test_plan_connect_and_fly_predict_with_the_vehicles_own_parameters(tmp_path, capsys):
    """``plan --connect`` and ``fly`` read the vehicle's parameters (a slow climb here) and predict with them;
    flown on the built-in vehicle, the summary's error is small."""
    import json
    import re

    from vehicle_support import sim_running

    from pso_mission.cli import main

    mission_file, report_file = tmp_path / "m.plan", tmp_path / "r.json"
    climb_m_s = 1.5  # MPC_Z_V_AUTO_UP on the vehicle; PX4's default is 3
    with sim_running(home=HOME, speedup=5.0, position_hz=25.0, climb_speed_m_s=climb_m_s) as (url, _sim):
        code = main(["plan", "--connect", url, "--user", "47.3995,8.5475", "--out", str(mission_file),
                     "--report", str(report_file)])
        out = capsys.readouterr()
        assert code == 0, out.err
        assert f"flight-time model px4 (vehicle): MPC_XY_CRUISE=5 m/s" in out.out
        assert f"MPC_Z_V_AUTO_UP={climb_m_s:g} m/s" in out.out
        assert "s on PX4 (the vehicle's parameters)" in out.out and "s on ArduCopter (default parameters)" in out.out
        report = json.loads(report_file.read_text())
        assert (report["predicted_px4_parameters"], report["predicted_ardupilot_parameters"]) == ("vehicle", "defaults")
        # independent of the model: the climb alone takes the serving height over the vehicle's climb limit
        serving_height_m = report["endpoint_enu"][2]
        assert report["predicted_px4_time_to_serving_s"] >= serving_height_m / climb_m_s
        code = main(["fly", str(mission_file), "--connect", url, "--time-scale", "5"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert f"flight-time model px4 (vehicle): MPC_XY_CRUISE=5 m/s" in out.err  # read at fly time, printed
    assert f"MPC_Z_V_AUTO_UP={climb_m_s:g} m/s" in out.err
    line = next(line for line in out.out.splitlines() if line.startswith("to serving point:"))
    predicted, flown, error = (float(x) for x in re.search(r"predicted ([\d.]+) s, flown ([\d.]+) s .*error ([-+\d.]+) %", line).groups())
    print(line)
    assert flown >= (serving_height_m - 3.0) / climb_m_s  # fly's own take-off climbs the first metres
    # The printed times are rounded to 0.1 s: over ~40 s that moves the error by up to 0.3 points.
    assert error == pytest.approx(100 * (predicted - flown) / flown, abs=0.5)
    assert abs(error) <= 5.0


def test_the_report_carries_the_papers_figures_and_the_predicted_flight(tmp_path, capsys):
    import json

    from pso_mission.cli import main

    report_file = tmp_path / "r.json"
    assert main(["plan", "--scenario", "paper-1", "--report", str(report_file)]) == 0
    out = capsys.readouterr().out
    assert "pred. s ArduCopter" in out and "pred. s PX4" in out
    report = json.loads(report_file.read_text())
    assert report["time_s"] == pytest.approx(report["distance_m"] / report["plan"]["problem"]["speed_m_s"])  # the paper's
    for autopilot in ("ardupilot", "px4"):
        predicted = {k[len(f"predicted_{autopilot}_"):]: v for k, v in report.items() if k.startswith(f"predicted_{autopilot}_")}
        limits = ft.autopilot_defaults(autopilot)
        # never faster than the path at the autopilot's own speed cap
        assert predicted["time_to_serving_s"] > report["distance_m"] / limits.max_speed_m_s
        assert predicted["flight_time_s"] >= predicted["time_to_serving_s"] - 1e-9
        assert predicted["energy_profile_j"] > float(ft.rotor_power_w(np.array([0.0]))[0]) * 0.5 * predicted["time_to_serving_s"]


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_batch_time_agrees_with_the_model_on_a_long_leg_and_ranks_dense_paths_slower(autopilot):
    limits = ft.autopilot_defaults(autopilot)
    straight = np.array([[0, 0, 30.0], [600, 0, 30.0]])
    model = ft.predict_flight(straight, limits, speed_m_s=10.0, vertical_takeoff=False).time_s
    assert float(ft.batch_time_s(straight, limits, 10.0)) == pytest.approx(model, rel=0.03)
    # the same line through 60 points 10 m apart: slower on both autopilots, and the cost says so
    dense = np.column_stack([np.linspace(0, 600, 61), np.zeros(61), np.full(61, 30.0)])
    bent = dense + np.column_stack([np.zeros(61), 2.0 * (np.arange(61) % 2), np.zeros(61)])
    assert float(ft.batch_time_s(bent, limits, 10.0)) > float(ft.batch_time_s(straight, limits, 10.0))
    assert ft.predict_flight(bent, limits, speed_m_s=10.0, vertical_takeoff=False).time_s > model
    batch = np.stack([straight[[0, 0, 1]], bent[[0, 30, 60]]])
    assert ft.batch_time_s(batch, limits, 10.0).shape == (2,)


def test_swarm_objective_time_plans_a_feasible_path_and_is_checked():
    from independent import collisions

    from pso_mission.cli import main
    from pso_mission.errors import InputError as _InputError
    from pso_mission.planners import plan
    from pso_mission.planning.scenario import load_scenario

    problem = load_scenario("paper-2").problem
    result = plan(problem, "swarm", rng=0, options={"objective": "time", "autopilot": "ardupilot", "n_iterations": 5})
    assert result.success and problem.service_region.satisfied(result.path_enu[-1:])[0]
    assert collisions(problem.world, result.path_enu) == []
    with pytest.raises(_InputError, match="objective"):
        plan(problem, "swarm", rng=0, options={"objective": "speed"})
    assert main(["plan", "--scenario", "paper-2", "--planner", "paper", "--objective", "time"]) == 2


def test_objective_time_is_never_slower_than_the_papers_energy_by_the_model(autopilot="ardupilot"):
    # paper-3 on ArduCopter was 2 s slower with objective=time (its fast estimate misranked the routes);
    # judged as the mission flies it, the time objective's route must not lose to the energy one's.
    from pso_mission.planners import plan
    from pso_mission.planning.scenario import load_scenario
    from pso_mission.planning.trajectory import TrajectoryOptions, build_trajectory

    problem = load_scenario("paper-3").problem
    limits = ft.autopilot_defaults(autopilot)

    def predicted_s(options):
        result = plan(problem, "swarm", rng=0, options={**options, "n_iterations": 10})
        flown = build_trajectory(result.path_enu, problem.world, TrajectoryOptions(climb_limit_deg=problem.climb_limit_deg))
        return ft.predict_flight(flown.path_enu, limits, speed_m_s=problem.speed_m_s).time_to_serving_s

    assert predicted_s({"objective": "time", "autopilot": autopilot}) <= predicted_s({"objective": "energy"}) + 1e-6


def _trapezoid_s(length_m: float, v: float, a: float) -> float:
    """Rest-to-rest time over a leg long enough to reach ``v`` at constant acceleration ``a``."""
    assert length_m >= v * v / a
    return length_m / v + v / a


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_hold_stops_the_vehicle_and_waits_by_its_autopilots_clock(autopilot):
    """Holds (NAV_LOITER_TIME, a tour's users) against the trapezoid's closed form (issue #17).

    On a straight line the vehicle would pass the inner point at cruise speed; a hold makes
    both legs rest-to-rest. ArduCopter starts the clock at rest on the point; PX4 when it
    is NAV_ACC_RAD out, braking at constant ``a`` from there: ``sqrt(2 R / a)`` before rest.
    """
    lim = replace(ft.autopilot_defaults(autopilot), jerk_m_s3=math.inf, vertical_jerk_m_s3=math.inf, tracking=None)
    v, a, hold = 10.0, lim.accel_m_s2, 12.0
    path = np.array([[0.0, 0.0, 30.0], [120.0, 0.0, 30.0], [300.0, 0.0, 30.0]])
    moving = _trapezoid_s(120.0, v, a) + _trapezoid_s(180.0, v, a)
    head_start = 0.0 if autopilot == "ardupilot" else math.sqrt(2.0 * lim.acceptance_radius_m / a)
    held = ft.predict_flight(path, lim, speed_m_s=v, vertical_takeoff=False, holds_s={1: hold})
    assert held.time_s == pytest.approx(moving + hold - head_start, abs=0.05)
    passing = ft.predict_flight(path, lim, speed_m_s=v, vertical_takeoff=False)
    assert passing.time_s == pytest.approx(300.0 / v + v / a, abs=0.05)  # no stop at all without the hold
    # the predicted track stands on the point for the hold, less PX4's head start (within 1 mm: +-0.06 s)
    at_point = np.linalg.norm(held.position_enu - path[1], axis=1) < 1e-3
    assert float(np.count_nonzero(at_point)) * 0.02 == pytest.approx(hold - head_start, abs=0.15)
    # a hold at the serving point comes after the serving: it changes nothing
    assert ft.predict_flight(path, lim, speed_m_s=v, vertical_takeoff=False, holds_s={2: hold}).time_s == passing.time_s


def test_a_px4_hold_shorter_than_its_braking_only_stops_the_vehicle():
    lim = replace(ft.autopilot_defaults("px4"), jerk_m_s3=math.inf, vertical_jerk_m_s3=math.inf, tracking=None)
    path = np.array([[0.0, 0.0, 30.0], [120.0, 0.0, 30.0], [300.0, 0.0, 30.0]])
    short = ft.predict_flight(path, lim, speed_m_s=10.0, vertical_takeoff=False, holds_s={1: 0.5})  # braking: 1.15 s
    assert short.time_s == pytest.approx(_trapezoid_s(120.0, 10.0, 3.0) + _trapezoid_s(180.0, 10.0, 3.0), abs=0.05)


def test_holds_from_the_mission_start_are_counted_on_the_planned_path():
    """``predict_from_mission_start`` takes the holds by the planned path's indices (ground, take-off top, ...)."""
    lim = replace(ft.autopilot_defaults("ardupilot"), tracking=None)
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [80.0, 0.0, 30.0], [160.0, 60.0, 30.0], [0.0, 0.0, 30.0]])
    base = ft.predict_from_mission_start(path, lim, speed_m_s=10.0, start_alt_m=2.0)
    one = ft.predict_from_mission_start(path, lim, speed_m_s=10.0, start_alt_m=2.0, holds_s={3: 7.0})
    two = ft.predict_from_mission_start(path, lim, speed_m_s=10.0, start_alt_m=2.0, holds_s={3: 7.0, 2: 5.0})
    # on the point within 1 mm: the hold plus the S-curve's last and first mm (s = J t^3 / 6 each way)
    corner = np.linalg.norm(one.position_enu - path[3], axis=1) < 1e-3
    creep_s = 2.0 * (6.0 * 1e-3 / lim.jerk_m_s3) ** (1.0 / 3.0)
    assert float(np.count_nonzero(corner)) * 0.02 == pytest.approx(7.0 + creep_s, abs=0.1)
    assert one.time_to_serving_s > base.time_to_serving_s + 7.0 - 0.05
    assert two.time_to_serving_s > one.time_to_serving_s + 5.0 - 0.05
    with pytest.raises(InputError):
        ft.predict_flight(path, lim, holds_s={1: -1.0})


def test_fly_finds_the_tours_holds_on_the_planned_path_in_mission_order():
    """``fly``'s prediction takes each NAV_LOITER_TIME item at the path point it serves (a revisited point: the later visit)."""
    from pso_mission.cli.vehicle import _mission_holds
    from pso_mission.mavlink.mission import MavCmd, MavFrame, Mission, MissionItem
    from pso_mission.model.geodesy import enu_to_geodetic

    path = np.array([[0, 0, 0], [0, 0, 10], [50, 0, 30], [100, 40, 30], [150, 0, 30], [100, 40.5, 30], [0, 0, 30.]])

    def loiter(seq, enu, seconds):
        lat, lon, _ = enu_to_geodetic(np.array([enu], dtype=float), HOME)[0]
        return MissionItem(seq, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_LOITER_TIME, param1=seconds,
                           x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=30.0)

    def waypoint(seq, enu):
        return replace(loiter(seq, enu, 0.0), command=MavCmd.NAV_WAYPOINT)

    items = (waypoint(0, path[2]), loiter(1, path[3], 10.0), loiter(2, path[4], 5.0), loiter(3, path[5], 8.0), waypoint(4, path[6]))
    mission = Mission(items=items, home=HOME)
    assert _mission_holds(mission, path, HOME) == {3: 10.0, 4: 5.0, 5: 8.0}
    assert _mission_holds(mission, path, None) == {}
