"""Obstacles from GeoJSON, in the local ENU frame of a given origin.

Accepted (RFC 7946, positions ``[lon, lat]``; a third coordinate is ignored):

- ``Polygon`` and ``MultiPolygon`` features: buildings, extruded from the ground to the
  ``height`` property in metres. Without ``height``, OSM's ``building:levels`` times
  :data:`LEVEL_HEIGHT_M` (3 m a storey) is used. Holes (courtyards) are filled: the
  outer ring is the obstacle, which is the safe side.
- ``Point`` features with ``radius`` and ``height`` (metres): vertical cylinders
  (masts, trees, cranes).

A FeatureCollection or a single Feature is read; a bare geometry has no properties
to carry its height, so it is refused.
Heights may be numbers or numeric strings (``"12"``, ``"12 m"``, as OSM writes them).
Everything else is a clear :class:`~pso_mission.errors.FileFormatError` naming the
feature: empty or oversized files, malformed JSON, unknown geometry types,
non-numeric or negative heights, NaN or repeated coordinates, self-intersecting rings.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FileFormatError, InputError
from .geodesy import geodetic_to_enu
from .mission import GeoPoint
from .world import Cylinder, Prism

__all__ = ["load_obstacles", "obstacles_from_geojson", "LEVEL_HEIGHT_M", "MAX_GEOJSON_BYTES", "MAX_FEATURES"]

#: Storey height used when only ``building:levels`` is known (metres).
LEVEL_HEIGHT_M = 3.0
MAX_GEOJSON_BYTES = 50_000_000
MAX_FEATURES = 100_000

_NUMBER = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(m|metres|meters)?\s*$")


def _number(value: Any, what: str) -> float:
    """A finite number from a JSON number or a numeric string such as ``"12 m"``."""
    if isinstance(value, bool):
        raise FileFormatError(f"{what} must be a number of metres, got {value!r}")
    if isinstance(value, (int, float)):
        number = float(value)
    elif isinstance(value, str) and _NUMBER.match(value):
        number = float(_NUMBER.match(value).group(1))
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


def _positions(value: Any, where: str) -> np.ndarray:
    """``[[lon, lat(, alt)], ...]`` to an ``(n, 2)`` array of (lat, lon), validated."""
    if not isinstance(value, list) or not value:
        raise FileFormatError(f"{where} must be a non-empty list of [lon, lat] positions")
    out = []
    for position in value:
        if not isinstance(position, list) or len(position) < 2:
            raise FileFormatError(f"{where} holds {position!r}, not a [lon, lat] position")
        lon, lat = position[0], position[1]
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in (lon, lat)):
            raise FileFormatError(f"{where} holds a non-numeric coordinate {position!r}")
        if not (math.isfinite(lon) and math.isfinite(lat)):
            raise FileFormatError(f"{where} holds a NaN or infinite coordinate {position!r}")
        if not (-180 <= lon <= 180 and -90 <= lat <= 90):
            raise FileFormatError(f"{where} position {position!r} is out of range: GeoJSON is [lon, lat]")
        out.append((float(lat), float(lon)))
    return np.array(out)


def _to_local(latlon: np.ndarray, origin: GeoPoint) -> np.ndarray:
    geo = np.column_stack([latlon, np.full(len(latlon), origin.alt_m)])
    return geodetic_to_enu(geo, origin)[:, :2]


def _ring(value: Any, where: str, origin: GeoPoint) -> tuple[tuple[float, float], ...]:
    latlon = _positions(value, where)
    if len(latlon) >= 2 and np.array_equal(latlon[0], latlon[-1]):
        latlon = latlon[:-1]
    if len(latlon) < 3:
        raise FileFormatError(f"{where} needs at least 3 distinct positions")
    if len(np.unique(latlon, axis=0)) != len(latlon):
        raise FileFormatError(f"{where} repeats a position: remove the duplicate vertex")
    return tuple((float(x), float(y)) for x, y in _to_local(latlon, origin))


def _prism(rings: Any, height: float, name: str, where: str, origin: GeoPoint) -> Prism:
    if not isinstance(rings, list) or not rings:
        raise FileFormatError(f"{where} must be a list of linear rings")
    vertices = _ring(rings[0], f"{where} outer ring", origin)
    try:
        return Prism(vertices, height, name)
    except InputError as exc:
        raise FileFormatError(f"{where}: {exc}") from None


def _feature(index: int, feature: Any, origin: GeoPoint) -> list[Cylinder | Prism]:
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
        return [_prism(coords, _height(props, where), name, f"{where} polygon", origin)]
    if kind == "MultiPolygon":
        if not isinstance(coords, list) or not coords:
            raise FileFormatError(f"{where} MultiPolygon must list polygons")
        height = _height(props, where)
        return [_prism(p, height, name, f"{where} polygon {k}", origin) for k, p in enumerate(coords)]
    if kind == "Point":
        if "radius" not in props:
            raise FileFormatError(f"{where} is a Point without a 'radius' (metres): add one, or draw a polygon")
        radius = _number(props["radius"], f"{where} 'radius'")
        if radius <= 0:
            raise FileFormatError(f"{where} 'radius' must be positive")
        if not isinstance(coords, list):
            raise FileFormatError(f"{where} Point has no coordinates")
        (x, y), = _to_local(_positions([coords], f"{where} point"), origin)
        return [Cylinder((float(x), float(y)), radius, _height(props, where), name)]
    raise FileFormatError(f"{where} has geometry {kind!r}: use Polygon, MultiPolygon or Point (with radius)")


def obstacles_from_geojson(data: Any, origin: GeoPoint) -> tuple[Cylinder | Prism, ...]:
    """Obstacles (local ENU metres around ``origin``) of a parsed GeoJSON object."""
    if isinstance(data, dict) and data.get("type") == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise FileFormatError("the FeatureCollection has no 'features' list")
    elif isinstance(data, dict) and data.get("type") == "Feature":
        features = [data]
    else:
        raise FileFormatError("GeoJSON must be a FeatureCollection or a Feature (with a height property)")
    if not features:
        raise FileFormatError("the GeoJSON has no features: it describes no obstacle")
    if len(features) > MAX_FEATURES:
        raise FileFormatError(f"{len(features)} features is over the limit of {MAX_FEATURES}")
    out: list[Cylinder | Prism] = []
    for index, feature in enumerate(features):
        out.extend(_feature(index, feature, origin))
    return tuple(out)


def load_obstacles(path: str | Path, origin: GeoPoint) -> tuple[Cylinder | Prism, ...]:
    """Read a GeoJSON file of obstacles; see the module docstring."""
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
        data = json.loads(source.read_bytes().decode("utf-8"), parse_constant=reject)
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"obstacle file {source} is not UTF-8 text") from exc
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"obstacle file {source} is not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    try:
        return obstacles_from_geojson(data, origin)
    except FileFormatError as exc:
        raise FileFormatError(f"obstacle file {source.name}: {exc}") from None
