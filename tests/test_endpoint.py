import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pso_mission.model import channel as ch
from pso_mission.model.endpoint import Requirement, ServingRegion
from pso_mission.errors import InputError


def region(kind, value, preset="paper"):
    return ServingRegion((1950.0, 1950.0, 0.0), ch.preset(preset), Requirement(kind, value), 800.0)


def test_paper_radius_closed_form():
    r = region("min_plos", 0.83).radius_at(800.0)
    expected = 800 / math.tan(math.radians(15 + (0.83 / 0.36) ** (1 / 0.21)))
    assert r == pytest.approx(expected, rel=1e-12)
    assert r == pytest.approx(316.8, abs=0.05)


@pytest.mark.parametrize("kind,value", [("min_plos", 0.83), ("min_rate_fraction", 0.97), ("min_rate_mbps", 15.0)])
def test_boundary_of_region_meets_requirement_exactly(kind, value):
    reg = region(kind, value)
    r = reg.radius_at(800.0)
    assert r > 0
    inside = np.array([[1950 + r * 0.999, 1950, 800]])
    outside = np.array([[1950 + r * 1.001, 1950, 800]])
    assert reg.satisfied(inside)[0]
    assert not reg.satisfied(outside)[0]


def test_fraction_097_matches_table2_neighbourhood():
    # Table 2: 96.68 % at x=y=1700 (354 m from B) and 98.30 % at 1800 (212 m).
    r = region("min_rate_fraction", 0.97).radius_at(800.0)
    assert 212 < r < 354


def test_unreachable_requirements():
    assert region("min_plos", 0.95).radius_at(800.0) == -1.0
    assert region("min_rate_mbps", 1e6).radius_at(800.0) == -1.0
    assert region("min_plos", 0.5).radius_at(0.0) == -1.0


@pytest.mark.parametrize("kind,value", [("min_plos", 0), ("min_plos", 1.5), ("min_rate_fraction", 2), ("min_rate_mbps", -1), ("max_fun", 1)])
def test_bad_requirements(kind, value):
    with pytest.raises(InputError):
        Requirement(kind, value)


@settings(max_examples=50, deadline=None)
@given(alt=st.floats(50, 2000), tau=st.floats(0.3, 0.89))
def test_radius_is_consistent_with_metric(alt, tau):
    reg = region("min_plos", tau)
    r = reg.radius_at(alt)
    assert r >= 0
    angle = math.radians(15 + (tau / 0.36) ** (1 / 0.21))
    assert math.isclose(r, alt / math.tan(angle), rel_tol=1e-9)
    point = np.array([[1950 + r * 0.99, 1950, alt]])
    assert reg.satisfied(point)[0]


def test_nearest_point_is_on_the_disc():
    reg = region("min_plos", 0.83)
    p = reg.nearest_point(np.array([50.0, 50.0, 800.0]), 800.0)
    assert np.hypot(p[0] - 1950, p[1] - 1950) == pytest.approx(reg.radius_at(800.0))
    assert p[0] == pytest.approx(p[1])


@pytest.mark.parametrize("kind,value", [("min_plos", 0.83), ("min_rate_mbps", 15.0)])
def test_margin_shrinks_the_region_by_exactly_the_margin(kind, value):
    plain = region(kind, value)
    reg = ServingRegion(plain.user_enu, plain.channel, plain.requirement, 800.0, margin_m=5.0)
    r = plain.radius_at(800.0)
    assert reg.radius_at(800.0) == pytest.approx(r - 5.0)
    # a point 4 m inside the full region's edge is served, but not with a 5 m margin
    for angle in np.linspace(0, 2 * np.pi, 7):
        p = np.array([[1950 + (r - 4.0) * np.cos(angle), 1950 + (r - 4.0) * np.sin(angle), 800.0]])
        q = np.array([[1950 + (r - 6.0) * np.cos(angle), 1950 + (r - 6.0) * np.sin(angle), 800.0]])
        assert plain.satisfied(p)[0] and not reg.satisfied(p)[0]
        assert reg.satisfied(q)[0]
    assert reg.satisfied(reg.point_b[None])[0]
    with pytest.raises(InputError):
        ServingRegion(plain.user_enu, plain.channel, plain.requirement, 800.0, margin_m=-1.0)
