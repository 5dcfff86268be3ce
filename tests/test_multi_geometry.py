"""Discs, tours and the altitude search of pso_mission.multi, judged by independent methods:
shapely for intersections of discs, Clarabel (an interior-point SOCP solver) for tours."""

import itertools

import numpy as np
import pytest
import shapely
from shapely.geometry import Point

from pso_mission.model import channel as ch
from pso_mission.model.endpoint import Requirement
from pso_mission.multi.discs import nearest_point_of_discs
from pso_mission.multi.serve import ServeProblem, common_hover_point
from pso_mission.multi.tour import TourProblem, solve_tour, tour_lengths_m
from pso_mission.multi.users import GroundUser
from pso_mission.model.world import World

clarabel = pytest.importorskip("clarabel", reason="the exact tour reference needs clarabel (pip install '.[test]')")
from pso_mission.multi.reference import exact_tour, socp_points  # noqa: E402

POLY_TOL_M = 0.01  # a 1024-gon circle is within r (1 - cos(pi/1024)) < 0.01 m of the circle for r < 2 km


def _shapely_intersection(centres, radii, outer=False):
    """Intersection of inscribed (or, ``outer``, circumscribed) 1024-gons of the discs."""
    geom = None
    grow = 1.0 / np.cos(np.pi / 1024) if outer else 1.0
    for c, r in zip(centres, radii):
        disc = Point(c).buffer(r * grow, quad_segs=256)
        geom = disc if geom is None else geom.intersection(disc)
    return geom


@pytest.mark.parametrize("seed", range(40))
def test_nearest_point_of_discs_matches_shapely(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 6))
    centres = rng.uniform(0, 400, (k, 2))
    radii = rng.uniform(50, 300, k)
    start = rng.uniform(-300, 700, 2)
    ours = nearest_point_of_discs(start, centres, radii)
    region = _shapely_intersection(centres, radii)
    if ours is None:
        # Empty for us: shapely's (slightly inscribed) polygon is empty too.
        assert region.is_empty or region.area < 1e-3
        return
    assert np.all(np.hypot(*(ours - centres).T) <= radii + 1e-6)
    if region.is_empty:  # a sliver thinner than the polygon tolerance
        return
    assert np.hypot(*(ours - start)) <= region.distance(Point(start)) + POLY_TOL_M
    # No point of the circumscribed polygons' intersection (which holds the region) is nearer.
    assert np.hypot(*(ours - start)) >= _shapely_intersection(centres, radii, outer=True).distance(Point(start)) - 1e-6


def test_degenerate_discs():
    c = np.array([[0.0, 0.0], [0.0, 0.0]])
    assert nearest_point_of_discs(np.array([10.0, 0.0]), c, np.array([5.0, 5.0])).tolist() == pytest.approx([5.0, 0.0])
    # Tangent discs: exactly one common point.
    c = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert nearest_point_of_discs(np.array([5.0, 30.0]), c, np.array([5.0, 5.0])).tolist() == pytest.approx([5.0, 0.0])
    assert nearest_point_of_discs(np.array([5.0, 30.0]), c, np.array([5.0, -1.0])) is None
    # A radius-0 disc is a point.
    assert nearest_point_of_discs(np.array([9.0, 9.0]), c[:1], np.zeros(1)).tolist() == [0.0, 0.0]


def _random_tour(seed, k, back):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 1500, (k, 2))
    radii = rng.uniform(10, 200, k)
    return TourProblem((0.0, 0.0, 10.0), centres, radii, 60.0, return_enu=(0.0, 0.0, 60.0) if back else None)


@pytest.mark.parametrize("seed", range(6))
def test_exact_enumeration_matches_socp_optimum(seed):
    problem = _random_tour(seed, 5, back=seed % 2 == 0)
    ours = solve_tour(problem, rng=np.random.default_rng(0))
    _, _, best = exact_tour(problem)
    assert ours.method == "exact-enumeration"
    assert ours.length_m == pytest.approx(best, rel=1e-6)
    # The reported points are the tour: inside the discs, and their length is the length.
    c, r = problem.centres_xy[ours.order], problem.radii_m[ours.order]
    assert np.all(np.hypot(*(ours.points_enu[:, :2] - c).T) <= r + 1e-6)
    assert tour_lengths_m(problem, ours.points_enu[None, :, :2])[0] == pytest.approx(ours.length_m)
    assert sorted(ours.order.tolist()) == list(range(5))


def test_one_disc_points_match_socp_including_two_local_minima():
    """Each point solve (start a, one disc, return b) against Clarabel's SOCP; the first case
    has two local minima on the circle, where the better one is not the scan's best sample
    (the solver once stopped 0.6 m short there)."""
    cases = [((-117.5550484, -66.05647584, 60.0), (-52.79774237, -49.27457931), 52.85340247351901,
              (181.25531825, 130.91121641, 60.0 - 32.265113470759765))]
    rng = np.random.default_rng(7)
    for _ in range(60):
        c = rng.uniform(-100, 100, 2)
        r = float(rng.uniform(1, 80))
        a = np.append(rng.uniform(-200, 200, 2), 60.0 - float(rng.choice([0.0, rng.uniform(0, 80)])))
        b = np.append(rng.uniform(-200, 200, 2), 60.0 - float(rng.choice([0.0, rng.uniform(0, 80)])))
        if rng.random() < 0.3:  # the start on the circle: a kink at the optimum
            angle = rng.uniform(0, 2 * np.pi)
            a[:2] = c + r * np.array([np.cos(angle), np.sin(angle)])
        cases.append((tuple(a), tuple(c), r, tuple(b)))
    for a, c, r, b in cases:
        problem = TourProblem(a, np.array([c]), np.array([r]), 60.0, return_enu=b)
        ours = solve_tour(problem, rng=np.random.default_rng(0), options={"polish": False})  # the point solver alone
        _, best = socp_points(problem, [0])
        assert ours.length_m == pytest.approx(best, abs=1e-6)
        assert np.hypot(*(ours.points_enu[0, :2] - np.array(c))) <= r + 1e-6


@pytest.mark.parametrize("seed", range(3))
def test_heuristic_tour_near_optimum_and_better_than_nearest_neighbour(seed):
    problem = _random_tour(100 + seed, 6, back=True)
    heuristic = solve_tour(problem, rng=np.random.default_rng(0), options={"exact_max_users": 0})
    _, _, best = exact_tour(problem)
    assert heuristic.length_m >= best - 1e-6
    assert heuristic.length_m <= best * 1.03
    # Nearest neighbour over the users' own positions, points optimised for that order.
    order, here, left = [], np.zeros(2), list(range(problem.n_users))
    while left:
        j = left.pop(int(np.argmin(np.hypot(*(problem.centres_xy[left] - here).T))))
        order.append(j)
        here = problem.centres_xy[j]
    _, nn = socp_points(problem, order)
    assert heuristic.length_m <= nn + 1e-6


def test_overlapping_discs_cost_nothing_extra():
    # Three users whose discs all contain the start's projection: the tour is the climb.
    problem = TourProblem((0.0, 0.0, 10.0), np.array([[10.0, 0.0], [0.0, 10.0], [-10.0, 0.0]]), np.full(3, 50.0), 60.0)
    result = solve_tour(problem, rng=np.random.default_rng(0))
    assert result.length_m == pytest.approx(50.0, abs=1e-6)


def _users(xy):
    return tuple(GroundUser((float(x), float(y), 0.0), f"u{i + 1}") for i, (x, y) in enumerate(xy))


def test_hover_point_found_exactly_and_altitude_search_is_cheapest():
    # Two users 240 m apart: at 60 m (P_LoS 0.75: radius ~54 m) the discs do not meet.
    problem = ServeProblem.of(World(), (0.0, 0.0, 10.0), _users([(100.0, 0.0), (340.0, 0.0)]), ch.preset("default"),
                           Requirement("min_plos", 0.75), 60.0, altitude_limits_m=(10.0, 200.0), serving_margin_m=3.0)
    centres, radii = problem.discs(60.0)
    assert radii.sum() < 240.0
    choice = common_hover_point(problem)
    assert choice.searched and choice.point_enu is not None
    z = choice.alt_m
    for i in range(2):  # every user is served there (the requirement's own test, with the margin)
        assert problem.region(i).satisfied(choice.point_enu[None])[0]
    cost = float(np.linalg.norm(choice.point_enu - problem.start))
    # No altitude of the range has a cheaper common point (shapely's intersections, 0.25 m steps).
    feasible = []
    for alt in np.arange(10.0, 200.0, 0.25):
        region = _shapely_intersection(*problem.discs(alt))
        if not region.is_empty:
            feasible.append(alt)
            assert np.hypot(region.distance(Point(0, 0)), alt - 10.0) >= cost - POLY_TOL_M
    assert feasible and z >= min(feasible) - 0.25
    assert f"{z:.2f}" in choice.reason


def test_hover_point_impossible_says_so():
    problem = ServeProblem.of(World(), (0.0, 0.0, 10.0), _users([(0.0, 100.0), (2000.0, 0.0)]), ch.preset("default"),
                           Requirement("min_plos", 0.75), 60.0, altitude_limits_m=(10.0, 120.0))
    choice = common_hover_point(problem)
    assert choice.point_enu is None and "--serve sequential" in choice.reason


@pytest.mark.parametrize("k", [2, 3, 4])
def test_hover_point_is_nearest_common_point(k):
    rng = np.random.default_rng(k)
    xy = 200 + rng.uniform(-30, 30, (k, 2))
    problem = ServeProblem.of(World(), (0.0, 0.0, 10.0), _users(xy), ch.preset("default"), Requirement("min_plos", 0.75), 60.0)
    choice = common_hover_point(problem)
    centres, radii = problem.discs(60.0)
    region = _shapely_intersection(centres, radii)
    assert not choice.searched
    assert np.hypot(*(choice.point_enu[:2])) == pytest.approx(region.distance(Point(0, 0)), abs=POLY_TOL_M)
