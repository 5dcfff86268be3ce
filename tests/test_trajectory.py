"""Spline smoothing, waypoint resampling, altitude ramp and the obstacle re-check."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from independent import collisions, corner_hits
from pso_mission.planning.trajectory import TrajectoryOptions, altitude_ramp, build_trajectory, simplify
from pso_mission.model.world import Clearance, Cylinder, World, rectangle

OPEN = World()


def zigzag(n=8, step=60.0, amp=25.0, z0=10.0, z=60.0):
    xs = np.arange(n) * step
    ys = np.where(np.arange(n) % 2, amp, -amp)
    ys[0] = 0.0
    zs = np.minimum(z, z0 + xs * math.tan(math.radians(30)))
    return np.column_stack([xs, ys, zs])


def climb_angles_deg(path):
    seg = np.diff(path, axis=0)
    h = np.hypot(seg[:, 0], seg[:, 1])
    return np.degrees(np.arctan2(np.abs(seg[:, 2]), h))[h > 1e-9]


def test_path_starts_on_the_ground_with_a_vertical_takeoff_and_ends_at_the_endpoint():
    planned = zigzag()
    traj = build_trajectory(planned, OPEN)
    assert np.allclose(traj.path_enu[0], [0, 0, 0]) and np.allclose(traj.path_enu[1], [0, 0, 10])
    assert np.array_equal(traj.path_enu[-1], planned[-1])
    assert traj.method.startswith("spline")


def test_climb_never_exceeds_the_limit_and_reaches_cruise():
    traj = build_trajectory(zigzag(), OPEN, TrajectoryOptions(climb_limit_deg=20))
    assert climb_angles_deg(traj.path_enu[1:]).max() <= 20 + 1e-6
    assert traj.path_enu[-1, 2] == 60


def test_deviation_from_the_spline_stays_within_the_tolerance():
    for tol in (0.25, 1.0, 3.0):
        traj = build_trajectory(zigzag(), OPEN, TrajectoryOptions(tolerance_m=tol))
        assert traj.max_deviation_m <= tol + 1e-9


def test_a_looser_tolerance_gives_fewer_waypoints():
    counts = [len(build_trajectory(zigzag(), OPEN, TrajectoryOptions(tolerance_m=t)).path_enu) for t in (0.2, 1, 5)]
    assert counts[0] > counts[1] > counts[2]


def test_straight_legs_get_few_waypoints():
    planned = np.array([[0, 0, 60.0], [100, 0, 60], [200, 0, 60], [300, 0, 60], [400, 0, 60]])
    traj = build_trajectory(planned, OPEN)
    assert len(traj.path_enu) <= 4  # ground, take-off top (already at 60), end


def test_smoothed_path_avoids_obstacles_independently():
    # A corridor: the planner hugs a tall block; the spline would cut its corner.
    world = World.of([rectangle((120.0, 60.0), (80.0, 80.0), 200.0), Cylinder((260.0, 10.0), 15.0, 200.0)], Clearance(5, 5))
    planned = np.array([[0, 0, 10.0], [60, 0, 44.6], [75, 0, 53], [165, 0, 60], [170, 40, 60], [175, 110, 60], [300, 120, 60]])
    assert not world.path_blocked(planned)
    traj = build_trajectory(planned, world, TrajectoryOptions(smoothing_m=20))
    assert collisions(world, traj.path_enu) == []
    assert not world.path_blocked(traj.path_enu)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40)), min_size=2, max_size=7), st.floats(0.3, 4))
def test_random_planned_paths_give_clear_paths_ending_at_the_endpoint(offsets, tol):
    world = World.of([Cylinder((150.0, 30.0), 20.0, 100.0), Cylinder((300.0, -30.0), 20.0, 100.0)], Clearance(5, 5))
    nodes = [np.array([0.0, 0.0, 10.0])]
    for k, (dx, dy) in enumerate(offsets, start=1):
        nodes.append(np.array([k * 70.0 + dx, dy, 60.0]))
    planned = np.array(nodes)
    planned[:, 2] = np.minimum(60, 10 + np.concatenate([[0], np.cumsum(np.hypot(*np.diff(planned[:, :2], axis=0).T))]) * math.tan(math.radians(30)))
    if world.path_blocked(planned):
        return
    traj = build_trajectory(planned, world, TrajectoryOptions(tolerance_m=tol))
    assert collisions(world, traj.path_enu) == []
    assert np.array_equal(traj.path_enu[-1], planned[-1])
    assert climb_angles_deg(traj.path_enu[1:]).max() <= 30 + 1e-6
    assert traj.max_deviation_m <= tol + 1e-9


def test_simplify_keeps_every_point_within_tolerance():
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.normal(size=(300, 3)), axis=0)
    keep = simplify(pts, 0.7)
    kept = pts[keep]
    from pso_mission.planning.trajectory import max_deviation_m
    assert keep[0] == 0 and keep[-1] == len(pts) - 1
    assert max_deviation_m(kept, pts) <= 0.7 + 1e-9


def test_ramp_is_capped_by_the_limit_and_reaches_the_target():
    arc = np.linspace(0, 200, 11)
    z = altitude_ramp(arc, 10.0, 60.0, 30.0)
    assert z[0] == 10 and z[-1] == 60
    assert np.all(np.diff(z) <= np.diff(arc) * math.tan(math.radians(30)) + 1e-9)


def test_short_path_takes_off_higher_to_keep_the_climb_limit():
    planned = np.array([[0, 0, 10.0], [20, 0, 60.0]])
    traj = build_trajectory(planned, OPEN)
    assert traj.takeoff_alt_m >= 60 - 20 * math.tan(math.radians(30)) - 1e-9
    assert climb_angles_deg(traj.path_enu[1:]).max() <= 30 + 1e-6


def test_where_the_spline_cuts_the_corner_the_planner_leg_is_kept():
    # The planner runs 1 m outside the clearance band along two faces of a block.
    world = World.of([rectangle((50, 55), (90, 90), 200)], Clearance(5, 5))
    planned = np.array([[-50, 0, 60.0], [50, 0, 60], [101, 0, 60], [101, 60, 60], [101, 150, 60]])
    assert not world.path_blocked(planned)
    traj = build_trajectory(planned, world, TrajectoryOptions(smoothing_m=5))
    assert traj.method in ("hybrid", "polyline")
    assert collisions(world, traj.path_enu) == []
    # The corner node itself is flown.
    assert np.any(np.all(np.isclose(traj.path_enu[:, :2], [101, 0]), axis=1))


def test_vertical_planner_legs_are_merged_for_the_spline():
    planned = np.array([[0, 0, 0.0], [0, 0, 30], [50, 0, 60], [50, 0, 70], [100, 30, 70], [150, 30, 60]])
    traj = build_trajectory(planned, OPEN)
    assert traj.method.startswith("spline") and np.array_equal(traj.path_enu[-1], planned[-1])


def test_a_planner_that_climbs_over_a_block_is_flown_as_planned():
    # Only flying at 80 m clears the block; the ramp to the 60 m endpoint would not.
    world = World.of([rectangle((100.0, 0.0), (40.0, 400.0), 70.0)], Clearance(5, 5))
    planned = np.array([[0, 0, 10.0], [40, 0, 33], [75, 0, 80], [125, 0, 80], [200, 0, 60]])
    traj = build_trajectory(planned, world, TrajectoryOptions(climb_limit_deg=90))
    assert collisions(world, traj.path_enu) == []
    assert traj.method == "polyline"


def _legs_climb_at_the_limit_or_are_level(path, end_z, limit_deg):
    """Every leg after the take-off either climbs at exactly the limit or is level at ``end_z``."""
    slope = math.tan(math.radians(limit_deg))
    for a, b in zip(path[1:-1], path[2:]):
        run = math.hypot(b[0] - a[0], b[1] - a[1])
        if b[2] == a[2]:
            assert a[2] == end_z, (a, b)
        else:
            assert abs(b[2] - a[2]) == pytest.approx(run * slope, rel=1e-9), (a, b)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40)), min_size=2, max_size=7),
       st.floats(0.3, 4), st.floats(10, 45), st.floats(25, 120))
def test_level_legs_sit_at_exactly_the_serving_altitude(offsets, tol, limit_deg, end_z):
    nodes = [[0.0, 0.0, 0.0]] + [[k * 70.0 + dx, dy, end_z] for k, (dx, dy) in enumerate(offsets, start=1)]
    traj = build_trajectory(np.array(nodes), OPEN, TrajectoryOptions(tolerance_m=tol, climb_limit_deg=limit_deg))
    _legs_climb_at_the_limit_or_are_level(traj.path_enu, end_z, limit_deg)
    assert traj.path_enu[-1, 2] == end_z


def test_the_city_mission_has_no_centimetre_steps(tmp_path):
    from pso_mission.cli import main
    from pso_mission.mavlink.files import read_mission
    from pso_mission.mavlink.mission import MavCmd

    out = tmp_path / "city.plan"
    code = main(["plan", "--home", "47.397742,8.545594,488", "--user", "47.4008448,8.5499654",
                 "--obstacles", "missions/city/city.geojson", "--out", str(out)])
    assert code == 0
    mission = read_mission(out)
    alts = [i.z for i in mission.items if i.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM)]
    serving = alts[-1]
    # Climbing waypoints are well below the serving altitude; the rest are exactly at it.
    assert all(z == serving or z < serving - 0.5 for z in alts), alts
    assert alts.count(serving) >= 2


def test_corners_that_would_be_cut_into_the_clearance_are_stops():
    from pso_mission.planning.trajectory import corner_radii

    # An L around a block's corner, 0.5 m outside its 1 m clearance band: a 2 m cut
    # enters the band; the right-angle turn in the open (second corner) has room.
    world = World.of([rectangle((-0.75, 100.75), (198.5, 198.5), 200)], Clearance(1, 1))
    path = np.array([[-50, 0, 0.0], [-50, 0, 60], [100, 0, 60], [100, 250, 60], [200, 250, 60], [200, 300, 60]])
    assert collisions(world, path) == []
    radii = corner_radii(world, path, 2.0)
    assert np.isnan(radii[[0, 1, -1]]).all()
    everywhere = np.where(np.isnan(radii), np.nan, 2.0)
    assert corner_hits(world, path, everywhere) == [2]
    assert radii[2] == 0 and radii[3] == 2.0 and radii[4] == 2.0
    assert corner_hits(world, path, radii) == []


@settings(max_examples=20, deadline=None)
@given(st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40)), min_size=2, max_size=7), st.floats(0.5, 6))
def test_every_rounded_corner_of_a_trajectory_is_clear_independently(offsets, radius):
    world = World.of([Cylinder((150.0, 30.0), 20.0, 100.0), rectangle((300.0, -30.0), (30, 30), 100.0)], Clearance(3, 3))
    nodes = [[0.0, 0.0, 10.0]] + [[k * 70.0 + dx, dy, 60.0] for k, (dx, dy) in enumerate(offsets, start=1)]
    planned = np.array(nodes)
    if world.path_blocked(planned):
        return
    traj = build_trajectory(planned, world, TrajectoryOptions(corner_radius_m=radius))
    assert corner_hits(world, traj.path_enu, traj.corner_radius_m) == []
    assert set(np.unique(traj.corner_radius_m[2:-1])) <= {0.0, radius}


def test_stop_corners_become_waypoints_with_a_hold():
    from pso_mission.mavlink.mission import MavCmd
    from pso_mission.model.geodesy import GeoPoint
    from pso_mission.mavlink.missionbuild import MissionOptions, build_mission
    from pso_mission.planning.trajectory import CORNER_STOP_S, corner_radii

    world = World.of([rectangle((-0.75, 100.75), (198.5, 198.5), 200)], Clearance(1, 1))
    path = np.array([[-50, 0, 0.0], [-50, 0, 60], [100, 0, 60], [100, 250, 60], [200, 250, 60], [200, 300, 60]])
    radii = corner_radii(world, path, 2.0)
    origin = GeoPoint(47.0, 8.0, 400.0)
    for autopilot in ("px4", "ardupilot"):
        mission = build_mission(path, origin, MissionOptions(autopilot=autopilot), world=world, corner_radius_m=radii)
        waypoints = [i for i in mission.items if i.command is MavCmd.NAV_WAYPOINT]
        assert [i.param1 for i in waypoints] == [CORNER_STOP_S, 0.0, 0.0]


def test_a_leg_in_the_air_round_a_cylinder_is_smoothed_clear():
    """``smooth_leg`` (a tour's leg, #15): a polyline hugging a cylinder's clearance, given
    room outwards by ``legs.give_room``, is smoothed into fewer, gentler corners that stay
    clear by the independent checker with every corner cut (acceptance radius 2 m); the ends
    and the altitude are kept exactly; the planner's own polyline, whose corners sit on the
    clearance's edge, could not be cut."""
    from pso_mission.multi.legs import give_room
    from pso_mission.planning.trajectory import corner_radii, smooth_leg

    world = World.of([Cylinder((0.0, 0.0), 20.0, 100.0)], Clearance(5, 5))
    angles = np.linspace(np.pi, 0.0, 19)  # half way round at the clearance's edge (25 m), 10 degree steps
    arc = np.column_stack([25.0 * np.cos(angles) / np.cos(np.radians(5)), 25.0 * np.sin(angles) / np.cos(np.radians(5)),
                           np.full(len(angles), 50.0)])  # the polygon's edges tangent to the circle
    hugging = np.vstack([[-80.0, 0.0, 50.0], arc, [80.0, 0.0, 50.0]])
    assert collisions(world, hugging) == []
    ground = np.vstack([[hugging[0, 0], hugging[0, 1], 0.0], hugging])  # corner_hits' convention: path[0], [1] not corners
    assert corner_hits(world, ground, np.full(len(ground), 2.0)) != []
    bare = smooth_leg(hugging, world, TrajectoryOptions(corner_radius_m=2.0))  # without room: no smoothing fits
    assert bare.method == "polyline" and np.sum(bare.corner_radius_m == 0) > 10
    leg = smooth_leg(give_room(world, hugging, 3.0, 30.0), world, TrajectoryOptions(corner_radius_m=2.0))
    path = leg.path_enu
    assert leg.method != "polyline"
    assert np.array_equal(path[0], hugging[0]) and np.array_equal(path[-1], hugging[-1])
    assert np.all(path[:, 2] == 50.0)
    assert collisions(world, path) == []
    assert np.all(np.isnan(leg.corner_radius_m[[0, -1]]))
    inner = leg.corner_radius_m[1:-1]
    assert np.all(inner == 2.0)  # no stop left
    flown = np.vstack([[path[0, 0], path[0, 1], 0.0], path])
    assert corner_hits(world, flown, np.concatenate([[np.nan], leg.corner_radius_m])) == []
    assert np.array_equal(corner_radii(world, flown, 2.0)[2:-1], inner)
