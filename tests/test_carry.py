"""What a plan file carries of the world (issue #16): the obstacles within reach of the
flight, judged independently with shapely; the clearance watch never misses one."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from pso_mission.errors import InputError
from pso_mission.jsonfile import dumps_readable
from pso_mission.mavlink.files import read_mission
from pso_mission.mavlink.missionbuild import MissionOptions
from pso_mission.model import channel as ch
from pso_mission.model.endpoint import Requirement
from pso_mission.model.geodesy import GeoPoint
from pso_mission.model.world import Clearance, Cylinder, World, rectangle
from pso_mission.pipeline import plan_mission
from pso_mission.planning.carry import REACH_MARGIN_M, WATCH_SEARCH_M, carried_plan
from pso_mission.planning.contract import Plan, PlanProblem, plan_from_metadata
from pso_mission.report import read_report
from pso_mission.vehicle.clearance_watch import OUTSIDE_SCOPE, ClearanceWatch

HOME = GeoPoint(47.397742, 8.545594, 488.0)


def _footprint(o):
    return Point(o.center_m).buffer(o.radius_m, quad_segs=64) if isinstance(o, Cylinder) else Polygon(o.vertices_m)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """A 1.1 km flight across a 3 x 3 km map of 600 buildings and posts, written as both files."""
    rng = np.random.default_rng(16)
    xy = rng.uniform(-1500.0, 1500.0, (600, 2))
    xy = xy[np.hypot(*xy.T) > 40.0]
    xy = xy[np.hypot(xy[:, 0] - 1000.0, xy[:, 1] - 500.0) > 40.0]
    obstacles = tuple(Cylinder(tuple(p), 6.0, 90.0) if k % 2 else rectangle(tuple(p), (14.0, 9.0), 90.0)
                      for k, p in enumerate(xy))
    world = World(obstacles, Clearance(5.0, 5.0), ((-1500.0, 1500.0), (-1500.0, 1500.0)))
    problem = PlanProblem(world=world, start_enu=(0.0, 0.0, 60.0), user_enu=(1000.0, 500.0, 0.0),
                          channel=ch.preset("default"), requirement=Requirement("min_plos", 0.75), altitude_m=60.0,
                          serving_margin_m=3.0, origin=HOME)
    folder = tmp_path_factory.mktemp("carry")
    outcome = plan_mission(problem, seed=0, mission=MissionOptions(), mission_path=folder / "m.plan",
                           report_path=folder / "r.json", obstacle_source=("city.geojson", "ab" * 32))
    return outcome, folder


def test_the_files_carry_the_obstacles_within_reach_and_say_how_many_were_left_out(planned):
    outcome, folder = planned
    full = outcome.plan
    carried = read_report(folder / "r.json").plan
    from_mission = plan_from_metadata(read_mission(folder / "m.plan").metadata)
    assert from_mission == carried
    scope = carried.problem.obstacle_scope
    n_full, n_kept = len(full.problem.world.obstacles), len(carried.problem.world.obstacles)
    assert 0 < n_kept < n_full and scope.n_left_out == n_full - n_kept
    assert (scope.source, scope.source_sha256, scope.margin_m) == ("city.geojson", "ab" * 32, REACH_MARGIN_M)
    kept = set(carried.problem.world.obstacles)
    dropped = [o for o in full.problem.world.obstacles if o not in kept]
    # Independently (shapely): no dropped obstacle reaches into the recorded region, and every
    # one is farther than the watch looks from the flown path and from the way home from any of it.
    region = Polygon(scope.region_enu)
    flown = carried.path_enu[:, :2]
    hull = LineString(np.vstack([flown, [[0.0, 0.0]], carried.problem.user[None, :2]])).convex_hull
    for o in dropped:
        shape = _footprint(o)
        assert not shape.intersects(region)
        assert shape.distance(hull) > WATCH_SEARCH_M
        assert shape.distance(LineString(flown)) > REACH_MARGIN_M - 1.0
    # Nothing the vehicle can reach is lost: the kept obstacles are exactly those reaching in.
    for o in full.problem.world.obstacles:
        assert (o in kept) == _footprint(o).intersects(region)


def test_the_watch_reads_the_carried_plan_as_the_full_one_where_it_can_and_holds_elsewhere(planned):
    outcome, folder = planned
    full = outcome.plan
    carried = read_report(folder / "r.json").plan
    whole = ClearanceWatch(full.problem.world, HOME)
    part = ClearanceWatch(carried.problem.world, HOME, scope=carried.problem.obstacle_scope)
    flown = carried.path_enu
    rng = np.random.default_rng(1)
    # Along the flight, and up to 150 m off it (the straying the margin allows): the same readings.
    t = rng.uniform(0, 1, 300)
    k = rng.integers(0, len(flown) - 1, 300)
    points = flown[k] + t[:, None] * (flown[k + 1] - flown[k])
    angle = rng.uniform(0, 2 * np.pi, 300)
    offset = rng.uniform(0, REACH_MARGIN_M - WATCH_SEARCH_M - 2.0, 300)
    points[:, :2] += np.column_stack([np.cos(angle), np.sin(angle)]) * offset[:, None]
    points[:, 2] = rng.uniform(0.0, 100.0, 300)
    for p in points:
        a, b = whole.judge_enu(p), part.judge_enu(p)
        assert (a.too_close, a.clearance_m) == (b.too_close, b.clearance_m)
    # Far off it (the map's corner): too close, named as outside the plan's obstacles.
    far = part.judge_enu(np.array([-1400.0, 1400.0, 60.0]))
    assert far.too_close and far.obstacle == OUTSIDE_SCOPE
    leg = part.judge_leg(flown[1], np.array([-1400.0, 1400.0, 60.0]))
    assert leg.too_close and leg.obstacle == OUTSIDE_SCOPE
    assert part.covers_route_enu(flown) and not part.covers_route_enu(np.array([flown[1], [-1400.0, 1400.0, 60.0]]))


def test_a_scoped_problem_is_not_planned_again_and_reads_back_exactly(planned):
    outcome, folder = planned
    carried = read_report(folder / "r.json").plan
    with pytest.raises(InputError, match="only the obstacles within 250 m"):
        carried.problem.validate()
    assert Plan.from_dict(json.loads(json.dumps(carried.to_dict()))) == carried
    # A plan with nothing left out carries no scope: itself, its dict as before.
    assert carried_plan(outcome.plan, margin_m=5000.0) is outcome.plan
    assert "obstacle_scope" not in outcome.plan.to_dict()["problem"]


def test_readable_json_is_the_same_value_with_bulk_geometry_on_one_line(planned):
    outcome, folder = planned
    data = read_report(folder / "r.json").to_dict()
    text = dumps_readable(data)
    assert json.loads(text) == json.loads(json.dumps(data))
    line = next(line for line in text.splitlines() if '"obstacles":' in line)
    assert line.rstrip().endswith("],") or line.rstrip().endswith("]")
    assert (folder / "r.json").read_text().count("\n") < 400
