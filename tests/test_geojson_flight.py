"""Obstacle data that cannot silently miss (#13 items 2 and 4, loading side).

Each case writes its own file; the claims of the error (distance, cause, counts) are
checked independently: pymap3d's Vincenty distance on the ellipsoid and shapely
footprints built straight from the file's numbers, no code shared with the reader.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import numpy as np
import pymap3d
import pymap3d.vincenty
import pytest
import shapely
from shapely.geometry import Polygon, box

from pso_mission.errors import FileFormatError
from pso_mission.model.geojson import AREA_MARGIN_M, load_obstacles, load_obstacles_for_flight
from pso_mission.model.geodesy import GeoPoint

ROOT = Path(__file__).resolve().parent.parent
CITY = ROOT / "missions" / "city" / "city.geojson"
HOME = GeoPoint(47.397742, 8.545594, 488.0)
USER = GeoPoint(47.4008448, 8.5499654, 488.0)


def _positions(data):
    """Every [a, b] position of the file, as written."""
    out = []
    for feature in data["features"]:
        geometry = feature["geometry"]
        if geometry["type"] == "Polygon":
            out += [p for ring in geometry["coordinates"][:1] for p in ring]
        elif geometry["type"] == "MultiPolygon":
            out += [p for poly in geometry["coordinates"] for p in poly[0]]
        else:
            out.append(geometry["coordinates"])
    return np.array(out, dtype=float)


def _map_positions(data, fn):
    """A copy of ``data`` with every position ``[a, b]`` replaced by ``fn(a, b)``."""
    def walk(value):
        if isinstance(value, list) and value and isinstance(value[0], (int, float)):
            return [*fn(value[0], value[1]), *value[2:]]
        return [walk(v) for v in value]

    data = json.loads(json.dumps(data))
    for feature in data["features"]:
        feature["geometry"]["coordinates"] = walk(feature["geometry"]["coordinates"])
    return data


def _swap(data):
    return _map_positions(data, lambda a, b: (b, a))


def _km(message: str) -> float:
    number, unit = re.search(r"the nearest is ([\d,.]+) (km|m) from the flight", message).groups()
    return float(number.replace(",", "")) * (1000.0 if unit == "km" else 1.0)


def _local_footprints(data, home):
    """Shapely footprints in local metres, straight from the file's [lon, lat] (pymap3d, not our geodesy)."""
    shapes = []
    for feature in data["features"]:
        geometry = feature["geometry"]
        if geometry["type"] == "Point":
            lon, lat = geometry["coordinates"][:2]
            e, n, _ = pymap3d.geodetic2enu(lat, lon, home.alt_m, home.lat_deg, home.lon_deg, home.alt_m)
            shapes.append(shapely.Point(float(e), float(n)).buffer(float(feature["properties"]["radius"]), quad_segs=64))
            continue
        polys = [geometry["coordinates"]] if geometry["type"] == "Polygon" else geometry["coordinates"]
        for poly in polys:
            ring = np.array(poly[0], dtype=float)
            e, n, _ = pymap3d.geodetic2enu(ring[:, 1], ring[:, 0], home.alt_m, home.lat_deg, home.lon_deg, home.alt_m)
            shapes.append(Polygon(np.column_stack([e, n])))
    return shapes


def _area_box(home, user):
    e, n, _ = pymap3d.geodetic2enu(user.lat_deg, user.lon_deg, home.alt_m, home.lat_deg, home.lon_deg, home.alt_m)
    margin = max(AREA_MARGIN_M, float(np.hypot(e, n)))
    return box(min(0, e) - margin, min(0, n) - margin, max(0, e) + margin, max(0, n) + margin)


def test_the_city_file_relates_to_its_flight():
    loaded = load_obstacles_for_flight(CITY, HOME, USER)
    data = json.loads(CITY.read_text())
    shapes = _local_footprints(data, HOME)
    area = _area_box(HOME, USER)
    assert len(loaded.obstacles) == sum(s.intersects(area) for s in shapes) == loaded.n_total
    assert loaded.n_ignored == 0 and "none outside it" in loaded.describe()


def test_swapped_lat_lon_is_refused_with_the_distance_and_the_cause(tmp_path):
    data = json.loads(CITY.read_text())
    swapped = tmp_path / "city.geojson"
    swapped.write_text(json.dumps(_swap(data)))
    with pytest.raises(FileFormatError) as info:
        load_obstacles_for_flight(swapped, HOME, USER)
    message = str(info.value)
    assert "\n" not in message and "[lat, lon]" in message and "swap each pair" in message
    # The distance it states: the nearest vertex as the file is read ([lon, lat]), on the ellipsoid.
    as_read = _positions(_swap(data))
    dist = min(
        min(float(pymap3d.vincenty.vdist(p.lat_deg, p.lon_deg, lat, lon)[0]) for lon, lat in as_read)
        for p in (HOME, USER)
    )
    assert dist > 1_000_000
    assert _km(message) == pytest.approx(dist, rel=0.01)
    # The cause it states: swapped back, the footprints lie where the flight is.
    shapes = _local_footprints(data, HOME)
    hits = sum(s.intersects(_area_box(HOME, USER)) for s in shapes)
    assert hits == len(shapes) and f"{hits} of them lie within the planning area" in message


def test_swapped_positions_out_of_range_say_swap(tmp_path):
    canberra = GeoPoint(-35.363261, 149.165230, 584.0)
    square = [[-35.3630, 149.1660], [-35.3630, 149.1663], [-35.3627, 149.1663], [-35.3627, 149.1660], [-35.3630, 149.1660]]
    path = tmp_path / "cbr.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"height": 20}, "geometry": {"type": "Polygon", "coordinates": [square]}}]}))
    with pytest.raises(FileFormatError, match=r"look like \[lat, lon\]: swap each pair"):
        load_obstacles_for_flight(path, canberra, GeoPoint(-35.36, 149.17, 584.0))


def test_a_file_of_another_city_is_refused_with_the_distance(tmp_path):
    canberra, user = GeoPoint(-35.363261, 149.165230, 584.0), GeoPoint(-35.3605, 149.1680, 584.0)
    with pytest.raises(FileFormatError) as info:
        load_obstacles_for_flight(CITY, canberra, user)
    message = str(info.value)
    assert "Wrong file or wrong city" in message and "[lat, lon]" not in message
    positions = _positions(json.loads(CITY.read_text()))
    dist = min(float(pymap3d.vincenty.vdist(p.lat_deg, p.lon_deg, lat, lon)[0]) for lon, lat in positions for p in (canberra, user))
    assert _km(message) == pytest.approx(dist, rel=0.01)


def test_obstacles_a_few_km_off_are_refused_with_the_local_distance(tmp_path):
    data = json.loads(CITY.read_text())
    shifted = _map_positions(data, lambda lon, lat: (lon, lat + 0.05))  # about 5.6 km north
    path = tmp_path / "north.geojson"
    path.write_text(json.dumps(shifted))
    with pytest.raises(FileFormatError) as info:
        load_obstacles_for_flight(path, HOME, USER)
    shapes = _local_footprints(shifted, HOME)
    e, n, _ = pymap3d.geodetic2enu(USER.lat_deg, USER.lon_deg, HOME.alt_m, HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
    corridor = shapely.LineString([(0, 0), (e, n)])
    dist = min(corridor.distance(s) for s in shapes)
    assert _km(str(info.value)) == pytest.approx(dist, rel=0.01, abs=60)


@pytest.mark.parametrize("crs,ok", [
    ({"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}, True),
    ({"type": "name", "properties": {"name": "EPSG:4326"}}, True),
    ({"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::2056"}}, False),
    ({"type": "name", "properties": {"name": "EPSG:3857"}}, False),
    ({"type": "link", "properties": {"href": "http://example.com/crs/42", "type": "proj4"}}, False),
    ("EPSG:32632", False),
])
def test_a_crs_other_than_wgs84_is_refused(tmp_path, crs, ok):
    data = json.loads(CITY.read_text())
    data["crs"] = crs
    path = tmp_path / "crs.geojson"
    path.write_text(json.dumps(data))
    if ok:
        assert len(load_obstacles_for_flight(path, HOME, USER).obstacles) == len(_local_footprints(data, HOME))
        return
    with pytest.raises(FileFormatError) as info:
        load_obstacles_for_flight(path, HOME, USER)
    assert "WGS 84" in str(info.value) and "ogr2ogr" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("offset", [(465_000.0, 5_250_000.0), (0.0, 0.0)])
def test_projected_metres_are_refused(tmp_path, offset):
    """The city in local metres: with a UTM-like false origin (out of range), and without (in range, too wide)."""
    data = json.loads(CITY.read_text())
    metres = json.loads(json.dumps(data))
    for feature, shape in zip(metres["features"], _local_footprints(data, HOME)):
        if feature["geometry"]["type"] == "Point":
            x, y = shape.centroid.coords[0]
            feature["geometry"]["coordinates"] = [round(x + offset[0], 2), round(y + offset[1], 2)]
            continue
        ring = [[round(x + offset[0], 2), round(y + offset[1], 2)] for x, y in shape.exterior.coords]
        feature["geometry"] = {"type": "Polygon", "coordinates": [ring]}
    path = tmp_path / "utm.geojson"
    path.write_text(json.dumps(metres))
    for load in (lambda: load_obstacles_for_flight(path, HOME, USER), lambda: load_obstacles(path, HOME)):
        with pytest.raises(FileFormatError) as info:
            load()
        assert "metres" in str(info.value) and "WGS 84" in str(info.value)


def test_only_the_obstacles_that_reach_the_area_are_kept(tmp_path):
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        from bench_geojson_load import make_district
    finally:
        sys.path.pop(0)
    data = make_district(3000, seed=3, spacing_m=60.0)
    path = tmp_path / "district.geojson"
    path.write_text(json.dumps(data))
    user = GeoPoint(*pymap3d.enu2geodetic(300.0, 200.0, 0.0, HOME.lat_deg, HOME.lon_deg, HOME.alt_m)[:2], HOME.alt_m)
    start = time.process_time()
    loaded = load_obstacles_for_flight(path, HOME, user)
    cpu_s = time.process_time() - start
    shapes = _local_footprints(data, HOME)
    area = _area_box(HOME, user)
    must = [s for s in shapes if s.intersects(area)]
    assert loaded.n_total == len(shapes) and 0 < len(must) < len(shapes)
    kept = [Polygon(o.vertices_m) for o in loaded.obstacles]
    # Every footprint that reaches the area is kept; nothing kept lies beyond its bounding-box test.
    assert len(kept) >= len(must)
    assert all(box(*k.bounds).intersects(area) for k in kept)
    kept_tree = shapely.STRtree(kept)
    for s in must:
        assert any(kept[i].equals_exact(s, 1e-6) or kept[i].symmetric_difference(s).area < 1e-3
                   for i in kept_tree.query(s))
    assert loaded.n_ignored == len(shapes) - len(kept)
    assert f"{len(kept)} obstacles within the planning area, {loaded.n_ignored} outside it ignored" == loaded.describe()
    assert cpu_s < 3.0  # about 0.15 s on an idle core; generous for a shared machine
