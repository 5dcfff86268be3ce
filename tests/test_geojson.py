"""GeoJSON obstacles: conversion to local metres, heights, and clear errors."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from shapely.geometry import Polygon

from pso_mission.errors import FileFormatError, InputError
from pso_mission.model.geodesy import GeoPoint, enu_to_geodetic
from pso_mission.model.geojson import LEVEL_HEIGHT_M, load_obstacles, obstacles_from_geojson
from pso_mission.model.world import Cylinder, Prism

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)


def lonlat(points_enu):
    pts = np.asarray(points_enu, dtype=float)
    geo = enu_to_geodetic(np.column_stack([pts, np.zeros(len(pts))]), ORIGIN)
    return [[float(lon), float(lat)] for lat, lon, _ in geo]


def polygon_feature(ring_enu, **props):
    ring = lonlat(ring_enu)
    return {"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]}}


def collection(*features):
    return {"type": "FeatureCollection", "features": list(features)}


SQUARE = [(100, 100), (140, 100), (140, 130), (100, 130)]


def test_polygon_becomes_a_prism_in_local_metres():
    (prism,) = obstacles_from_geojson(collection(polygon_feature(SQUARE, height=25, name="a")), ORIGIN)
    assert isinstance(prism, Prism) and prism.height_m == 25 and prism.name == "a"
    assert np.allclose(prism.vertices_m, SQUARE, atol=1e-6)
    assert Polygon(prism.vertices_m).area == pytest.approx(1200, rel=1e-6)


@settings(max_examples=50, deadline=None)
@given(x=st.floats(-3000, 3000), y=st.floats(-3000, 3000), w=st.floats(2, 200), d=st.floats(2, 200))
def test_rectangles_anywhere_round_trip_through_lon_lat(x, y, w, d):
    ring = [(x, y), (x + w, y), (x + w, y + d), (x, y + d)]
    (prism,) = obstacles_from_geojson(collection(polygon_feature(ring, height=10)), ORIGIN)
    assert np.allclose(prism.vertices_m, ring, atol=1e-5)


def test_multipolygon_point_and_levels_fallback():
    a = lonlat([(0, 0), (10, 0), (10, 10)])
    b = lonlat([(20, 0), (30, 0), (30, 10)])
    multi = {"type": "Feature", "properties": {"building:levels": "4"},
             "geometry": {"type": "MultiPolygon", "coordinates": [[a + a[:1]], [b + b[:1]]]}}
    mast = {"type": "Feature", "properties": {"radius": 3, "height": "35 m"},
            "geometry": {"type": "Point", "coordinates": lonlat([(50, 60)])[0]}}
    obstacles = obstacles_from_geojson(collection(multi, mast), ORIGIN)
    assert [type(o) for o in obstacles] == [Prism, Prism, Cylinder]
    assert obstacles[0].height_m == obstacles[1].height_m == 4 * LEVEL_HEIGHT_M
    assert obstacles[2].height_m == 35 and obstacles[2].radius_m == 3
    assert np.allclose(obstacles[2].center_m, (50, 60), atol=1e-6)


@pytest.mark.parametrize(
    "feature,needle",
    [
        (polygon_feature(SQUARE), "height"),
        (polygon_feature(SQUARE, height="tall"), "number"),
        (polygon_feature(SQUARE, height=-3), "negative"),
        (polygon_feature([(0, 0), (10, 10), (10, 0), (0, 10)], height=5), "self-intersecting"),
        (polygon_feature([(0, 0), (10, 0), (10, 0), (0, 10)], height=5), "repeats"),
        ({"type": "Feature", "properties": {"height": 5}, "geometry": {"type": "LineString", "coordinates": [[8, 47], [8.1, 47]]}}, "LineString"),
        ({"type": "Feature", "properties": {"height": 5}, "geometry": {"type": "Point", "coordinates": [8.5, 47.3]}}, "radius"),
        ({"type": "Feature", "properties": {"height": 5}, "geometry": {"type": "Polygon", "coordinates": [[[8.5, 47.3], [8.6, 47.3], [8.6, float("nan")], [8.5, 47.3]]]}}, "NaN"),
        ({"type": "Feature", "properties": {"height": 5}, "geometry": {"type": "Polygon", "coordinates": [[[47.3, 200.0], [8.6, 47.3], [8.6, 47.4], [47.3, 200.0]]]}}, "[lon, lat]"),
    ],
)
def test_bad_features_are_named_file_format_errors(feature, needle):
    with pytest.raises(FileFormatError) as info:
        obstacles_from_geojson(collection(polygon_feature(SQUARE, height=5), feature), ORIGIN)
    assert needle in str(info.value) and "feature 1" in str(info.value)


def test_files_empty_malformed_nan_and_empty_collection(tmp_path):
    cases = {"empty.geojson": "", "bad.geojson": '{"type": "FeatureCollection", "features": [', "nan.geojson": '{"a": NaN}',
             "none.geojson": json.dumps(collection())}
    for name, text in cases.items():
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(FileFormatError):
            load_obstacles(path, ORIGIN)
    with pytest.raises(InputError, match="does not exist"):
        load_obstacles(tmp_path / "missing.geojson", ORIGIN)


def test_oversized_file_is_refused(tmp_path, monkeypatch):
    import pso_mission.model.geojson as gj

    path = tmp_path / "big.geojson"
    path.write_text(json.dumps(collection(polygon_feature(SQUARE, height=5))))
    monkeypatch.setattr(gj, "MAX_GEOJSON_BYTES", 100)
    with pytest.raises(FileFormatError, match="over the limit"):
        load_obstacles(path, ORIGIN)


def test_the_example_city_loads(tmp_path):
    from pathlib import Path

    city = Path(__file__).resolve().parent.parent / "missions" / "city" / "city.geojson"
    obstacles = load_obstacles(city, ORIGIN)
    heights = [o.height_m for o in obstacles]
    assert 24 <= len(obstacles) <= 80 and min(heights) < 20 and max(heights) > 65
