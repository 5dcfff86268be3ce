"""The flight supervisor's parts (#11 items 1, 3, 4, 5, 6): preflight, clearance watch, measured
service, interruption, and the vehicle commands' files, on the built-in vehicle where it flies."""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import signal
import threading

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from vehicle_support import HOME, line_mission, mission_file, plan_metadata, sim_running, wait_until

from pso_mission.cli import main
from pso_mission.vehicle.clearance_watch import ClearanceWatch
from pso_mission.mavlink.mission import Mission
from pso_mission.model.geodesy import GeoPoint
from pso_mission.vehicle.service import held_share
from pso_mission.vehicle.preflight import preflight_problems, PreflightOptions
from pso_mission.vehicle.status import VehicleStatus
from pso_mission.model.world import Clearance, Cylinder, World, rectangle

SPEEDUP = 20.0


def run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


# ------------------------------------------------------------------ measured service
@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.01, 3.0), st.booleans()), min_size=1, max_size=30),
       st.floats(0.0, 20.0), st.floats(0.1, 30.0))
def test_held_share_is_the_time_weighted_share_of_the_window(steps, start, length):
    times = np.cumsum([dt for dt, _ in steps])
    met = [m for _, m in steps]
    end = start + length
    # Independent: a fine grid, each instant taking the last sample at or before it.
    grid = np.linspace(start, end, 20001)[:-1] + length / 40000
    idx = np.searchsorted(times, grid, side="right") - 1
    held = np.where(idx >= 0, np.array(met)[np.clip(idx, 0, None)], False)
    assert held_share(times, met, start, end) == pytest.approx(held.mean(), abs=2e-3)


# ------------------------------------------------------------------ clearance watch
ORIGIN = GeoPoint(47.0, 8.0, 400.0)
BLOCK = rectangle((0.0, 0.0), (20.0, 10.0), 30.0)   # x in [-10, 10], y in [-5, 5], 30 m high
MAST = Cylinder((40.0, 0.0), 2.0, 50.0)


def _analytic_clearance(p):
    dx = max(abs(p[0]) - 10.0, 0.0)
    dy = max(abs(p[1]) - 5.0, 0.0)
    block = max(math.hypot(dx, dy), p[2] - 30.0)
    mast = max(max(math.hypot(p[0] - 40.0, p[1]) - 2.0, 0.0), p[2] - 50.0)
    return min(block, mast)


@settings(max_examples=80, deadline=None)
@given(st.floats(-30, 70), st.floats(-30, 30), st.floats(0.5, 70), st.floats(0.5, 6))
def test_watch_measures_the_clearance_kept_and_the_margin_like_the_band(x, y, z, margin):
    world = World.of([BLOCK, MAST], Clearance(5.0, 5.0))
    watch = ClearanceWatch(world, ORIGIN, margin)
    reading = watch.judge_enu(np.array([x, y, z]))
    assert reading.clearance_m == pytest.approx(_analytic_clearance((x, y, z)), abs=1e-6)
    # Too close = inside the obstacles grown by the margin: the world's own band test.
    inside = bool(World.of([BLOCK, MAST], Clearance(margin, margin)).points_blocked(np.array([[x, y, z]]))[0])
    if abs(_analytic_clearance((x, y, z)) - margin) > 1e-6:
        assert reading.too_close == inside


def test_watch_default_margin_is_half_the_planned_clearance_and_geodetic_input_lines_up():
    from pso_mission.model.geodesy import enu_to_geodetic

    watch = ClearanceWatch(World.of([BLOCK], Clearance(6.0, 4.0)), ORIGIN)
    assert watch.margin_m == (3.0, 2.0)
    lat, lon, _ = enu_to_geodetic(np.array([[13.0, 0.0, 0.0]]), ORIGIN)[0]
    reading = watch.judge(lat, lon, ORIGIN.alt_m + 10.0)
    assert reading.clearance_m == pytest.approx(3.0, abs=0.01) and reading.obstacle == 0


def test_watch_judges_the_way_between_samples_round_the_waypoints_passed_not_the_chord():
    # Round the block's corner (10, 5): from 8 m off its east face to 7 m off its north face,
    # via a waypoint 7 m off each; the chord between the two samples runs over the corner.
    watch = ClearanceWatch(World.of([BLOCK], Clearance(5.0, 5.0)), ORIGIN)
    a, corner, b = np.array([18.0, -3.0, 10.0]), np.array([17.0, 12.0, 10.0]), np.array([3.0, 12.0, 10.0])
    via = watch.judge_leg(a, b, [corner])
    chord = watch.judge_leg(a, b)
    # Independently: the clearance along each way, analytically, sampled finely.
    t = np.linspace(0, 1, 2001)[:, None]
    def block(p):
        return max(math.hypot(max(abs(p[0]) - 10.0, 0.0), max(abs(p[1]) - 5.0, 0.0)), p[2] - 30.0)

    def along(p, q):
        return min(block(x) for x in p + t * (q - p))

    assert via.clearance_m == pytest.approx(min(along(a, corner), along(corner, b)), abs=0.01)
    assert chord.clearance_m == pytest.approx(along(a, b), abs=0.26)  # judged every 0.5 m
    assert not via.too_close and chord.too_close and via.unjudged_m == 0.0
    # A way of unknown shape (the mission went back): a straight line while within twice the
    # margin of a sample, else the end sample only, its length reported.
    unknown = watch.judge_leg(a, b, None)
    assert unknown.unjudged_m == pytest.approx(float(np.linalg.norm(b - a)))
    assert unknown.clearance_m == pytest.approx(block(b), abs=1e-6) and not unknown.too_close
    near = np.array([16.0, -4.0, 10.0])
    short = watch.judge_leg(near, near + [0.0, 4.0, 0.0], None)
    assert short.unjudged_m == 0.0 and short.clearance_m == pytest.approx(6.0, abs=0.01)


def test_passed_waypoints_are_the_positional_items_between_two_current_items():
    from pso_mission.mavlink.mission import MavCmd, MavFrame, MissionItem
    from pso_mission.model.geodesy import enu_to_geodetic
    from pso_mission.vehicle.flight import _passed_enu

    watch = ClearanceWatch(World.of([BLOCK], Clearance(5.0, 5.0)), ORIGIN)
    enu = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 10.0], [16.0, 11.0, 10.0], [0.0, 25.0, 10.0]])
    geo = enu_to_geodetic(enu, ORIGIN)
    items = [MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_TAKEOFF, z=10.0),
             MissionItem(1, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, x=round(geo[1, 0] * 1e7), y=round(geo[1, 1] * 1e7), z=10.0),
             MissionItem(2, MavFrame.MISSION, MavCmd.DO_CHANGE_SPEED, param2=5.0),
             MissionItem(3, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, x=round(geo[2, 0] * 1e7), y=round(geo[2, 1] * 1e7), z=10.0),
             MissionItem(4, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, x=round(geo[3, 0] * 1e7), y=round(geo[3, 1] * 1e7), z=10.0)]
    here = enu[1]
    assert _passed_enu(items, 3, 3, here, watch, ORIGIN) == ()
    assert _passed_enu(items, 4, 3, here, watch, ORIGIN) is None and _passed_enu(items, -1, 3, here, watch, ORIGIN) is None
    passed = np.array(_passed_enu(items, 0, 4, here, watch, ORIGIN))  # take-off at no position: skipped
    assert passed == pytest.approx(enu[1:3], abs=0.02)


# ------------------------------------------------------------------ preflight
def _status(**kw):
    base = dict(autopilot="px4", url="udpin://x", armed=False, in_air=False, landed_state="ON_GROUND",
                flight_mode="HOLD", position=HOME, alt_rel_m=0.0, home=HOME, gps_fix="FIX_3D", satellites=10)
    base.update(kw)
    return VehicleStatus(**base)


@pytest.mark.parametrize("change, needle", [
    (dict(armed=True), "already armed"),
    (dict(in_air=True, landed_state="IN_AIR", armed=True, alt_rel_m=40.0), "already in the air (mode HOLD, 40 m above home)"),
    (dict(gps_fix="FIX_2D", satellites=4), "no 3-D position fix (GPS FIX_2D, 4 satellites)"),
    (dict(position=None), "reports no position"),
    (dict(home=None), "no home position yet"),
    (dict(home=GeoPoint(HOME.lat_deg, HOME.lon_deg + 1e-4, HOME.alt_m)), "8 m from the mission's planned home"),
    # landed away from home (a land at the serving point) with the old home still set: it would
    # take off where it stands, a place the mission was never checked from
    (dict(position=GeoPoint(HOME.lat_deg, HOME.lon_deg + 1e-4, HOME.alt_m)), "stands 8 m from the mission's planned home"),
])
def test_preflight_refuses_with_one_line_naming_the_fix(change, needle):
    mission = Mission(items=(), home=HOME)
    problems = preflight_problems(_status(**change), mission)
    assert problems and needle in problems[0] and "\n" not in problems[0]
    assert preflight_problems(_status(), mission) == []


def test_preflight_in_air_only_when_asked_and_home_tolerance_is_an_option():
    mission = Mission(items=(), home=HOME)
    flying = _status(armed=True, in_air=True, landed_state="IN_AIR", alt_rel_m=30.0)
    assert preflight_problems(flying, mission, PreflightOptions(in_air=True)) == []
    off = _status(home=GeoPoint(HOME.lat_deg, HOME.lon_deg + 1e-4, HOME.alt_m))
    assert preflight_problems(off, mission, PreflightOptions(home_tolerance_m=10.0)) == []


# ------------------------------------------------------------------ on the built-in vehicle
def _user_at(lat_offset_deg):
    return {"lat_deg": HOME.lat_deg + lat_offset_deg, "lon_deg": HOME.lon_deg, "alt_m": HOME.alt_m}


def _planned(mission, user, obstacles=(), clearance_m=5.0):
    """``mission`` with the plan contract of a problem with these obstacles and clearance."""
    from pso_mission.planning.contract import Plan

    meta = plan_metadata(user, obstacles=obstacles)
    plan = Plan.from_dict(meta["plan"])
    world = World.of(list(plan.problem.world.obstacles), Clearance(clearance_m, clearance_m))
    from dataclasses import replace

    plan = Plan(replace(plan.problem, world=world), plan.result, plan.trajectory)
    return Mission(items=mission.items, home=mission.home, metadata={"plan": plan.to_dict()})


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def test_a_vehicle_coming_closer_than_the_margin_is_told_to_hold_and_fly_fails(tmp_path):
    # The line goes north from home; a mast stands 3 m east of it (1 m radius): the path
    # passes 2 m from it, inside half of the 5 m clearance the mission claims.
    mast = Cylinder((3.0, 25.0), 1.0, 100.0)
    mission = _planned(line_mission(2, spacing_deg=2.5e-4, alt_m=8.0, speed_m_s=8.0), _user_at(5e-4), [mast])
    path, log = mission_file(tmp_path, mission), tmp_path / "f.csv"
    with sim_running(speedup=SPEEDUP, heartbeat_hz=10.0) as (url, sim):
        code, out, err = run(["fly", path, "--connect", url, "--time-scale", str(SPEEDUP), "--log", str(log),
                              "--flight-timeout", "60"])
        lat, lon, alt, mode, _ = sim.sim.state_snapshot()
    assert code == 4
    breach = [line for line in err.splitlines() if "clearance breach" in line]
    assert len(breach) >= 1 and "commanding a hold" in breach[0]
    assert mode == "hold" and alt > 5.0, "holding in the air where it was stopped"
    assert "minimum clearance: " in out
    flown_min = float(next(line for line in out.splitlines() if line.startswith("minimum clearance")).split()[2])
    assert flown_min < 2.5
    rows = _rows(log)
    assert rows, "the log is kept"
    # Independently: the closest logged sample to the mast (analytic distance to the cylinder).
    import pymap3d

    closest = min(
        math.hypot(*(np.array(pymap3d.geodetic2enu(float(r["lat_deg"]), float(r["lon_deg"]), HOME.alt_m,
                                                   HOME.lat_deg, HOME.lon_deg, HOME.alt_m)[:2]) - [3.0, 25.0])) - 1.0
        for r in rows if float(r["alt_rel_m"]) > 0.5
    )
    # The watch judges the way between samples too: at most the closest sample, and the
    # straight line north passes the mast's surface at 3 - 1 = 2 m.
    assert flown_min <= closest + 0.05
    assert flown_min == pytest.approx(2.0, abs=0.3)


def test_geojson_style_missions_fill_ray_blocked_from_their_own_obstacles(tmp_path):
    # No scenario in the metadata, only the plan's obstacles: a tower between user and path.
    tower = Cylinder((15.0, 30.0), 3.0, 40.0)
    user = {"lat_deg": HOME.lat_deg + 2.7e-4, "lon_deg": HOME.lon_deg + 4e-4, "alt_m": HOME.alt_m}
    mission = _planned(line_mission(2, spacing_deg=2.5e-4, alt_m=8.0, speed_m_s=8.0), user, [tower], clearance_m=1.0)
    path, log = mission_file(tmp_path, mission), tmp_path / "f.csv"
    with sim_running(speedup=SPEEDUP, heartbeat_hz=10.0) as (url, _sim):
        code, out, err = run(["fly", path, "--connect", url, "--time-scale", str(SPEEDUP), "--log", str(log),
                              "--serve-s", "1", "--min-share", "0"])
    assert code == 0, err
    values = {r["ray_blocked"] for r in _rows(log)}
    assert values <= {"0", "1"} and "" not in values


def _fly_interrupted(tmp_path, on_interrupt, sig):
    mission = line_mission(3, spacing_deg=5e-4, alt_m=10.0, speed_m_s=5.0, metadata=plan_metadata(_user_at(1.5e-3)))
    path, log = mission_file(tmp_path, mission), tmp_path / "f.csv"
    with sim_running(speedup=4.0, heartbeat_hz=10.0) as (url, sim):
        def interrupt():
            if wait_until(lambda: sim.sim.state_snapshot()[2] > 5.0, 30.0):
                os.kill(os.getpid(), sig)

        timer = threading.Thread(target=interrupt, daemon=True)
        timer.start()
        code, out, err = run(["fly", path, "--connect", url, "--time-scale", "4", "--log", str(log),
                              "--on-interrupt", on_interrupt, "--flight-timeout", "120"])
        timer.join(5)
        mode = sim.sim.state_snapshot()[3]
    return code, out, err, mode, log


@pytest.mark.parametrize("on_interrupt, sig, mode, said", [
    ("hold", signal.SIGINT, "hold", "holding position"),
    ("rtl", signal.SIGTERM, "rtl", "returning to launch"),
])
def test_interruption_leaves_the_vehicle_as_asked_says_so_and_keeps_the_log(tmp_path, on_interrupt, sig, mode, said):
    code, out, err, got_mode, log = _fly_interrupted(tmp_path, on_interrupt, sig)
    assert code == 130
    assert f"interrupted: the vehicle is {said}" in err
    assert got_mode in ((mode, "land") if mode == "rtl" else (mode,))
    assert _rows(log), "the log is kept"


def test_in_air_flies_on_from_where_the_vehicle_is_only_when_the_way_is_clear(tmp_path):
    base = line_mission(2, spacing_deg=1.5e-4, alt_m=6.0, speed_m_s=10.0)
    clear = mission_file(tmp_path, _planned(base, _user_at(3e-4)), "clear.plan")
    # A wall across the way back from the serving point (33 m north) to the take-off point.
    wall = rectangle((0.0, 16.0), (40.0, 2.0), 30.0)
    blocked = mission_file(tmp_path, _planned(base, _user_at(3e-4), [wall], clearance_m=1.0), "blocked.plan")
    with sim_running(speedup=SPEEDUP, heartbeat_hz=10.0) as (url, sim):
        assert run(["fly", clear, "--connect", url, "--time-scale", str(SPEEDUP), "--serve-s", "1"])[0] == 0
        code, out, err = run(["fly", blocked, "--connect", url, "--time-scale", str(SPEEDUP), "--serve-s", "1",
                              "--in-air"])
        assert code == 4 and "crosses obstacle(s) [0]" in err
        code, out, err = run(["fly", clear, "--connect", url, "--time-scale", str(SPEEDUP), "--serve-s", "1", "--in-air"])
        assert code == 0, err
        assert "reached the serving point" in out


def test_service_that_does_not_hold_fails_with_the_share(tmp_path):
    # The user 300 m from the hold at 6 m: the requirement never holds there.
    mission = line_mission(2, spacing_deg=1.5e-4, alt_m=6.0, speed_m_s=10.0, metadata=plan_metadata(_user_at(3e-3)))
    path = mission_file(tmp_path, mission)
    with sim_running(speedup=SPEEDUP, heartbeat_hz=10.0) as (url, _sim):
        code, out, err = run(["fly", path, "--connect", url, "--time-scale", str(SPEEDUP), "--serve-s", "4"])
    assert code == 4
    assert "the requirement held only 0.0 % of the hold (needed 90 %)" in err
    assert "service at hold:   0.0 % of 4.0 s (needed 90 %)" in out


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_downloaded_missions_load_in_mavsdk_importers_and_mavwp(tmp_path, autopilot):
    from pymavlink import mavwp
    from test_files import _mavsdk_importer

    from pso_mission.mavlink.mission import Autopilot, deg_to_e7

    mission = line_mission(3, spacing_deg=2e-4, alt_m=12.3)
    up = mission_file(tmp_path, mission)
    with sim_running(autopilot=Autopilot(autopilot), speedup=SPEEDUP, heartbeat_hz=10.0) as (url, _sim):
        assert run(["upload", up, "--connect", url])[0] == 0
        for name in ("back.plan", "back.waypoints"):
            code, out, err = run(["download", str(tmp_path / name), "--connect", url])
            assert code == 0, err
    sdk, plugin = _mavsdk_importer(3 if autopilot == "ardupilot" else 12)
    try:
        plan_items = list(plugin.import_qgroundcontrol_mission(str(tmp_path / "back.plan")).mission_items)
        wp_items = list(plugin.import_mission_planner_mission(str(tmp_path / "back.waypoints")).mission_items)
    finally:
        sdk.destroy()
    skip_plan = 1 if autopilot == "ardupilot" else 0
    skip_wp = 2 if autopilot == "ardupilot" else 1
    for got in (plan_items[skip_plan:], wp_items[skip_wp:]):
        positions = [(i.x, i.y) for i in got if i.x or i.y]
        want = [(i.x, i.y) for i in mission.items if i.x or i.y]
        assert positions[-len(want):] == want
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "back.waypoints")) >= len(mission.items) + 1
    assert deg_to_e7(loader.wp(loader.count() - 1).x) == mission.items[-1].x


def test_the_flight_time_out_runs_from_the_start_not_through_a_fleet_gate_wait():
    """A vehicle waiting at the start's gate (a fleet member behind a late predecessor) is not
    flying yet: a 6 s wait there with a 4 s flight time-out still flies and serves."""
    import asyncio
    import time

    from pso_mission.vehicle import LinkOptions, VehicleLink
    from pso_mission.vehicle.flight import FlightOptions, fly

    mission = line_mission(2, spacing_deg=1.5e-4, alt_m=6.0, speed_m_s=10.0, metadata=plan_metadata(_user_at(3e-4)))
    waited: list[float] = []

    async def gate(link, report):
        await link.verify_unchanged(report)
        t0 = time.monotonic()
        await asyncio.sleep(6.0)
        waited.append(time.monotonic() - t0)

    async def go(url):
        options = LinkOptions(connect_timeout_s=10.0, transfer_timeout_s=10.0, retries=2, retry_delay_s=0.2)
        async with await VehicleLink.connect(url, options) as link:
            return await fly(link, mission, FlightOptions(timeout_s=4.0, time_scale=SPEEDUP, serve_s=1.0, min_share=0.0),
                             verify_before_start=gate)

    with sim_running(speedup=SPEEDUP, heartbeat_hz=10.0) as (url, _sim):
        outcome = asyncio.run(go(url))
    assert waited and waited[0] >= 6.0 > 4.0
    assert outcome.success, outcome.reason
