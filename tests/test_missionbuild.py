"""Mission items from a trajectory: order, frames, autopilot rules, fence zones."""

import math
from dataclasses import replace

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from pso_mission.errors import InputError
from pso_mission.model.geodesy import GeoPoint, enu_to_geodetic, geodetic_to_enu
from pso_mission.mavlink.mission import Autopilot, MavCmd, MavFrame, e7_to_deg
from pso_mission.mavlink.missionbuild import FENCE_GROWTH_FRACTION, MissionOptions, build_mission, fence_zones
from pso_mission.model.world import Clearance, Cylinder, World, rectangle

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)
PATH = np.array([[0, 0, 0], [0, 0, 10], [30, -10, 27], [90, 10, 60], [140, 110, 60], [200, 200, 60.0]])
WORLD = World.of(
    [Cylinder((60.0, 60.0), 8.0, 40.0), rectangle((150.0, 40.0), (30.0, 20.0), 25.0), rectangle((115.0, 60.0), (10.0, 10.0), 20.0)],
    Clearance(5.0, 5.0),
)


def commands(mission):
    return [item.command for item in mission.items]


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4", "generic"])
def test_item_order_takeoff_speed_waypoints_hold(autopilot):
    mission = build_mission(PATH, ORIGIN, MissionOptions(autopilot=autopilot, speed_m_s=7.5))
    cmds = commands(mission)
    assert cmds[0] is MavCmd.NAV_TAKEOFF and cmds[1] is MavCmd.DO_CHANGE_SPEED
    assert cmds[2:-1] == [MavCmd.NAV_WAYPOINT] * (len(PATH) - 3)
    assert cmds[-1] is MavCmd.NAV_LOITER_UNLIM
    assert mission.items[1].param2 == 7.5
    assert [item.seq for item in mission.items] == list(range(len(mission.items)))
    for item in mission.items:
        if item.command not in (MavCmd.DO_CHANGE_SPEED,):
            assert item.frame is MavFrame.GLOBAL_RELATIVE_ALT


def test_positions_are_the_path_rounded_to_1e7_degrees():
    mission = build_mission(PATH, ORIGIN)
    nav = [i for i in mission.items if i.command is not MavCmd.DO_CHANGE_SPEED]
    geo = enu_to_geodetic(PATH[1:], ORIGIN)
    for item, (lat, lon, alt) in zip(nav, geo):
        assert isinstance(item.x, int) and isinstance(item.y, int)
        assert abs(e7_to_deg(item.x) - lat) <= 0.5e-7 + 1e-12 and abs(e7_to_deg(item.y) - lon) <= 0.5e-7 + 1e-12
    # Altitudes are the local heights above home (not the tangent plane's ellipsoidal height).
    assert [i.z for i in nav] == [round(float(z - PATH[0, 2]), 2) for z in PATH[1:, 2]]
    back = geodetic_to_enu(np.array([[e7_to_deg(i.x), e7_to_deg(i.y), mission.home.alt_m + i.z] for i in nav]), ORIGIN)
    assert np.allclose(back[:, :2], PATH[1:, :2], atol=0.02)


def test_a_level_path_far_from_home_is_flown_at_exactly_one_altitude():
    # 2 km east at 60 m: the tangent plane is 0.31 m above the ellipsoid there, which
    # became centimetre steps between "level" waypoints (PX4 main hunted for them).
    path = np.array([[0, 0, 0.0], [0, 0, 60], [500, 0, 60], [1000, 10, 60], [2000, 0, 60]])
    mission = build_mission(path, ORIGIN, MissionOptions(autopilot="px4"))
    assert {i.z for i in mission.items if i.command is not MavCmd.DO_CHANGE_SPEED} == {60.0}
    assert (mission.home.lat_deg, mission.home.lon_deg) == pytest.approx((ORIGIN.lat_deg, ORIGIN.lon_deg))


def test_px4_puts_speed_and_rtl_in_frame_2_ardupilot_in_frame_3():
    px4 = build_mission(PATH, ORIGIN, MissionOptions(autopilot="px4", hold_s=30, then="rtl"))
    ardu = build_mission(PATH, ORIGIN, MissionOptions(autopilot="ardupilot", hold_s=30, then="rtl"))
    for mission, frame in ((px4, MavFrame.MISSION), (ardu, MavFrame.GLOBAL_RELATIVE_ALT)):
        speed = next(i for i in mission.items if i.command is MavCmd.DO_CHANGE_SPEED)
        rtl = mission.items[-1]
        assert rtl.command is MavCmd.NAV_RETURN_TO_LAUNCH
        assert speed.frame is frame and rtl.frame is frame
    hold = px4.items[-2]
    assert hold.command is MavCmd.NAV_LOITER_TIME and hold.param1 == 30 and hold.frame is MavFrame.GLOBAL_RELATIVE_ALT


def test_px4_loiter_unlim_is_frame_3_with_the_hold_position():
    mission = build_mission(PATH, ORIGIN, MissionOptions(autopilot="px4"))
    hold = mission.items[-1]
    lat, lon, _ = enu_to_geodetic(PATH[-1:], ORIGIN)[0]
    assert hold.frame is MavFrame.GLOBAL_RELATIVE_ALT and hold.x != 0
    assert abs(hold.lat_deg - lat) < 1e-7 and abs(hold.lon_deg - lon) < 1e-7 and hold.z == pytest.approx(60, abs=0.01)


def test_spline_only_on_ardupilot():
    mission = build_mission(PATH, ORIGIN, MissionOptions(autopilot="ardupilot", spline=True))
    assert MavCmd.NAV_SPLINE_WAYPOINT in commands(mission) and MavCmd.NAV_WAYPOINT not in commands(mission)
    for autopilot in ("px4", "generic"):
        with pytest.raises(InputError, match="ArduPilot only"):
            MissionOptions(autopilot=autopilot, spline=True)


def test_then_land_ends_on_the_ground_below_the_hold():
    mission = build_mission(PATH, ORIGIN, MissionOptions(hold_s=10, then="land"))
    land, hold = mission.items[-1], mission.items[-2]
    assert land.command is MavCmd.NAV_LAND and (land.x, land.y) == (hold.x, hold.y) and land.z == 0


def test_landing_on_a_building_is_refused():
    world = World.of([rectangle((200.0, 200.0), (20.0, 20.0), 30.0)], Clearance(5, 5))
    with pytest.raises(InputError, match="rtl"):
        build_mission(PATH, ORIGIN, MissionOptions(hold_s=10, then="land"), world=world)


def test_then_needs_a_hold_time_and_options_are_checked():
    with pytest.raises(InputError, match="mission.hold_s"):
        MissionOptions(then="rtl")
    with pytest.raises(InputError, match="rtl, land"):
        MissionOptions(hold_s=5, then="loiter")
    with pytest.raises(InputError, match="ardupilot"):
        MissionOptions(autopilot="inav")


def test_fence_zones_are_grown_obstacles_outside_the_flown_track():
    mission = build_mission(PATH, ORIGIN, MissionOptions(fence=True, autopilot="ardupilot"), world=WORLD)
    zones = mission.fence
    assert zones and all(not z.inclusion for z in zones)
    track = LineString(PATH[:, :2])
    circles = [z for z in zones if z.is_circle]
    polygons = [z for z in zones if not z.is_circle]
    assert zones == tuple(polygons + circles)
    grown = FENCE_GROWTH_FRACTION * WORLD.clearance.horizontal_m
    for zone in circles:
        (x, y, _), = geodetic_to_enu(np.array([[*zone.center_deg, ORIGIN.alt_m]]), ORIGIN)
        assert zone.radius_m == pytest.approx(8.0 + grown)
        assert Point(x, y).distance(track) > zone.radius_m
    for zone in polygons:
        xy = geodetic_to_enu(np.array([[a, b, ORIGIN.alt_m] for a, b in zone.vertices_deg]), ORIGIN)[:, :2]
        poly = Polygon(xy)
        assert poly.is_valid and not poly.intersects(track)
        # Strictly inside the obstacle grown by the full clearance, and covering the obstacle.
        owner = min(WORLD.obstacles[1:], key=lambda o: Polygon(o.vertices_m).distance(poly))
        footprint = Polygon(owner.vertices_m)
        assert footprint.buffer(WORLD.clearance.horizontal_m).contains(poly) and poly.contains(footprint)
    # The block the path flies over (20 m high, path at 60 m) gets no zone.
    assert len(zones) == 2 and len(circles) == 1


def test_fence_is_empty_without_the_option():
    assert build_mission(PATH, ORIGIN, world=WORLD).fence == ()


def test_waypoints_carry_an_explicit_acceptance_radius_below_the_clearance():
    mission = build_mission(PATH, ORIGIN, MissionOptions(autopilot="px4"), world=WORLD)
    radii = {i.param2 for i in mission.items if i.command is MavCmd.NAV_WAYPOINT}
    assert radii == {2.0} and 2.0 < WORLD.clearance.horizontal_m
    with pytest.raises(InputError, match="acceptance_radius_m"):
        MissionOptions(acceptance_radius_m=-1)


def test_fence_fits_the_autopilot_storage_keeping_the_zones_nearest_the_track():
    from pso_mission.mavlink.missionbuild import FENCE_MAX_ITEMS, fence_item_count
    from pso_mission.model.world import Cylinder, World

    # 40 masts in a row east of a path going north: 40 circles do not fit in 10 items.
    masts = [Cylinder((30.0 + 25.0 * k, 50.0), 5.0, 100.0) for k in range(40)]
    world = World.of(masts, WORLD.clearance)
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 30.0], [0.0, 300.0, 30.0]])
    options = MissionOptions(fence=True, autopilot="ardupilot", max_fence_items=1000)
    unlimited = build_mission(path, ORIGIN, options, world=world).fence
    assert len(unlimited) == 40
    zones = build_mission(path, ORIGIN, replace(options, max_fence_items=10), world=world).fence
    assert sum(fence_item_count(z) for z in zones) == 10
    track = LineString(path[:, :2])
    east = sorted(geodetic_to_enu(np.array([[*z.center_deg, ORIGIN.alt_m]]), ORIGIN)[0, 0] for z in zones)
    # the ten nearest masts (x = 30 .. 255 m), judged by shapely distance to the track
    nearest = sorted(m.center_m[0] for m in sorted(masts, key=lambda m: Point(m.center_m).distance(track))[:10])
    assert np.allclose(east, nearest, atol=0.01)
    default = build_mission(path, ORIGIN, MissionOptions(fence=True, autopilot="ardupilot"), world=world).fence
    assert sum(fence_item_count(z) for z in default) <= FENCE_MAX_ITEMS[Autopilot.ARDUPILOT]


def test_rectangular_zone_keeps_four_vertices():
    mission = build_mission(PATH, ORIGIN, MissionOptions(fence=True, autopilot="ardupilot"), world=WORLD)
    polygons = [z for z in mission.fence if not z.is_circle]
    assert polygons and all(len(z.vertices_deg) == 4 for z in polygons)


@pytest.mark.parametrize("speed_m_s", [5.0, 10.0, 15.0])
def test_px4_zones_keep_the_braking_distance_from_the_track(speed_m_s):
    """PX4 fails safe when its predicted stopping point is in a zone (seen on PX4 SITL)."""
    from pso_mission.mavlink.missionbuild import fence_standoff_m

    mission = build_mission(PATH, ORIGIN, MissionOptions(fence=True, autopilot="px4", speed_m_s=speed_m_s), world=WORLD)
    standoff = fence_standoff_m(Autopilot.PX4, speed_m_s)
    assert standoff >= speed_m_s**2 / (2 * 2.5)
    # every leg carried on by the standoff past its end (PX4 predicts straight ahead)
    xy = PATH[:, :2]
    legs = [(a, b + (b - a) / np.hypot(*(b - a)) * standoff) for a, b in zip(xy[:-1], xy[1:]) if np.hypot(*(b - a)) > 0]
    track = shapely.MultiLineString([[tuple(a), tuple(b)] for a, b in legs])
    for zone in mission.fence:
        if zone.is_circle:
            (x, y, _), = geodetic_to_enu(np.array([[*zone.center_deg, ORIGIN.alt_m]]), ORIGIN)
            assert Point(x, y).distance(track) - zone.radius_m >= standoff - 0.01
        else:
            xy = geodetic_to_enu(np.array([[a, b, ORIGIN.alt_m] for a, b in zone.vertices_deg]), ORIGIN)[:, :2]
            assert Polygon(xy).distance(track) >= standoff - 0.01
    # slower flight, smaller standoff: at least as many zones survive
    slow = build_mission(PATH, ORIGIN, MissionOptions(fence=True, autopilot="px4", speed_m_s=2.0), world=WORLD)
    assert len(slow.fence) >= len(mission.fence)
