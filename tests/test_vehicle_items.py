"""Adapting missions to an autopilot and comparing read-backs (no link needed)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from pso_mission.errors import InputError
from pso_mission.mavlink.mission import Autopilot, FenceZone, MavCmd, MavFrame, Mission, MissionItem, MissionType, deg_to_e7
from pso_mission.model.geodesy import GeoPoint
from pso_mission.vehicle import adapt_items, compare_items, fence_items, serving_index

HOME = GeoPoint(-35.3632616, 149.1652298, 584.1)
REL = MavFrame.GLOBAL_RELATIVE_ALT


def wp(lat, lon, alt, command=MavCmd.NAV_WAYPOINT, frame=REL, **kw):
    return MissionItem(0, frame, command, x=deg_to_e7(lat), y=deg_to_e7(lon), z=alt, **kw)


def mission(*items):
    return Mission(items=tuple(items), home=HOME)


def test_px4_adaptation_moves_frames_and_drops_splines():
    m = mission(
        MissionItem(0, REL, MavCmd.NAV_TAKEOFF, z=20.0),
        MissionItem(0, REL, MavCmd.DO_CHANGE_SPEED, param1=1, param2=7.0, param3=-1),
        wp(-35.362, 149.166, 30.0, MavCmd.NAV_SPLINE_WAYPOINT),
        MissionItem(0, MavFrame.MISSION, MavCmd.NAV_LOITER_UNLIM, z=30.0),
        MissionItem(0, REL, MavCmd.NAV_RETURN_TO_LAUNCH),
    )
    items = adapt_items(m, Autopilot.PX4)
    assert [i.seq for i in items] == list(range(5))
    assert [i.current for i in items] == [1, 0, 0, 0, 0]
    assert items[1].frame == MavFrame.MISSION and items[4].frame == MavFrame.MISSION
    assert items[2].command == MavCmd.NAV_WAYPOINT
    # The hold gets frame 3 and the position it holds at (the previous waypoint).
    assert items[3].frame == REL and (items[3].x, items[3].y) == (items[2].x, items[2].y)
    assert m.items[3].x == 0, "the input mission must not be modified"


def test_ardupilot_adaptation_puts_home_first_then_takeoff():
    m = mission(wp(-35.362, 149.166, 30.0), wp(-35.361, 149.166, 30.0))
    items = adapt_items(m, Autopilot.ARDUPILOT)
    home, takeoff = items[0], items[1]
    assert (home.frame, home.x, home.y) == (MavFrame.GLOBAL, deg_to_e7(HOME.lat_deg), deg_to_e7(HOME.lon_deg))
    assert home.z == pytest.approx(HOME.alt_m)
    assert takeoff.command == MavCmd.NAV_TAKEOFF and takeoff.z == 30.0
    assert [i.seq for i in items] == list(range(4))
    # A mission that has its takeoff keeps exactly one.
    with_takeoff = mission(MissionItem(0, REL, MavCmd.NAV_TAKEOFF, z=12.0), wp(-35.362, 149.166, 30.0))
    commands = [i.command for i in adapt_items(with_takeoff, Autopilot.ARDUPILOT)]
    assert commands == [MavCmd.NAV_WAYPOINT, MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT]


def test_terrain_frame_goes_to_ardupilot_only_and_is_refused_for_px4_with_the_fix():
    m = mission(wp(-35.362, 149.166, 30.0, frame=MavFrame.GLOBAL_TERRAIN_ALT))
    with pytest.raises(InputError, match="terrain frame.*only ArduPilot.*--altitude-frame relative or amsl"):
        adapt_items(m, Autopilot.PX4)
    items = adapt_items(m, Autopilot.ARDUPILOT)
    assert [int(i.frame) for i in items if i.command == MavCmd.NAV_WAYPOINT and i.seq > 0][-1] == 10


def test_empty_mission_adapts_to_nothing():
    assert adapt_items(mission(), Autopilot.ARDUPILOT) == ()


def test_px4_readback_rules():
    sent = adapt_items(
        mission(MissionItem(0, REL, MavCmd.NAV_TAKEOFF, param1=15.0, z=20.0), wp(-35.362, 149.166, 30.0, param3=2.0)),
        Autopilot.PX4,
    )
    stored = (
        replace(sent[0], frame=MavFrame.GLOBAL_RELATIVE_ALT_INT, param1=0.0),
        replace(sent[1], frame=MavFrame.GLOBAL_RELATIVE_ALT_INT, param3=0.0),
    )
    assert compare_items(sent, stored, Autopilot.PX4) == ()
    # Exactly those differences are tolerated, and only on PX4.
    assert compare_items(sent, stored, Autopilot.GENERIC)
    moved = (stored[0], replace(stored[1], x=stored[1].x + 1))
    problems = compare_items(sent, moved, Autopilot.PX4)
    assert len(problems) == 1 and "item 1: x" in problems[0]
    higher = (stored[0], replace(stored[1], z=30.5))
    assert any("z" in p for p in compare_items(sent, higher, Autopilot.PX4))


def test_ardupilot_readback_rules():
    sent = adapt_items(
        mission(MissionItem(0, REL, MavCmd.NAV_TAKEOFF, z=20.0, param4=math.nan),
                MissionItem(0, MavFrame.MISSION, MavCmd.DO_CHANGE_SPEED, param2=5.0)),
        Autopilot.ARDUPILOT,
    )
    real_home = replace(sent[0], x=sent[0].x + 1234, z=600.0, current=0)
    stored = (real_home, replace(sent[1], current=0, param4=0.0), replace(sent[2], frame=MavFrame.GLOBAL))
    assert compare_items(sent, stored, Autopilot.ARDUPILOT) == ()
    assert compare_items(sent, stored[:2], Autopilot.ARDUPILOT) == ("item count: sent 3, read back 2",)
    wrong = stored[:2] + (replace(stored[2], param2=6.0),)
    assert any("param2" in p for p in compare_items(sent, wrong, Autopilot.ARDUPILOT))


def test_float32_rounding_is_not_a_difference_but_anything_more_is():
    sent = (MissionItem(0, REL, MavCmd.NAV_WAYPOINT, z=10.1),)
    as_float32 = (replace(sent[0], z=10.100000381469727),)
    assert compare_items(sent, as_float32, Autopilot.GENERIC) == ()
    assert compare_items(sent, (replace(sent[0], z=10.1001),), Autopilot.GENERIC)


def test_fence_items_polygon_and_circle():
    zones = (
        FenceZone(inclusion=True, vertices_deg=((-35.0, 149.0), (-35.0, 149.1), (-35.1, 149.1))),
        FenceZone(inclusion=False, center_deg=(-35.05, 149.05), radius_m=30.0),
    )
    items = fence_items(zones)
    assert [i.seq for i in items] == [0, 1, 2, 3]
    assert all(i.mission_type == MissionType.FENCE for i in items)
    assert [i.command for i in items[:3]] == [MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 3
    assert all(i.param1 == 3.0 for i in items[:3])
    assert items[3].command == MavCmd.NAV_FENCE_CIRCLE_EXCLUSION and items[3].param1 == 30.0
    assert items[1].y == deg_to_e7(149.1)
    with pytest.raises(InputError, match="3 vertices"):
        fence_items((FenceZone(inclusion=True, vertices_deg=((0.0, 0.0), (1.0, 1.0))),))


def test_serving_index_is_last_waypoint_or_hold():
    items = adapt_items(
        mission(MissionItem(0, REL, MavCmd.NAV_TAKEOFF, z=20.0), wp(-35.362, 149.166, 30.0),
                wp(-35.361, 149.166, 30.0, MavCmd.NAV_LOITER_UNLIM), MissionItem(0, REL, MavCmd.NAV_RETURN_TO_LAUNCH)),
        Autopilot.PX4,
    )
    assert serving_index(items) == 2
    with pytest.raises(InputError):
        serving_index(adapt_items(mission(MissionItem(0, REL, MavCmd.NAV_TAKEOFF, z=20.0)), Autopilot.PX4))


def test_ardupilot_keeps_centimetres_and_per_command_fields():
    """As ArduCopter SITL reported them: alt truncated to cm, DO_ commands without frame or position."""
    sent = adapt_items(
        mission(
            MissionItem(0, REL, MavCmd.NAV_TAKEOFF, param1=15.0, z=16.3),
            MissionItem(0, REL, MavCmd.DO_CHANGE_SPEED, param1=1.0, param2=8.0, param3=-1.0),
            wp(-35.362, 149.166, 18.3, param2=3.0, param3=1.0),
        ),
        Autopilot.ARDUPILOT,
    )
    stored = (
        sent[0],
        replace(sent[1], current=0, z=16.28999900817871),  # read back by ArduCopter SITL for 16.3
        replace(sent[2], frame=MavFrame.GLOBAL, current=0),
        replace(sent[3], z=18.28999900817871, param2=0.0, param3=0.0),
    )
    assert compare_items(sent, stored, Autopilot.ARDUPILOT) == ()
    exact = (stored[0], replace(stored[1], z=16.3)) + stored[2:]
    assert any("item 1: z" in p for p in compare_items(sent, exact, Autopilot.ARDUPILOT))
    kept_frame = stored[:2] + (replace(stored[2], frame=REL),) + stored[3:]
    assert any("item 2: frame" in p for p in compare_items(sent, kept_frame, Autopilot.ARDUPILOT))


def test_ardupilot_fence_store_keeps_type_count_and_position_only():
    zones = (FenceZone(inclusion=False, center_deg=(-35.05, 149.05), radius_m=12.5),)
    sent = fence_items(zones)
    stored = (replace(sent[0], autocontinue=0),)
    assert compare_items(sent, stored, Autopilot.ARDUPILOT) == ()
    assert compare_items(sent, (replace(stored[0], param1=12.0),), Autopilot.ARDUPILOT)
    assert compare_items(sent, (replace(stored[0], y=stored[0].y + 1),), Autopilot.ARDUPILOT)


def test_px4_takeoff_without_position_takes_off_at_home():
    from pso_mission.mavlink.mission import MavCmd, MavFrame, Mission, MissionItem, deg_to_e7
    from pso_mission.model.geodesy import GeoPoint
    from pso_mission.vehicle import adapt_items
    from pso_mission.mavlink.mission import Autopilot as AP

    home = GeoPoint(47.397742, 8.545594, 488.0)
    mission = Mission(items=(MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_TAKEOFF, z=10.0),), home=home)
    (takeoff,) = adapt_items(mission, AP.PX4)
    assert (takeoff.x, takeoff.y) == (deg_to_e7(home.lat_deg), deg_to_e7(home.lon_deg))
