"""Ground users: who to serve, with an optional requirement, weight and hold each.

A users file is CSV (a header row, then one user per row) or GeoJSON (Point features).
Columns / properties:

================  ========  ==============================================================
name              needed    meaning
================  ========  ==============================================================
lat, lon          yes       position, decimal degrees (CSV: ``lat``/``lat_deg``,
                            ``lon``/``lon_deg``; GeoJSON: the Point's coordinates)
name              no        label in reports and figures (default ``u1``, ``u2``, ...)
min_plos          no        this user's requirement (at most one of the three); default:
min_rate_fraction           the plan's requirement
min_rate_mbps
weight            no        share of the service, > 0 (default 1): the hold at this user
                            is ``weight x --hold-s`` unless ``hold_s`` is given
hold_s            no        this user's hold in seconds, > 0 (overrides the weight)
================  ========  ==============================================================

Users stand on the ground level of the home (local z = 0), like ``--user``. A user in
local metres is the contract's :class:`~pso_mission.planning.contract.GroundUser`.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ..planning.contract import GroundUser
from ..model.endpoint import Requirement, RequirementKind
from ..errors import FileFormatError, InputError
from ..model.geodesy import GeoPoint, check_lat_lon, geodetic_to_enu, parse_lat_lon

__all__ = ["GroundUser", "UserRecord", "read_users", "users_from_records", "parse_user_args", "hold_times_s"]


@dataclass(frozen=True)
class UserRecord:
    """A user as given: WGS84 position plus the optional per-user fields."""

    lat_deg: float
    lon_deg: float
    name: str = ""
    requirement: Requirement | None = None
    weight: float = 1.0
    hold_s: float | None = None


def hold_times_s(users: Iterable[GroundUser], hold_s: float | None) -> np.ndarray:
    """Hold per user, ``(K,)`` seconds: the user's ``hold_s``, else ``weight x hold_s`` (0 without a hold).

    >>> u = [GroundUser((0, 0, 0), "a"), GroundUser((1, 0, 0), "b", weight=2.0), GroundUser((2, 0, 0), "c", hold_s=5.0)]
    >>> hold_times_s(u, 10.0).tolist(), hold_times_s(u, None).tolist()
    ([10.0, 20.0, 5.0], [0.0, 0.0, 5.0])
    """
    return np.array(
        [u.hold_s if u.hold_s is not None else (u.weight * hold_s if hold_s else 0.0) for u in users], dtype=float
    )


_REQUIREMENT_KEYS = tuple(k.value for k in RequirementKind)
_KNOWN = {"lat", "lat_deg", "lon", "lon_deg", "name", "weight", "hold_s", *_REQUIREMENT_KEYS}


def _number(value: Any, what: str, where: str) -> float:
    if isinstance(value, bool):
        raise FileFormatError(f"{where}: {what} {value!r} is not a number")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise FileFormatError(f"{where}: {what} {value!r} is not a number") from None
    if not math.isfinite(number):
        raise FileFormatError(f"{where}: {what} {value!r} is not a finite number")
    return number


def _record(fields: Mapping[str, Any], lat: Any, lon: Any, where: str, index: int) -> UserRecord:
    unknown = sorted(k for k in fields if k not in _KNOWN and k not in ("", None))
    if unknown:
        raise FileFormatError(f"{where}: unknown column(s) {unknown}: valid are {sorted(_KNOWN)}")
    lat_deg, lon_deg = _number(lat, "lat", where), _number(lon, "lon", where)
    try:
        check_lat_lon(lat_deg, lon_deg, where)
    except InputError as exc:
        raise FileFormatError(str(exc)) from None
    given = {k: fields[k] for k in _REQUIREMENT_KEYS if fields.get(k) not in (None, "")}
    if len(given) > 1:
        raise FileFormatError(f"{where}: give at most one of {', '.join(_REQUIREMENT_KEYS)}, not {sorted(given)}")
    requirement = None
    if given:
        (kind, value), = given.items()
        try:
            requirement = Requirement(kind, _number(value, kind, where))
        except InputError as exc:
            raise FileFormatError(f"{where}: {exc}") from None
    weight = 1.0 if fields.get("weight") in (None, "") else _number(fields["weight"], "weight", where)
    if weight <= 0:
        raise FileFormatError(f"{where}: weight {weight:g} must be positive")
    hold = None if fields.get("hold_s") in (None, "") else _number(fields["hold_s"], "hold_s", where)
    if hold is not None and hold <= 0:
        raise FileFormatError(f"{where}: hold_s {hold:g} must be a positive number of seconds")
    name = str(fields.get("name") or f"u{index + 1}").strip()
    return UserRecord(lat_deg, lon_deg, name, requirement, weight, hold)


def _from_csv(text: str, path: str) -> list[UserRecord]:
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is None:
        raise FileFormatError(f"{path}: empty users file: give a header row lat,lon[,name,min_plos,weight,hold_s]")
    header = [h.strip() for h in reader.fieldnames]
    lat_key = next((k for k in ("lat", "lat_deg") if k in header), None)
    lon_key = next((k for k in ("lon", "lon_deg") if k in header), None)
    if lat_key is None or lon_key is None:
        raise FileFormatError(f"{path}: the header {header} needs lat and lon columns")
    records = []
    for index, row in enumerate(reader):
        fields = {(k or "").strip(): (v.strip() if isinstance(v, str) else v) for k, v in row.items()}
        if None in row or any(isinstance(v, list) for v in row.values()):
            raise FileFormatError(f"{path} row {index + 2}: more values than columns")
        records.append(_record(fields, fields[lat_key], fields[lon_key], f"{path} row {index + 2}", index))
    return records


def _from_geojson(data: Any, path: str) -> list[UserRecord]:
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection" or not isinstance(data.get("features"), list):
        raise FileFormatError(f"{path}: a users GeoJSON must be a FeatureCollection of Point features")
    records = []
    for index, feature in enumerate(data["features"]):
        where = f"{path} feature {index}"
        geometry = feature.get("geometry") if isinstance(feature, dict) else None
        if not isinstance(geometry, dict) or geometry.get("type") != "Point":
            raise FileFormatError(f"{where}: users are Point features")
        coords = geometry.get("coordinates")
        if not isinstance(coords, list) or len(coords) < 2:
            raise FileFormatError(f"{where}: a Point needs [lon, lat] coordinates")
        props = feature.get("properties") or {}
        if not isinstance(props, dict):
            raise FileFormatError(f"{where}: properties must be an object")
        records.append(_record(props, coords[1], coords[0], where, index))
    return records


def read_users(path: str | Path) -> list[UserRecord]:
    """Users from a CSV or GeoJSON file (see the module docstring); at least one."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read users file {path}: {exc}") from exc
    if p.suffix.lower() in (".geojson", ".json"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FileFormatError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None
        records = _from_geojson(data, str(path))
    elif p.suffix.lower() == ".csv":
        records = _from_csv(text, str(path))
    else:
        raise InputError(f"users file {path} must end in .csv or .geojson")
    if not records:
        raise FileFormatError(f"{path}: no users in the file")
    return records


def parse_user_args(texts: Iterable[str]) -> list[UserRecord]:
    """``--user LAT,LON`` values (repeatable) to records named u1, u2, ..."""
    records = []
    for index, text in enumerate(texts):
        point = parse_lat_lon(text, "--user")
        records.append(UserRecord(point.lat_deg, point.lon_deg, f"u{index + 1}"))
    return records


def users_from_records(records: Iterable[UserRecord], origin: GeoPoint) -> tuple[GroundUser, ...]:
    """Records to local users on the origin's ground level (z = 0); names must be unique."""
    records = list(records)
    if not records:
        raise InputError("no users: give --user LAT,LON (repeatable) or --users FILE")
    geo = np.array([[r.lat_deg, r.lon_deg, origin.alt_m] for r in records])
    enu = geodetic_to_enu(geo, origin)
    names = [r.name for r in records]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise InputError(f"user names {duplicates} appear more than once: give each user its own name")
    return tuple(
        GroundUser((float(e[0]), float(e[1]), 0.0), r.name, r.requirement, r.weight, r.hold_s) for r, e in zip(records, enu)
    )
