"""Obstacles from GeoJSON, in the local ENU frame of a given origin, checked against the flight.

Accepted (RFC 7946, positions ``[lon, lat]`` in WGS 84 degrees; a third coordinate is ignored):

- ``Polygon`` and ``MultiPolygon`` features: buildings, extruded from the ground to the
  ``height`` property in metres. Without ``height``, OSM's ``building:levels`` times
  :data:`LEVEL_HEIGHT_M` (3 m a storey) is used. Holes (courtyards) are filled: the
  outer ring is the obstacle, which is the safe side; so is OSM's ``min_height`` (a part
  that starts above the ground still blocks from the ground up).
- ``Point`` features with ``radius`` and ``height`` (metres): vertical cylinders
  (masts, trees, cranes).

A FeatureCollection or a single Feature is read; a bare geometry has no properties
to carry its height, so it is refused. Heights may be numbers or numeric strings
(``"12"``, ``"12 m"``, ``"40 ft"``, as OSM writes them). An old-style (2008) ``crs``
member must name WGS 84 / CRS84; any other is refused, as are coordinates that look
like projected metres (UTM, Web Mercator, national grids).

Everything else is a clear :class:`~pso_mission.errors.FileFormatError` naming the
feature: empty or oversized files, malformed JSON, unknown geometry types,
non-numeric or negative heights, NaN or repeated coordinates, self-intersecting rings.

Relating obstacles to a flight (:func:`load_obstacles_for_flight`): only obstacles
whose footprint reaches into the planning area (:func:`flight_area_m`) are kept; when
the file has obstacles but none reaches it, the reader refuses with the distance to
the nearest one and the likely cause: swapped ``[lat, lon]`` (found by trying the
swap), the wrong file or city, or metres instead of degrees.

The work is vectorised: one pass in Python gathers the positions, then the checks,
the conversion to local metres (one pymap3d call) and the footprint tests (shapely)
run on all of them at once; a 10,000-building district loads in well under a second
(``tools/bench_geojson_load.py``).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import FileFormatError, InputError
from .geodesy import GeoPoint, geodetic_to_enu, great_circle_m
from .world import Cylinder, Prism

__all__ = [
    "load_obstacles",
    "load_obstacles_for_flight",
    "obstacles_from_geojson",
    "flight_area_m",
    "planning_area_m",
    "ObstacleSet",
    "LEVEL_HEIGHT_M",
    "MAX_GEOJSON_BYTES",
    "MAX_FEATURES",
    "AREA_MARGIN_M",
    "WGS84_CRS_NAMES",
]

#: Storey height used when only ``building:levels`` is known (metres).
LEVEL_HEIGHT_M = 3.0
MAX_GEOJSON_BYTES = 200_000_000
MAX_FEATURES = 1_000_000
#: The planning area of a real flight: the box around home and user grown by this much,
#: or by the home–user distance when that is larger (metres).
AREA_MARGIN_M = 1000.0
#: A footprint wider than this (degrees, about 11 km) is no building: the numbers are metres.
MAX_FOOTPRINT_DEG = 0.1
#: ``crs`` names that mean WGS 84 longitude, latitude (degrees), as GeoJSON 2008 files write them.
WGS84_CRS_NAMES = frozenset(
    name.lower()
    for name in (
        "urn:ogc:def:crs:OGC:1.3:CRS84", "urn:ogc:def:crs:OGC::CRS84", "urn:ogc:def:crs:OGC:2:84", "OGC:CRS84", "CRS84",
        "http://www.opengis.net/def/crs/OGC/1.3/CRS84", "https://www.opengis.net/def/crs/OGC/1.3/CRS84",
        "EPSG:4326", "urn:ogc:def:crs:EPSG::4326", "urn:ogc:def:crs:EPSG:6.6:4326", "urn:ogc:def:crs:EPSG:4326",
        "http://www.opengis.net/def/crs/EPSG/0/4326", "https://www.opengis.net/def/crs/EPSG/0/4326",
        "EPSG:4979", "urn:ogc:def:crs:EPSG::4979", "WGS84", "WGS 84",
    )
)

_NUMBER = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(m|metres|meters|ft|feet|')?\s*$")
_FEET_M = 0.3048
_NUMERIC = (int, float)


def _number(value: Any, what: str) -> float:
    """A finite, non-negative number of metres from a JSON number or a string such as ``"12 m"``."""
    if isinstance(value, bool):
        raise FileFormatError(f"{what} must be a number of metres, got {value!r}")
    if isinstance(value, (int, float)):
        try:
            number = float(value)
        except OverflowError:
            raise FileFormatError(f"{what} must be a finite number, got {value!r}") from None
    elif isinstance(value, str) and _NUMBER.match(value):
        match = _NUMBER.match(value)
        number = float(match.group(1))
        if match.group(2) in ("ft", "feet", "'"):
            number *= _FEET_M
    else:
        raise FileFormatError(f"{what} must be a number of metres, got {value!r}")
    if not math.isfinite(number):
        raise FileFormatError(f"{what} must be a finite number, got {value!r}")
    if number < 0:
        raise FileFormatError(f"{what} must not be negative, got {value!r}")
    return number


def _height(props: dict, where: str) -> float:
    if props.get("height") is not None:
        return _number(props["height"], f"{where} 'height'")
    if props.get("building:levels") is not None:
        return LEVEL_HEIGHT_M * _number(props["building:levels"], f"{where} 'building:levels'")
    raise FileFormatError(f"{where} has no 'height' (metres) or 'building:levels' property: add one")


class _Gathered:
    """Pass 1: every obstacle's kind, height, name and raw ``[lon, lat]`` positions, in file order.

    ``lonlat``: (n_positions, 2) of all ring vertices (closing vertex dropped), then all
    cylinder centres; ``offsets``: (n_rings + 1,) into it for the rings.
    """

    def __init__(self) -> None:
        self.flat: list[float] = []
        self.ring_starts: list[int] = []
        self.ring_where: list[str] = []
        self.kinds: list[int] = []  # 0: prism (ring k), 1: cylinder (centre k)
        self.refs: list[int] = []
        self.heights: list[float] = []
        self.names: list[str] = []
        self.features: list[int] = []
        self.centres: list[float] = []
        self.radii: list[float] = []
        self.centre_where: list[str] = []


def _positions_into(out: list[float], value: Any, where: str, *, ring: bool) -> int:
    """Append ``[lon, lat]`` pairs of ``value`` to ``out``; return how many (a ring's closing vertex dropped)."""
    if not isinstance(value, list) or not value:
        raise FileFormatError(f"{where} must be a non-empty list of [lon, lat] positions")
    start = len(out)
    for position in value:
        if type(position) is not list or len(position) < 2:
            raise FileFormatError(f"{where} holds {position!r}, not a [lon, lat] position")
        lon, lat = position[0], position[1]
        if type(lon) not in _NUMERIC or type(lat) not in _NUMERIC:
            if any(isinstance(v, bool) or not isinstance(v, _NUMERIC) for v in (lon, lat)):
                raise FileFormatError(f"{where} holds a non-numeric coordinate {position!r}")
        out.append(lon)
        out.append(lat)
    count = (len(out) - start) // 2
    if ring and count >= 2 and out[start] == out[-2] and out[start + 1] == out[-1]:
        del out[-2:]
        count -= 1
    return count


def _gather(data: Any) -> _Gathered:
    if isinstance(data, dict) and data.get("type") == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise FileFormatError("the FeatureCollection has no 'features' list")
    elif isinstance(data, dict) and data.get("type") == "Feature":
        features = [data]
    else:
        raise FileFormatError("GeoJSON must be a FeatureCollection or a Feature (with a height property)")
    _check_crs(data.get("crs"))
    if not features:
        raise FileFormatError("the GeoJSON has no features: it describes no obstacle")
    if len(features) > MAX_FEATURES:
        raise FileFormatError(f"{len(features)} features is over the limit of {MAX_FEATURES}")
    g = _Gathered()
    for index, feature in enumerate(features):
        where = f"feature {index}"
        if not isinstance(feature, dict) or feature.get("type") != "Feature":
            raise FileFormatError(f"{where} is not a GeoJSON Feature object")
        props = feature.get("properties") or {}
        if not isinstance(props, dict):
            raise FileFormatError(f"{where} 'properties' must be an object")
        geometry = feature.get("geometry")
        if not isinstance(geometry, dict):
            raise FileFormatError(f"{where} has no geometry")
        kind = geometry.get("type")
        coords = geometry.get("coordinates")
        name = str(props.get("name", props.get("id", feature.get("id", ""))) or "")
        if kind == "Polygon":
            polygons = [(coords, f"{where} polygon")]
        elif kind == "MultiPolygon":
            if not isinstance(coords, list) or not coords:
                raise FileFormatError(f"{where} MultiPolygon must list polygons")
            polygons = [(p, f"{where} polygon {k}") for k, p in enumerate(coords)]
        elif kind == "Point":
            if "radius" not in props:
                raise FileFormatError(f"{where} is a Point without a 'radius' (metres): add one, or draw a polygon")
            radius = _number(props["radius"], f"{where} 'radius'")
            if radius <= 0:
                raise FileFormatError(f"{where} 'radius' must be positive")
            if not isinstance(coords, list):
                raise FileFormatError(f"{where} Point has no coordinates")
            height = _height(props, where)
            _positions_into(g.centres, [coords], f"{where} point", ring=False)
            g.kinds.append(1)
            g.refs.append(len(g.radii))
            g.radii.append(radius)
            g.centre_where.append(f"{where} point")
            g.heights.append(height)
            g.names.append(name)
            g.features.append(index)
            continue
        else:
            raise FileFormatError(f"{where} has geometry {kind!r}: use Polygon, MultiPolygon or Point (with radius)")
        height = _height(props, where)
        for rings, part_where in polygons:
            if not isinstance(rings, list) or not rings:
                raise FileFormatError(f"{part_where} must be a list of linear rings")
            ring_where = f"{part_where} outer ring"
            g.ring_starts.append(len(g.flat) // 2)
            count = _positions_into(g.flat, rings[0], ring_where, ring=True)
            if count < 3:
                raise FileFormatError(f"{ring_where} needs at least 3 distinct positions")
            g.ring_where.append(ring_where)
            g.kinds.append(0)
            g.refs.append(len(g.ring_where) - 1)
            g.heights.append(height)
            g.names.append(name)
            g.features.append(index)
    return g


def _check_crs(crs: Any) -> None:
    """Refuse a GeoJSON 2008 ``crs`` member that is not WGS 84 / CRS84 (RFC 7946 dropped it: WGS 84 only)."""
    if crs is None:
        return
    fix = "reproject the file to WGS 84 longitude/latitude (e.g. ogr2ogr -t_srs EPSG:4326 out.geojson in.geojson)"
    if not isinstance(crs, dict):
        raise FileFormatError(f"the 'crs' member {crs!r} is not a CRS object: remove it (GeoJSON is WGS 84) or {fix}")
    props = crs.get("properties") if isinstance(crs.get("properties"), dict) else {}
    if crs.get("type") == "name" and isinstance(props.get("name"), str):
        name = props["name"].strip()
        if name.lower() in WGS84_CRS_NAMES:
            return
        raise FileFormatError(f"the file's coordinates are in {name}, not WGS 84 degrees: {fix}")
    if crs.get("type") == "EPSG" and props.get("code") in (4326, "4326"):
        return
    raise FileFormatError(f"the file declares a CRS this reader cannot check ({json.dumps(crs)[:80]}): {fix}")


def _as_array(flat: list[float], n_pairs: int, locate) -> np.ndarray:
    """(n, 2) float array of the gathered numbers; a huge integer is named by ``locate(position index)``."""
    try:
        return np.array(flat, dtype=float).reshape(n_pairs, 2)
    except OverflowError:
        for k in range(n_pairs):
            for v in flat[2 * k : 2 * k + 2]:
                try:
                    float(v)
                except OverflowError:
                    raise FileFormatError(f"{locate(k)} holds a coordinate too large to be a number: {v!r:.30}") from None
        raise  # pragma: no cover


@dataclass(frozen=True)
class _Geometry:
    """All positions of one file, checked. Shapes in the docstrings of :func:`_parse`."""

    gathered: _Gathered
    ring_lonlat: np.ndarray  # (n_vertices, 2) lon, lat
    offsets: np.ndarray  # (n_rings + 1,)
    centre_lonlat: np.ndarray  # (n_cylinders, 2)


def _locate_ring(g: _Gathered, offsets: np.ndarray):
    def locate(position_index: int) -> str:
        ring = int(np.searchsorted(offsets, position_index, side="right") - 1)
        return g.ring_where[ring]

    return locate


def _check_degrees(lonlat: np.ndarray, where_of, what: str = "the file's") -> None:
    """Finite, in range and not looking like projected metres, for ``lonlat`` (n, 2)."""
    if not len(lonlat):
        return
    bad = ~np.isfinite(lonlat).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise FileFormatError(f"{where_of(k)} holds a NaN or infinite coordinate {lonlat[k].tolist()!r}")
    lon, lat = lonlat[:, 0], lonlat[:, 1]
    outside = (np.abs(lon) > 180) | (np.abs(lat) > 90)
    if outside.any():
        k = int(np.argmax(outside))
        if ((np.abs(lat) <= 180) & (np.abs(lon) <= 90)).all():
            raise FileFormatError(
                f"{where_of(k)} position {lonlat[k].tolist()!r} is out of range: GeoJSON is [lon, lat], and these "
                "positions look like [lat, lon]: swap each pair"
            )
        raise FileFormatError(
            f"{where_of(k)} position {lonlat[k].tolist()!r} is out of range for [lon, lat] degrees: {what} positions "
            "look like projected metres (UTM, Web Mercator, a national grid): reproject to WGS 84 "
            "(e.g. ogr2ogr -t_srs EPSG:4326 out.geojson in.geojson)"
        )


def _parse(data: Any) -> _Geometry:
    g = _gather(data)
    offsets = np.array(g.ring_starts + [len(g.flat) // 2], dtype=np.int64)
    locate = _locate_ring(g, offsets)
    rings = _as_array(g.flat, len(g.flat) // 2, locate)
    centres = _as_array(g.centres, len(g.centres) // 2, lambda k: g.centre_where[k])
    _check_degrees(rings, locate, "the file's")
    _check_degrees(centres, lambda k: g.centre_where[k], "the file's")
    if len(rings):
        ring_of = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
        order = np.lexsort((rings[:, 1], rings[:, 0], ring_of))
        same = (ring_of[order][1:] == ring_of[order][:-1]) & np.all(rings[order][1:] == rings[order][:-1], axis=1)
        if same.any():
            k = int(order[1:][np.argmax(same)])
            raise FileFormatError(f"{locate(k)} repeats a position: remove the duplicate vertex")
        # Longitudes relative to each ring's first vertex, so a footprint across 180 degrees is small.
        first = np.repeat(rings[offsets[:-1]], np.diff(offsets), axis=0)
        relative = np.column_stack([(rings[:, 0] - first[:, 0] + 180.0) % 360.0 - 180.0, rings[:, 1] - first[:, 1]])
        extent = np.maximum.reduceat(relative, offsets[:-1], axis=0) - np.minimum.reduceat(relative, offsets[:-1], axis=0)
        wide = extent.max(axis=1) > MAX_FOOTPRINT_DEG
        if wide.any():
            k = int(np.argmax(wide))
            raise FileFormatError(
                f"{g.ring_where[k]} spans {extent[k].max():.2f} degrees, no building is that large: the coordinates "
                "look like metres, not degrees: reproject to WGS 84 (e.g. ogr2ogr -t_srs EPSG:4326 out.geojson in.geojson)"
            )
    return _Geometry(g, rings, offsets, centres)


def _local_xy(lonlat: np.ndarray, origin: GeoPoint) -> np.ndarray:
    """(n, 2) lon, lat -> (n, 2) local east, north metres, in one pymap3d call."""
    if not len(lonlat):
        return np.zeros((0, 2))
    geo = np.column_stack([lonlat[:, 1], lonlat[:, 0], np.full(len(lonlat), origin.alt_m)])
    return geodetic_to_enu(geo, origin)[:, :2]


def _check_footprints(geom: _Geometry, xy: np.ndarray) -> None:
    """Every ring simple (no edge crossing or touching another) and of non-zero area, all at once."""
    import shapely

    if not len(xy):
        return
    offsets = geom.offsets
    ring_of = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    nxt = np.arange(len(xy)) + 1
    ends = offsets[1:] - 1
    nxt[ends] = offsets[:-1]
    cross = xy[:, 0] * xy[nxt, 1] - xy[nxt, 0] * xy[:, 1]
    area = 0.5 * np.add.reduceat(cross, offsets[:-1])
    closed = np.insert(xy, ends + 1, xy[offsets[:-1]], axis=0)
    closed_ring_of = np.insert(ring_of, ends + 1, ring_of[ends])
    simple = shapely.is_simple(shapely.linearrings(closed, indices=closed_ring_of))
    bad = ~simple
    if bad.any():
        k = int(np.argmax(bad))
        raise FileFormatError(f"{geom.gathered.ring_where[k]}: a prism footprint is self-intersecting: fix its vertex order")
    flat = np.abs(area) <= 1e-9
    if flat.any():
        k = int(np.argmax(flat))
        raise FileFormatError(f"{geom.gathered.ring_where[k]}: a prism footprint has zero area: check its vertices")


def _bounds(geom: _Geometry, ring_xy: np.ndarray, centre_xy: np.ndarray) -> np.ndarray:
    """Per obstacle (file order) footprint bounds ``(n_obstacles, 4)``: xmin, ymin, xmax, ymax."""
    g = geom.gathered
    out = np.zeros((len(g.kinds), 4))
    kinds = np.asarray(g.kinds, dtype=int)
    refs = np.asarray(g.refs, dtype=int)
    if len(ring_xy):
        lo = np.minimum.reduceat(ring_xy, geom.offsets[:-1], axis=0)
        hi = np.maximum.reduceat(ring_xy, geom.offsets[:-1], axis=0)
        prisms = kinds == 0
        out[prisms] = np.column_stack([lo[refs[prisms]], hi[refs[prisms]]])
    if len(centre_xy):
        cyl = kinds == 1
        r = np.asarray(g.radii)[refs[cyl]][:, None]
        c = centre_xy[refs[cyl]]
        out[cyl] = np.column_stack([c - r, c + r])
    return out


def _build(geom: _Geometry, ring_xy: np.ndarray, centre_xy: np.ndarray, keep: np.ndarray | None = None):
    """The obstacles (file order), only those with ``keep[i]`` when given."""
    g = geom.gathered
    offsets = geom.offsets.tolist()
    ring_list = ring_xy.tolist()
    out: list[Cylinder | Prism] = []
    for i, (kind, ref) in enumerate(zip(g.kinds, g.refs)):
        if keep is not None and not keep[i]:
            continue
        if kind == 0:
            vertices = tuple(map(tuple, ring_list[offsets[ref] : offsets[ref + 1]]))
            out.append(Prism.prechecked(vertices, g.heights[i], g.names[i]))
        else:
            x, y = centre_xy[ref]
            out.append(Cylinder((float(x), float(y)), float(g.radii[ref]), g.heights[i], g.names[i]))
    return tuple(out)


def obstacles_from_geojson(data: Any, origin: GeoPoint) -> tuple[Cylinder | Prism, ...]:
    """Every obstacle (local ENU metres around ``origin``) of a parsed GeoJSON object, in file order."""
    geom = _parse(data)
    ring_xy = _local_xy(geom.ring_lonlat, origin)
    _check_footprints(geom, ring_xy)
    return _build(geom, ring_xy, _local_xy(geom.centre_lonlat, origin))


def _read(path: str | Path) -> tuple[Path, Any]:
    source = Path(path)
    if not source.is_file():
        raise InputError(f"obstacle file {source} does not exist: check the path")
    size = source.stat().st_size
    if size == 0:
        raise FileFormatError(f"obstacle file {source} is empty")
    if size > MAX_GEOJSON_BYTES:
        raise FileFormatError(f"obstacle file {source} is {size} bytes, over the limit of {MAX_GEOJSON_BYTES}: clip it to the area")

    def reject(constant: str) -> float:
        raise FileFormatError(f"obstacle file {source} holds {constant}, which is not a number")

    try:
        return source, json.loads(source.read_bytes().decode("utf-8"), parse_constant=reject)
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"obstacle file {source} is not UTF-8 text") from exc
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"obstacle file {source} is not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    except RecursionError:
        raise FileFormatError(f"obstacle file {source} nests too deeply to be GeoJSON") from None


def load_obstacles(path: str | Path, origin: GeoPoint) -> tuple[Cylinder | Prism, ...]:
    """Every obstacle of a GeoJSON file (local metres around ``origin``); see the module docstring."""
    source, data = _read(path)
    try:
        return obstacles_from_geojson(data, origin)
    except FileFormatError as exc:
        raise FileFormatError(f"obstacle file {source.name}: {exc}") from None


# ----------------------------------------------------------------------------- relating to the flight
def flight_area_m(user_xy_m: tuple[float, float], start_xy_m: tuple[float, float] = (0.0, 0.0),
                  margin_m: float | None = None) -> tuple[tuple[float, float], tuple[float, float]]:
    """The planning area of a real flight: ``((xmin, xmax), (ymin, ymax))`` local metres.

    The box around start and user grown by ``margin_m`` (default: the larger of
    :data:`AREA_MARGIN_M` and the start–user distance), so a detour around any
    building block stays inside it.

    >>> flight_area_m((300.0, 400.0))
    ((-1000.0, 1300.0), (-1000.0, 1400.0))
    """
    (sx, sy), (ux, uy) = start_xy_m, user_xy_m
    if margin_m is None:
        margin_m = max(AREA_MARGIN_M, math.hypot(ux - sx, uy - sy))
    return ((min(sx, ux) - margin_m, max(sx, ux) + margin_m), (min(sy, uy) - margin_m, max(sy, uy) + margin_m))


def planning_area_m(home: GeoPoint, points: Sequence[GeoPoint], margin_m: float | None = None):
    """``(area_m, margin_m)`` of a flight from ``home`` (the local origin) to ``points`` (users, other homes).

    The box around home and the points grown by ``margin_m`` (default: the larger of
    :data:`AREA_MARGIN_M` and the farthest point's distance from home).
    """
    geo = np.array([[p.lat_deg, p.lon_deg, home.alt_m] for p in points], dtype=float).reshape(-1, 3)
    xy = np.vstack([np.zeros((1, 2)), geodetic_to_enu(geo, home)[:, :2]])
    if margin_m is None:
        margin_m = max(AREA_MARGIN_M, float(np.hypot(xy[:, 0], xy[:, 1]).max()))
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    area = flight_area_m((float(hi[0]), float(hi[1])), (float(lo[0]), float(lo[1])), margin_m=margin_m)
    return area, float(margin_m)


@dataclass(frozen=True)
class ObstacleSet:
    """The obstacles of a file related to one flight.

    ``obstacles``: those whose footprint reaches into ``area_m`` (file order);
    ``n_total``: every obstacle of the file (a MultiPolygon counts one per polygon);
    ``n_ignored = n_total - len(obstacles)``: those wholly outside the area.
    """

    obstacles: tuple[Cylinder | Prism, ...]
    n_total: int
    n_features: int
    area_m: tuple[tuple[float, float], tuple[float, float]]
    margin_m: float
    source: str = ""

    @property
    def n_ignored(self) -> int:
        return self.n_total - len(self.obstacles)

    def describe(self) -> str:
        """``"41 obstacles within the planning area, 3 outside it ignored"`` (counts in the right grammar)."""
        kept = len(self.obstacles)
        text = f"{kept} obstacle{'' if kept == 1 else 's'} within the planning area"
        return text + (f", {self.n_ignored} outside it ignored" if self.n_ignored else ", none outside it")


def _within(bounds: np.ndarray, area) -> np.ndarray:
    (x0, x1), (y0, y1) = area
    return (bounds[:, 2] >= x0) & (bounds[:, 0] <= x1) & (bounds[:, 3] >= y0) & (bounds[:, 1] <= y1)


def _segment_distance_m(points_xy: np.ndarray, a_xy: np.ndarray, b_xy: np.ndarray) -> np.ndarray:
    """Distance of each point ``(n, 2)`` to the segment a–b, metres ``(n,)``."""
    d = b_xy - a_xy
    t = np.clip(((points_xy - a_xy) @ d) / max(float(d @ d), 1e-300), 0.0, 1.0)
    return np.hypot(*(points_xy - (a_xy + t[:, None] * d)).T)


def _flight_distance_m(lonlat: np.ndarray, xy: np.ndarray, home: GeoPoint, user: GeoPoint, user_xy: np.ndarray) -> np.ndarray:
    """Distance of each position to the home–user line: local metres near it, great circle far away."""
    near = _segment_distance_m(xy, np.zeros(2), user_xy)
    far = np.minimum(
        great_circle_m(home.lat_deg, home.lon_deg, lonlat[:, 1], lonlat[:, 0]),
        great_circle_m(user.lat_deg, user.lon_deg, lonlat[:, 1], lonlat[:, 0]),
    )
    return np.where(np.hypot(*xy.T) < 100_000.0, near, far)


def _format_distance(distance_m: float) -> str:
    if distance_m >= 10_000:
        return f"{distance_m / 1000:,.0f} km"
    if distance_m >= 1000:
        return f"{distance_m / 1000:.1f} km"
    return f"{distance_m:.0f} m"


def load_obstacles_for_flight(
    path: str | Path, home: GeoPoint, user: GeoPoint, *, also: Sequence[GeoPoint] = (), margin_m: float | None = None
) -> ObstacleSet:
    """The obstacles of a GeoJSON file that can matter for a flight from ``home`` to ``user``.

    Local metres around ``home``. Keeps the obstacles whose footprint reaches into the
    planning area (:func:`planning_area_m` of home, ``user`` and ``also``); when the
    file has obstacles but none does, raises a one-line :class:`FileFormatError` with
    the distance to the nearest and the likely cause (swapped ``[lat, lon]``, found by
    trying the swap; the wrong file or place; metres instead of degrees).
    """
    source, data = _read(path)
    try:
        geom = _parse(data)
    except FileFormatError as exc:
        raise FileFormatError(f"obstacle file {source.name}: {exc}") from None
    user_xy = geodetic_to_enu(np.array([[user.lat_deg, user.lon_deg, home.alt_m]]), home)[0, :2]
    area, margin_m = planning_area_m(home, [user, *also], margin_m)
    ring_xy = _local_xy(geom.ring_lonlat, home)
    centre_xy = _local_xy(geom.centre_lonlat, home)
    bounds = _bounds(geom, ring_xy, centre_xy)
    keep = _within(bounds, area)
    n_total = len(geom.gathered.kinds)
    n_features = len(set(geom.gathered.features))
    if n_total and not keep.any():
        raise FileFormatError(f"obstacle file {source.name}: " + _why_nothing_near(geom, ring_xy, centre_xy, home, user,
                                                                                   user_xy, area, margin_m))
    try:
        _check_footprints(_subset(geom, keep), _subset_xy(geom, ring_xy, keep))
    except FileFormatError as exc:
        raise FileFormatError(f"obstacle file {source.name}: {exc}") from None
    obstacles = _build(geom, ring_xy, centre_xy, keep)
    return ObstacleSet(obstacles, n_total, n_features, area, margin_m, str(source))


def _ring_keep(geom: _Geometry, keep: np.ndarray) -> np.ndarray:
    g = geom.gathered
    ring_keep = np.zeros(len(geom.offsets) - 1, dtype=bool)
    kinds = np.asarray(g.kinds, dtype=int)
    refs = np.asarray(g.refs, dtype=int)
    ring_keep[refs[(kinds == 0) & keep]] = True
    return ring_keep


def _subset(geom: _Geometry, keep: np.ndarray) -> _Geometry:
    """The kept rings only (for the footprint checks), with their names."""
    ring_keep = _ring_keep(geom, keep)
    sizes = np.diff(geom.offsets)[ring_keep]
    sub = _Gathered()
    sub.ring_where = [w for w, k in zip(geom.gathered.ring_where, ring_keep) if k]
    return _Geometry(sub, np.zeros((0, 2)), np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64), np.zeros((0, 2)))


def _subset_xy(geom: _Geometry, ring_xy: np.ndarray, keep: np.ndarray) -> np.ndarray:
    ring_keep = _ring_keep(geom, keep)
    vertex_keep = np.repeat(ring_keep, np.diff(geom.offsets))
    return ring_xy[vertex_keep]


def _why_nothing_near(geom: _Geometry, ring_xy, centre_xy, home: GeoPoint, user: GeoPoint, user_xy, area, margin_m) -> str:
    lonlat = np.concatenate([geom.ring_lonlat, geom.centre_lonlat])
    xy = np.concatenate([ring_xy, centre_xy])
    distance = _flight_distance_m(lonlat, xy, home, user, user_xy)
    nearest = int(np.argmin(distance))
    n_total = len(geom.gathered.kinds)
    head = (
        f"none of its {n_total} obstacle{'' if n_total == 1 else 's'} lies within the planning area "
        f"({margin_m:.0f} m around home and the user); the nearest is {_format_distance(float(distance[nearest]))} "
        f"from the flight, at {lonlat[nearest, 1]:.5f},{lonlat[nearest, 0]:.5f}"
    )
    swapped = lonlat[:, ::-1]
    if np.all(np.abs(swapped[:, 1]) <= 90):
        swap_geom = _Geometry(geom.gathered, swapped[: len(geom.ring_lonlat)], geom.offsets, swapped[len(geom.ring_lonlat):])
        swap_ring = _local_xy(swap_geom.ring_lonlat, home)
        swap_centre = _local_xy(swap_geom.centre_lonlat, home)
        hits = int(_within(_bounds(swap_geom, swap_ring, swap_centre), area).sum())
        if hits:
            return (
                f"{head}. Its positions are [lat, lon]: read as [lon, lat] (GeoJSON's order, RFC 7946), {hits} of them "
                "lie within the planning area: swap each pair"
            )
    return (
        f"{head}. Wrong file or wrong city? (or projected metres instead of degrees): give the obstacles around the "
        "flight, or check --home and --user"
    )
