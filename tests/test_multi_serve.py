"""Tours and fleets in seeded random cities: every path checked by tests/independent.py
(shapely), every user served at its requirement, vehicles kept apart (checked by dense
sampling in time, not by the exact method of the code)."""

import math

import numpy as np
import pytest

from pso_mission.model import channel as ch
from pso_mission.model.citygen import random_city
from pso_mission.model.endpoint import Requirement
from pso_mission.multi.fleet import plan_fleet, timeline
from pso_mission.multi.serve import ServeProblem, plan_tour, tour_corner_radii
from pso_mission.multi.users import GroundUser
from pso_mission.model.world import Clearance

from independent import collisions, corner_hits

CLIMB_DEG = 30.0


def _city_problem(seed, k, then="rtl", hold_s=10.0, requirement=None):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(150, 850, (k, 2))
    world = random_city(np.random.default_rng(seed), 25, 1000.0, keep_clear_m=[(50, 50, 40)] + [(x, y, 15) for x, y in xy],
                        clearance=Clearance(5, 5), height_range_m=(20, 120))
    users = tuple(GroundUser((float(x), float(y), 0.0), f"u{i + 1}", requirement if i == 0 else None)
                  for i, (x, y) in enumerate(xy))
    return ServeProblem.of(world, (50.0, 50.0, 10.0), users, ch.preset("default"), Requirement("min_plos", 0.75), 80.0,
                        altitude_limits_m=(10.0, 150.0), climb_limit_deg=CLIMB_DEG, serving_margin_m=3.0, hold_s=hold_s,
                        then=then)


def _check_path(world, path):
    path = np.asarray(path)
    assert collisions(world, path) == []
    assert np.all(world.points_in_area(path))
    seg = np.diff(path, axis=0)
    horizontal = np.hypot(seg[:, 0], seg[:, 1])
    vertical_only = horizontal < 1e-6  # the vertical take-off
    assert np.all(vertical_only | (np.abs(seg[:, 2]) <= horizontal * math.tan(math.radians(CLIMB_DEG)) + 1e-6))


@pytest.mark.parametrize("seed,then", [(1, "rtl"), (2, "land"), (3, None)])
def test_tour_is_safe_and_serves_everyone(seed, then):
    problem = _city_problem(seed, 4, then=then, requirement=Requirement("min_rate_mbps", 14.0))
    plan = plan_tour(problem, rng=np.random.default_rng(0))
    _check_path(problem.world, plan.path_enu)
    assert sorted(plan.order.tolist()) == [0, 1, 2, 3]
    assert np.allclose(plan.path_enu[0], [50, 50, 0])
    if then == "rtl":
        assert np.allclose(plan.path_enu[-1], [50, 50, 80])
    arrivals = [s.arrival_s for s in plan.services]
    assert arrivals == sorted(arrivals)
    for service, user, index in zip(plan.services, plan.order, plan.hold_index):
        assert np.allclose(plan.path_enu[index], service.point_enu)
        req = problem.users[user].requirement or problem.requirement
        # The requirement met 3 m further out (the margin), recomputed from the channel formulas.
        region = problem.region(int(user))
        assert region.satisfied(service.point_enu[None])[0]
        if req.kind.value == "min_rate_mbps":
            assert service.rate_mbps >= req.value - 1e-9
        else:
            assert service.plos >= req.value - 1e-9
        assert service.hold_s == 10.0
    # Arrival of each stop = flown length so far / speed + the holds before it.
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(plan.path_enu, axis=0), axis=1))])
    waited = 0.0
    for service, index in zip(plan.services, plan.hold_index):
        assert service.arrival_s == pytest.approx(lengths[index] / problem.speed_m_s + waited)
        waited += service.hold_s


def _sampled_min_distance(lines, dt=0.05):
    best = math.inf
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            (ti, pi), (tj, pj) = lines[i], lines[j]
            lo, hi = max(ti[0], tj[0]), min(ti[-1], tj[-1])
            if hi <= lo:
                continue
            t = np.arange(lo, hi, dt)
            a = np.column_stack([np.interp(t, ti, pi[:, k]) for k in range(3)])
            b = np.column_stack([np.interp(t, tj, pj[:, k]) for k in range(3)])
            best = min(best, float(np.min(np.linalg.norm(a - b, axis=1))))
    return best


@pytest.mark.parametrize("separation", ["layers", "time"])
def test_fleet_is_safe_apart_and_above_its_lower_bound(separation):
    problem = _city_problem(7, 6, then="land")
    fleet = plan_fleet(problem, 2, rng=np.random.default_rng(0), separation=separation, separation_m=15.0)
    served = sorted(i for group in fleet.assignment for i in group)
    assert served == list(range(6))
    lines = []
    for u, plan in enumerate(fleet.plans):
        assert plan is not None
        _check_path(problem.world, plan.path_enu)
        for service in plan.services:
            assert service.point_enu[2] == pytest.approx(fleet.altitudes_m[u])
        lines.append(timeline(plan, problem.speed_m_s, float(fleet.launch_delay_s[u]), problem.then))
    assert _sampled_min_distance(lines) >= 15.0 - 1e-6
    assert fleet.min_separation_m >= 15.0 - 1e-6
    if separation == "layers":
        assert fleet.altitudes_m.tolist() == [80.0, 95.0]
    else:
        assert fleet.altitudes_m.tolist() == [80.0, 80.0]
    assert fleet.lower_bound_s <= fleet.makespan_s + 1e-9
    ends = [max(s.arrival_s + s.hold_s for s in p.services) + d for p, d in zip(fleet.plans, fleet.launch_delay_s)]
    assert fleet.makespan_s == pytest.approx(max(ends))


def test_fleet_beats_one_uav_on_makespan():
    problem = _city_problem(8, 6, then=None)
    one = plan_fleet(problem, 1, rng=np.random.default_rng(0))
    three = plan_fleet(problem, 3, rng=np.random.default_rng(0))
    assert three.makespan_s < one.makespan_s
    assert one.lower_bound_s <= one.makespan_s + 1e-9


def _raw_tour_path(problem, plan):
    """The tour's stops joined by the leg planner's own polylines (no room kept, no smoothing),
    after a vertical take-off at home: (path (k, 3), path index of each stop)."""
    from pso_mission.multi.legs import plan_leg

    here = problem.start
    path, index = [np.array([[here[0], here[1], 0.0]]), here[None]], []
    count = 2
    targets = [plan.path_enu[i] for i in plan.hold_index] + [plan.path_enu[-1]]
    for target in targets:
        leg = plan_leg(problem.world, here, target, channel=problem.channel, energy=problem.energy,
                       speed_m_s=problem.speed_m_s, climb_limit_deg=CLIMB_DEG, rng=np.random.default_rng(0))
        path.append(leg[1:])
        count += len(leg) - 1
        index.append(count - 1)
        here = target
    return np.vstack(path), index[: len(plan.hold_index)]


def _predicted_s(problem, path, hold_index, holds_s, radii):
    """Predicted ArduCopter time (s) of a tour: rest to rest between holds and corner stops
    (pso_mission.mavlink.flighttime), plus the holds and the corner stops' delays."""
    from pso_mission.mavlink.flighttime import autopilot_defaults, predict_flight
    from pso_mission.planning.trajectory import CORNER_STOP_S

    stops = set(np.flatnonzero(radii == 0).tolist())
    cuts = sorted(set(hold_index) | stops) + [len(path) - 1]
    total, a = 0.0, 0
    for b in cuts:
        if b > a:
            total += predict_flight(path[a: b + 1], autopilot_defaults("ardupilot"), speed_m_s=problem.speed_m_s,
                                    vertical_takeoff=a == 0, airborne=a != 0).time_s
            a = b
    return total + sum(holds_s) + len(stops) * CORNER_STOP_S


def test_tour_legs_are_smoothed_like_one_users_path():
    """A planner's leg round buildings hugs the clearance, so its corners become stops; the
    tour's legs keep room and are smoothed (as a single user's path): collision-free and within
    the climb limit by the independent checker, every corner the autopilot cuts clear, a hold
    per user at its serving point, fewer corner stops and a shorter predicted flight."""
    raw_stops = smooth_stops = 0
    raw_time = smooth_time = 0.0
    for seed in (3, 4, 5):
        problem = _city_problem(seed, 3)
        plan = plan_tour(problem, rng=np.random.default_rng(0))
        _check_path(problem.world, plan.path_enu)
        radii = tour_corner_radii(problem.world, plan.path_enu, plan.hold_index, 2.0)
        assert corner_hits(problem.world, plan.path_enu, radii) == []
        assert len(plan.hold_index) == 3 and len(set(plan.hold_index)) == 3
        for service, index in zip(plan.services, plan.hold_index):
            assert np.allclose(plan.path_enu[index], service.point_enu) and service.hold_s == 10.0
        raw, raw_index = _raw_tour_path(problem, plan)
        raw_radii = tour_corner_radii(problem.world, raw, raw_index, 2.0)
        holds = [s.hold_s for s in plan.services]
        raw_stops += int(np.sum(raw_radii == 0))
        smooth_stops += int(np.sum(radii == 0))
        raw_time += _predicted_s(problem, raw, raw_index, holds, raw_radii)
        smooth_time += _predicted_s(problem, plan.path_enu, plan.hold_index, holds, radii)
    assert raw_stops >= 10, "these cities were chosen for legs round buildings"
    assert smooth_stops <= raw_stops / 5
    assert smooth_time < raw_time - 30.0


@pytest.mark.parametrize("seed", [1, 5])
def test_tour_corners_cut_into_the_clearance_become_stops(seed):
    """The single-user trajectory's corner rule on a tour: a corner the autopilot would cut
    within its acceptance radius into the clearance is a stop (a waypoint with a hold);
    every corner left to cut is clear by the independent checker."""
    from pso_mission.mavlink.mission import MavCmd
    from pso_mission.model.geodesy import GeoPoint
    from pso_mission.mavlink.missionbuild import MissionOptions, build_mission
    from pso_mission.planning.trajectory import CORNER_STOP_S

    problem = _city_problem(seed, 4)
    plan = plan_tour(problem, rng=np.random.default_rng(0))
    # The planner's own legs (no room, no smoothing): corners on the clearance's edge.
    path, hold_index = _raw_tour_path(problem, plan)
    holds = dict(zip(hold_index, plan.holds_by_path_index.values()))
    radii = tour_corner_radii(problem.world, path, hold_index, 2.0)
    assert np.isnan(radii[list(hold_index)]).all()
    cut_everywhere = np.where(np.isnan(radii), np.nan, 2.0)
    risky = corner_hits(problem.world, path, cut_everywhere)
    assert risky, "this city was chosen for corners that cannot be cut"
    assert corner_hits(problem.world, path, radii) == []
    assert set(np.flatnonzero(radii == 0)) >= set(risky)
    mission = build_mission(path, GeoPoint(47.0, 8.0, 400.0), MissionOptions(hold_s=10.0), world=problem.world,
                            holds_s=holds, corner_radius_m=radii)
    waypoints = [i for i in mission.items if i.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME)]
    # one item per path point after the take-off's top: stops where the corner is risky, holds at the users
    assert len(waypoints) == len(path) - 2
    for index, item in zip(range(2, len(path)), waypoints):
        if index in holds:
            assert item.command is MavCmd.NAV_LOITER_TIME
        elif index in risky:
            assert item.param1 == CORNER_STOP_S
