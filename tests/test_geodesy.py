"""Local ENU <-> WGS84 round trips, and an independent distance check."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pso_mission.errors import InputError
from pso_mission.model.geodesy import GeoPoint, enu_to_geodetic, geodetic_to_enu, parse_lat_lon
from pso_mission.mavlink.mission import deg_to_e7

origins = st.builds(GeoPoint, st.floats(-80, 80), st.floats(-179.9, 179.9), st.floats(-400, 4000))
local = st.tuples(st.floats(-5000, 5000), st.floats(-5000, 5000), st.floats(-100, 1000))


@settings(max_examples=200, deadline=None)
@given(origin=origins, point=local)
def test_enu_geodetic_enu_round_trip_is_sub_millimetre(origin, point):
    back = geodetic_to_enu(enu_to_geodetic(np.array([point]), origin), origin)[0]
    assert np.allclose(back, point, atol=1e-6)


@settings(max_examples=200, deadline=None)
@given(origin=origins, point=local)
def test_e7_rounding_moves_a_point_by_at_most_a_centimetre(origin, point):
    lat, lon, alt = enu_to_geodetic(np.array([point]), origin)[0]
    rounded = np.array([[deg_to_e7(lat) / 1e7, deg_to_e7(lon) / 1e7, alt]])
    moved = geodetic_to_enu(rounded, origin)[0] - np.asarray(point)
    # 0.5e-7 deg is 5.6 mm of latitude; of longitude it is less.
    assert math.hypot(moved[0], moved[1]) <= 0.008


def test_origin_maps_to_zero_and_north_is_plus_y():
    origin = GeoPoint(47.397742, 8.545594, 488.0)
    assert np.allclose(geodetic_to_enu(np.array([[47.397742, 8.545594, 488.0]]), origin), 0, atol=1e-9)
    north = geodetic_to_enu(np.array([[47.397742 + 0.001, 8.545594, 488.0]]), origin)[0]
    # Independent figure: one thousandth of a degree of latitude at 47.4 deg is ~111.2 m.
    assert north[1] == pytest.approx(111.2, abs=0.3) and abs(north[0]) < 1e-6


def test_parse_lat_lon_hints_at_swapped_order():
    with pytest.raises(InputError, match="swap"):
        parse_lat_lon("120.0,45.0", "--home")
