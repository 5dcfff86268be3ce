"""One model per autopilot: the builder, the verifier and the built-in vehicle use the same one.

The facts the model encodes are checked against the autopilots' own sources and SITL
observations (AUTOPILOT-NOTES.md, docs/bridge.md), not against the model's output.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from vehicle_support import HOME, line_mission, sim_running

from pso_mission.mavlink.autopilot import f32, model_for
from pso_mission.cli import main
from pso_mission.mavlink.files import read_mission
from pso_mission.mavlink.mission import Autopilot, FenceZone, MavCmd, MavFrame, Mission, MissionItem, MissionResult, MissionType
from pso_mission.vehicle import LinkOptions, adapt_items, fence_items, upload_mission

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_WAYPOINTS = sorted((ROOT / "missions").rglob("*.waypoints"))
SHIPPED_PLANS = sorted((ROOT / "missions").rglob("*.plan"))
FAST = LinkOptions(connect_timeout_s=10.0, transfer_timeout_s=10.0, retries=2, retry_delay_s=0.2)


def wp(seq=1, **kw):
    return MissionItem(seq, kw.pop("frame", MavFrame.GLOBAL_RELATIVE_ALT), kw.pop("command", MavCmd.NAV_WAYPOINT), **kw)


# -- facts about ArduCopter (AP_Mission.cpp, and ArduCopter SITL 4.7.0-dev) -----------
def test_ardupilot_keeps_only_a_waypoints_delay_as_a_16_bit_integer():
    echo = model_for(Autopilot.ARDUPILOT).echo(wp(param1=3.7, param2=2.0, param3=1.0, param4=90.0, z=20.0)).item
    assert (echo.param1, echo.param2, echo.param3, echo.param4) == (3.0, 0.0, 0.0, 0.0)


def test_ardupilot_stores_whole_centimetres_truncated():
    # Seen on SITL: 16.3 m reads back as 16.28999900817871 (1629 cm), 15.3 m as 15.3.
    model = model_for(Autopilot.ARDUPILOT)
    assert model.echo(wp(z=16.3)).item.z == pytest.approx(16.29, abs=1e-6)
    assert model.echo(wp(z=15.3)).item.z == pytest.approx(15.3, abs=1e-6)


def test_ardupilot_drops_frame_and_position_of_do_commands_and_replaces_seq0_with_home():
    model = model_for(Autopilot.ARDUPILOT)
    speed = model.echo(wp(command=MavCmd.DO_CHANGE_SPEED, param1=1.0, param2=8.0, param3=-1.0, x=5, y=6, z=7.0)).item
    assert (int(speed.frame), speed.x, speed.y, speed.z, speed.param2) == (0, 0, 0, 0.0, 8.0)
    home = model.echo(wp(seq=0, x=1, y=2, z=3.0), home=HOME).item
    assert (home.x, home.y) == (round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7))
    assert home.z == pytest.approx(HOME.alt_m)


def test_ardupilot_refuses_a_nan_altitude():
    assert model_for(Autopilot.ARDUPILOT).check(wp(z=math.nan)) is MissionResult.INVALID_PARAM7


# -- facts about PX4 (mavlink_mission.cpp, and PX4 SITL) -----------------------------
@pytest.mark.parametrize(
    "item, result",
    [
        (wp(command=MavCmd.DO_CHANGE_SPEED), MissionResult.UNSUPPORTED),  # only in frame 2
        (wp(command=MavCmd.DO_CHANGE_SPEED, frame=MavFrame.MISSION), MissionResult.ACCEPTED),
        (wp(command=MavCmd.NAV_RETURN_TO_LAUNCH, frame=MavFrame.MISSION), MissionResult.ACCEPTED),
        (wp(command=MavCmd.NAV_LOITER_UNLIM, frame=MavFrame.MISSION), MissionResult.UNSUPPORTED),
        (wp(command=MavCmd.NAV_SPLINE_WAYPOINT), MissionResult.UNSUPPORTED),
        (wp(frame=MavFrame.GLOBAL_TERRAIN_ALT), MissionResult.UNSUPPORTED_FRAME),
        (wp(), MissionResult.ACCEPTED),
    ],
)
def test_px4_accepts_commands_only_in_their_frames(item, result):
    assert model_for(Autopilot.PX4).check(item) is result


def test_px4_reads_frames_back_as_int_frames_and_forgets_pitch_and_pass_radius():
    model = model_for(Autopilot.PX4)
    takeoff = model.echo(wp(command=MavCmd.NAV_TAKEOFF, param1=15.0)).item
    assert int(takeoff.frame) == 6 and takeoff.param1 == 0.0
    assert int(model.echo(wp(frame=MavFrame.GLOBAL, param3=4.0)).item.frame) == 5
    assert model.echo(wp(param3=4.0)).item.param3 == 0.0


def test_fence_storage_limits_are_the_builders_too():
    from pso_mission.mavlink.missionbuild import FENCE_MAX_ITEMS

    assert FENCE_MAX_ITEMS[Autopilot.ARDUPILOT] == model_for(Autopilot.ARDUPILOT).fence_max_items == 60
    assert FENCE_MAX_ITEMS[Autopilot.PX4] == model_for(Autopilot.PX4).fence_max_items == 64


# -- the three users agree ----------------------------------------------------------
@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT], ids=lambda a: a.value)
def test_the_built_in_vehicle_echoes_what_the_model_says_and_the_verifier_accepts_it(autopilot):
    mission = line_mission(4)
    with sim_running(autopilot=autopilot) as (url, _sim):
        report = upload_mission(url, mission, options=FAST)
    model = model_for(autopilot)
    assert model.compare(report.items, report.read_back) == ()
    for sent, back in zip(report.items, report.read_back):
        echo = model.echo(sent, home=HOME)
        for name in ("frame", "command", "x", "y", "param1", "param2", "param3", "param4", "autocontinue"):
            assert getattr(back, name) == pytest.approx(getattr(echo.item, name)), (sent.seq, name)
        assert back.z == pytest.approx(f32(echo.item.z))
    # And the sim did store as that autopilot does: it is not an echo of what was sent.
    if autopilot is Autopilot.PX4:
        assert {int(b.frame) for b in report.read_back} >= {6}
    else:
        assert report.read_back[0].z == pytest.approx(HOME.alt_m)


def test_a_fence_beyond_the_autopilots_storage_is_refused_by_the_vehicle():
    limit = model_for(Autopilot.ARDUPILOT).fence_max_items
    zones = tuple(
        FenceZone(inclusion=False, center_deg=(HOME.lat_deg + 1e-4 * k, HOME.lon_deg + 3e-4), radius_m=2.0)
        for k in range(limit + 1)
    )
    assert len(fence_items(zones)) == limit + 1
    mission = Mission(items=line_mission(2).items, home=HOME, fence=zones)
    with sim_running(autopilot=Autopilot.ARDUPILOT) as (url, sim):
        with pytest.raises(Exception, match="fence"):
            upload_mission(url, mission, fence=True, options=FAST)
        assert sim.stored_mission(MissionType.FENCE) == []


# -- the reported bug: ArduPilot conventions on the built-in vehicle --------------------
@pytest.mark.parametrize("path", SHIPPED_WAYPOINTS, ids=lambda p: p.name)
def test_every_shipped_waypoints_file_uploads_and_flies_on_the_ardupilot_sim(path, capsys):
    # Was: "item 3: param2 sent 0.0, read back 2.0" (exit 4): the sim echoed the waypoint's
    # acceptance radius, which ArduCopter does not store; the verifier (rightly) expected 0.
    assert any(i.command == MavCmd.NAV_WAYPOINT and i.param2 for i in read_mission(path).items)
    with sim_running(autopilot=Autopilot.ARDUPILOT, speedup=20.0) as (url, _sim):
        assert main(["upload", str(path), "--connect", url]) == 0
        assert main(["upload", str(path), "--connect", url]) == 0  # twice in a row
        assert main(["fly", str(path), "--connect", url, "--time-scale", "20", "--flight-timeout", "60"]) == 0
    out = capsys.readouterr().out
    assert "read back and verified" in out and "reached the serving point" in out


@pytest.mark.parametrize("path", SHIPPED_PLANS, ids=lambda p: p.name)
def test_every_shipped_plan_uploads_to_both_conventions(path):
    mission = read_mission(path)
    for autopilot in (Autopilot.PX4, Autopilot.ARDUPILOT):
        with sim_running(autopilot=autopilot) as (url, _sim):
            report = upload_mission(url, mission, options=FAST)
        assert len(report.items) == len(adapt_items(mission, autopilot))


# -- vehicle rules after a flight (#11; ArduCopter and PX4 sources, and their SITLs) ------
def test_ardupilot_arms_in_guided_but_not_in_brake_rtl_land_or_auto():
    from pso_mission.mavlink.mission import CopterMode

    model = model_for(Autopilot.ARDUPILOT)
    assert model.launch_mode == CopterMode.GUIDED and model.arm_refusal(model.launch_mode) is None
    assert model.arm_refusal(CopterMode.STABILIZE) is None and model.arm_refusal(CopterMode.LOITER) is None
    # AP_Arming_Copter::arm_checks: check_failed("%s mode not armable", flightmode->name()) while arming ("Arm: ").
    for mode in (CopterMode.BRAKE, CopterMode.RTL, CopterMode.LAND, CopterMode.AUTO):
        assert model.arm_refusal(mode) == f"Arm: {mode.name} mode not armable"
    assert model_for(Autopilot.PX4).arm_refusal(0) is None  # not restricted by mode in the model


def test_px4_ignores_an_upload_of_the_same_mission_and_keeps_its_current_item():
    model = model_for(Autopilot.PX4)
    items = [wp(k, current=int(k == 0), z=10.0 + k) for k in range(4)]
    # The CRC covers frame, command, autocontinue, params and position, not current.
    flagged_elsewhere = [MissionItem(i.seq, i.frame, i.command, current=int(i.seq == 3), z=i.z) for i in items]
    assert model.current_after_upload(items, flagged_elsewhere, 2) == 2
    changed = items[:3] + [wp(3, z=99.0)]
    assert model.current_after_upload(items, changed, 2) == 0  # a new mission starts at its flagged item
    assert model.start_seq(2, 4) == 2 and model.start_seq(3, 4) == 0  # resumes; restarts a finished one
    ardupilot = model_for(Autopilot.ARDUPILOT)
    assert ardupilot.current_after_upload(items, items, 2) == 0 and ardupilot.start_seq(2, 4) == 0


def test_px4_read_back_with_another_current_item_verifies_but_a_changed_item_does_not():
    model = model_for(Autopilot.PX4)
    sent = [wp(k, current=int(k == 0), z=10.0) for k in range(3)]
    back = [MissionItem(i.seq, MavFrame.GLOBAL_RELATIVE_ALT_INT, i.command, current=int(i.seq == 2), z=i.z) for i in sent]
    assert model.compare(sent, back) == ()
    wrong = back[:2] + [MissionItem(2, MavFrame.GLOBAL_RELATIVE_ALT_INT, MavCmd.NAV_WAYPOINT, current=1, z=11.0)]
    assert any("item 2: z" in p for p in model.compare(sent, wrong))
    # A generic autopilot is compared exactly, current flag included.
    assert model_for(Autopilot.GENERIC).compare(sent, [MissionItem(i.seq, i.frame, i.command, current=0, z=i.z) for i in sent])
