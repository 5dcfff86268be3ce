"""Mission files: QGroundControl ``.plan`` and Mission Planner ``.waypoints``.

The format follows the extension. Both writers are exact: reading a written file
gives back the same :class:`~pso_mission.mavlink.mission.Mission` (items, home, fence, rally,
autopilot, speeds, metadata).

``.plan`` (QGroundControl's JSON, as its loader checks it): plan ``version`` 1,
``fileType`` "Plan", ``groundStation`` a string; ``mission`` version 2 with
``plannedHomePosition``, ``firmwareType``, ``vehicleType``, ``cruiseSpeed``,
``hoverSpeed`` and ``SimpleItem`` items (7 params each, NaN as null); ``geoFence``
version 2 (polygons and circles version 1); ``rallyPoints`` version 2. The three
sections are always present. pso-mission's own facts go under the top-level key
``"pso_mission"``, which QGroundControl's loader does not look at (it validates only
the keys it needs).

``.waypoints`` (``QGC WPL 110``): tab-separated, LF line endings, 12 fields per line,
line 0 is home (frame 0, AMSL altitude), positions with 8 decimals (pymavlink's own
writer keeps only 6). The file has no room for metadata, fence or rally points: they
go to the sidecar ``FILE.waypoints.json``, read back when present.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

from ..atomic import atomic_write_text, is_stdout
from ..errors import FileFormatError, InputError
from ..jsonfile import dumps_readable
from .mission import Autopilot, FenceZone, MavCmd, MavFrame, Mission, MissionItem, MissionType, VehicleType, deg_to_e7, e7_to_deg
from ..model.geodesy import GeoPoint

__all__ = [
    "read_mission",
    "write_mission",
    "plan_to_dict",
    "mission_from_plan_dict",
    "waypoints_to_text",
    "mission_from_waypoints_text",
    "sidecar_path",
    "items_equal",
    "missions_equal",
    "MAX_FILE_BYTES",
    "FIRMWARE_TYPE",
    "VEHICLE_TYPE",
]

#: Refuse to read larger files (a mission of 100 000 items is ~20 MB of JSON).
MAX_FILE_BYTES = 50_000_000

#: MAV_AUTOPILOT numbers QGroundControl stores as ``firmwareType``.
FIRMWARE_TYPE = {Autopilot.GENERIC: 0, Autopilot.ARDUPILOT: 3, Autopilot.PX4: 12}
#: MAV_TYPE numbers QGroundControl stores as ``vehicleType``.
VEHICLE_TYPE = {VehicleType.FIXED_WING: 1, VehicleType.MULTIROTOR: 2}

PLAN_VERSION = 1
MISSION_VERSION = 2
GEOFENCE_VERSION = 2
RALLY_VERSION = 2
ZONE_VERSION = 1
WPL_HEADER = "QGC WPL 110"
SIDECAR_FORMAT = "pso-mission-waypoints-sidecar"
GROUND_STATION = "pso-mission"

# Frames whose x/y are latitude/longitude (MAVLink's "global" frames).
_GLOBAL_FRAMES = {
    MavFrame.GLOBAL,
    MavFrame.GLOBAL_RELATIVE_ALT,
    MavFrame.GLOBAL_INT,
    MavFrame.GLOBAL_RELATIVE_ALT_INT,
    MavFrame.GLOBAL_TERRAIN_ALT,
    MavFrame.GLOBAL_TERRAIN_ALT_INT,
}


# -- comparison ----------------------------------------------------------------
def _same_float(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def items_equal(a: MissionItem, b: MissionItem) -> bool:
    """Field-by-field equality that treats NaN params as equal (``==`` does not)."""
    return all(
        _same_float(float(getattr(a, f)), float(getattr(b, f)))
        if isinstance(getattr(a, f), float)
        else getattr(a, f) == getattr(b, f)
        for f in MissionItem.__dataclass_fields__
    )


def missions_equal(a: Mission, b: Mission) -> bool:
    """Whether two missions carry the same items (NaN-aware) and the same everything else."""
    if len(a.items) != len(b.items) or not all(items_equal(x, y) for x, y in zip(a.items, b.items)):
        return False
    rest = ("home", "fence", "rally", "autopilot", "vehicle_type", "cruise_speed_m_s", "hover_speed_m_s")
    return all(getattr(a, k) == getattr(b, k) for k in rest) and dict(a.metadata) == dict(b.metadata)


# -- small validators ------------------------------------------------------------
def _num(value: Any, what: str, *, allow_null: bool = False) -> float:
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FileFormatError(f"{what} must be a number, got {value!r}")
    return float(value)


def _finite(value: Any, what: str) -> float:
    number = _num(value, what)
    if not math.isfinite(number):
        raise FileFormatError(f"{what} must be a finite number, got {value!r}")
    return number


def _int(value: Any, what: str) -> int:
    number = _num(value, what)
    if not number.is_integer():
        raise FileFormatError(f"{what} must be an integer, got {value!r}")
    return int(number)


def _enum(cls, value: int, what: str):
    try:
        return cls(value)
    except ValueError:
        valid = ", ".join(f"{m.value} ({m.name})" for m in cls)
        raise FileFormatError(f"unsupported {what} {value}: pso-mission reads {valid}") from None


def _obj(data: Any, key: str, where: str) -> dict:
    if key not in data:
        raise FileFormatError(f"{where} has no {key!r} section: it is required")
    value = data[key]
    if not isinstance(value, dict):
        raise FileFormatError(f"{where} {key!r} must be a JSON object")
    return value


def _version(section: dict, expected: int, where: str) -> None:
    if section.get("version") != expected:
        raise FileFormatError(f"{where} version {section.get('version')!r} is unsupported: expected {expected}")


def _json_number(value: float) -> float | None:
    """NaN becomes null, as QGroundControl writes it."""
    return None if math.isnan(value) else value


def _latlon(value: Any, what: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) < 2:
        raise FileFormatError(f"{what} must be [lat, lon], got {value!r}")
    lat, lon = _finite(value[0], f"{what} latitude"), _finite(value[1], f"{what} longitude")
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise FileFormatError(f"{what} {lat},{lon} is out of range")
    return lat, lon


# -- .plan -----------------------------------------------------------------------
def _item_to_plan(item: MissionItem, jump_id: int) -> dict:
    if item.frame in _GLOBAL_FRAMES:
        lat, lon = e7_to_deg(item.x), e7_to_deg(item.y)
    else:
        lat, lon = float(item.x), float(item.y)
    params = [item.param1, item.param2, item.param3, item.param4, lat, lon, item.z]
    return {
        "type": "SimpleItem",
        "autoContinue": bool(item.autocontinue),
        "command": int(item.command),
        "doJumpId": jump_id,
        "frame": int(item.frame),
        "params": [_json_number(float(p)) for p in params],
    }


def _zone_to_plan(zone: FenceZone) -> dict:
    if zone.is_circle:
        return {
            "version": ZONE_VERSION,
            "inclusion": zone.inclusion,
            "circle": {"center": list(zone.center_deg), "radius": zone.radius_m},
        }
    return {"version": ZONE_VERSION, "inclusion": zone.inclusion, "polygon": [list(v) for v in zone.vertices_deg]}


def _extras(mission: Mission) -> dict:
    return {
        "version": 1,
        "autopilot": mission.autopilot.value,
        "metadata": dict(mission.metadata),
    }


def plan_to_dict(mission: Mission) -> dict:
    """The QGroundControl ``.plan`` JSON object of a mission."""
    speed = mission.cruise_speed_m_s
    hover = mission.hover_speed_m_s
    mission_json: dict[str, Any] = {
        "version": MISSION_VERSION,
        "firmwareType": FIRMWARE_TYPE[mission.autopilot],
        "vehicleType": VEHICLE_TYPE[mission.vehicle_type],
        "cruiseSpeed": speed if speed is not None else 15,
        "hoverSpeed": hover if hover is not None else 5,
        "plannedHomePosition": [mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m],
        "items": [_item_to_plan(item, index + 1) for index, item in enumerate(mission.items)],
    }
    extras = _extras(mission)
    extras["cruise_speed_m_s"] = speed
    extras["hover_speed_m_s"] = hover
    return {
        "fileType": "Plan",
        "version": PLAN_VERSION,
        "groundStation": GROUND_STATION,
        "mission": mission_json,
        "geoFence": {
            "version": GEOFENCE_VERSION,
            "polygons": [_zone_to_plan(z) for z in mission.fence if not z.is_circle],
            "circles": [_zone_to_plan(z) for z in mission.fence if z.is_circle],
        },
        "rallyPoints": {"version": RALLY_VERSION, "points": [[p.lat_deg, p.lon_deg, p.alt_m] for p in mission.rally]},
        "pso_mission": extras,
    }


def _item_xy(frame: MavFrame, lat: float, lon: float, where: str) -> tuple[int, int]:
    """An item's ``x``, ``y`` as both files give them: degrees in a global frame (checked, to
    1e-7 degrees), else the raw local values (NaN: 0)."""
    if frame in _GLOBAL_FRAMES:
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            raise FileFormatError(f"{where} position {lat},{lon} is not a valid latitude, longitude")
        return deg_to_e7(lat), deg_to_e7(lon)
    return tuple(int(v) if math.isfinite(v) else 0 for v in (lat, lon))


def _item_from_plan(index: int, data: Any) -> MissionItem:
    where = f"mission item {index + 1}"
    if not isinstance(data, dict):
        raise FileFormatError(f"{where} must be a JSON object")
    kind = data.get("type")
    if kind != "SimpleItem":
        raise FileFormatError(f"{where} has type {kind!r}: only SimpleItem is supported (re-save complex items as waypoints)")
    for key in ("frame", "command", "params", "autoContinue"):
        if key not in data:
            raise FileFormatError(f"{where} has no {key!r}")
    params = data["params"]
    if not isinstance(params, list) or len(params) != 7:
        raise FileFormatError(f"{where} 'params' must be a list of exactly 7 numbers (null for NaN)")
    values = [_num(p, f"{where} param {k + 1}", allow_null=True) for k, p in enumerate(params)]
    frame = _enum(MavFrame, _int(data["frame"], f"{where} frame"), f"{where} frame")
    command = _enum(MavCmd, _int(data["command"], f"{where} command"), f"{where} command")
    if not isinstance(data["autoContinue"], bool):
        raise FileFormatError(f"{where} 'autoContinue' must be true or false")
    x, y = _item_xy(frame, values[4], values[5], where)
    return MissionItem(
        seq=index,
        frame=frame,
        command=command,
        autocontinue=int(data["autoContinue"]),
        param1=values[0],
        param2=values[1],
        param3=values[2],
        param4=values[3],
        x=x,
        y=y,
        z=values[6],
    )


def _zone_from_plan(data: Any, circle: bool, index: int) -> FenceZone:
    where = f"geoFence {'circle' if circle else 'polygon'} {index + 1}"
    if not isinstance(data, dict):
        raise FileFormatError(f"{where} must be a JSON object")
    _version(data, ZONE_VERSION, where)
    inclusion = data.get("inclusion")
    if not isinstance(inclusion, bool):
        raise FileFormatError(f"{where} 'inclusion' must be true or false")
    if circle:
        spec = data.get("circle")
        if not isinstance(spec, dict):
            raise FileFormatError(f"{where} has no 'circle' {{center, radius}}")
        radius = _finite(spec.get("radius"), f"{where} radius")
        if radius <= 0:
            raise FileFormatError(f"{where} radius must be positive")
        return FenceZone(inclusion, center_deg=_latlon(spec.get("center"), f"{where} centre"), radius_m=radius)
    vertices = data.get("polygon")
    if not isinstance(vertices, list) or len(vertices) < 3:
        raise FileFormatError(f"{where} 'polygon' must list at least 3 [lat, lon] vertices")
    return FenceZone(inclusion, vertices_deg=tuple(_latlon(v, f"{where} vertex") for v in vertices))


def _home(value: Any, where: str) -> GeoPoint:
    if not isinstance(value, list) or len(value) != 3:
        raise FileFormatError(f"{where} must be [lat, lon, alt]")
    lat, lon = _latlon(value[:2], where)
    return GeoPoint(lat, lon, _finite(value[2], f"{where} altitude"))


def _autopilot_from(firmware: int, extras: Mapping[str, Any]) -> Autopilot:
    name = extras.get("autopilot")
    if isinstance(name, str):
        try:
            return Autopilot(name)
        except ValueError:
            pass
    for autopilot, number in FIRMWARE_TYPE.items():
        if number == firmware:
            return autopilot
    return Autopilot.GENERIC


def mission_from_plan_dict(data: Any) -> Mission:
    """Validate a parsed ``.plan`` JSON object and build the Mission; FileFormatError otherwise."""
    if not isinstance(data, dict):
        raise FileFormatError("a .plan file must hold a JSON object")
    if data.get("fileType") != "Plan":
        raise FileFormatError(f"'fileType' is {data.get('fileType')!r}, not 'Plan': this is not a QGroundControl plan")
    _version(data, PLAN_VERSION, "plan")
    if not isinstance(data.get("groundStation"), str):
        raise FileFormatError("'groundStation' must be a string")
    mission_json = _obj(data, "mission", "the plan")
    fence_json = _obj(data, "geoFence", "the plan")
    rally_json = _obj(data, "rallyPoints", "the plan")
    _version(mission_json, MISSION_VERSION, "mission")
    _version(fence_json, GEOFENCE_VERSION, "geoFence")
    _version(rally_json, RALLY_VERSION, "rallyPoints")
    for key in ("plannedHomePosition", "items", "firmwareType"):
        if key not in mission_json:
            raise FileFormatError(f"mission has no {key!r}: it is required")
    home = _home(mission_json["plannedHomePosition"], "plannedHomePosition")
    firmware = _int(mission_json["firmwareType"], "firmwareType")
    vehicle_number = _int(mission_json.get("vehicleType", 2), "vehicleType")
    vehicle = next((v for v, n in VEHICLE_TYPE.items() if n == vehicle_number), VehicleType.MULTIROTOR)
    items_json = mission_json["items"]
    if not isinstance(items_json, list):
        raise FileFormatError("mission 'items' must be a list")
    items = tuple(_item_from_plan(i, item) for i, item in enumerate(items_json))
    polygons = fence_json.get("polygons", [])
    circles = fence_json.get("circles", [])
    if not isinstance(polygons, list) or not isinstance(circles, list):
        raise FileFormatError("geoFence 'polygons' and 'circles' must be lists")
    fence = tuple(_zone_from_plan(z, False, i) for i, z in enumerate(polygons)) + tuple(
        _zone_from_plan(z, True, i) for i, z in enumerate(circles)
    )
    points = rally_json.get("points", [])
    if not isinstance(points, list):
        raise FileFormatError("rallyPoints 'points' must be a list")
    rally = tuple(_home(p, f"rally point {i + 1}") for i, p in enumerate(points))
    extras = data.get("pso_mission", {})
    if not isinstance(extras, dict):
        raise FileFormatError("'pso_mission' must be a JSON object")
    metadata = extras.get("metadata", {})
    if not isinstance(metadata, dict):
        raise FileFormatError("'pso_mission' 'metadata' must be a JSON object")
    cruise = extras.get("cruise_speed_m_s", mission_json.get("cruiseSpeed"))
    hover = extras.get("hover_speed_m_s", mission_json.get("hoverSpeed"))
    return Mission(
        items=items,
        home=home,
        fence=fence,
        rally=rally,
        autopilot=_autopilot_from(firmware, extras),
        vehicle_type=vehicle,
        cruise_speed_m_s=None if cruise is None else _finite(cruise, "cruiseSpeed"),
        hover_speed_m_s=None if hover is None else _finite(hover, "hoverSpeed"),
        metadata=metadata,
    )


# -- .waypoints ------------------------------------------------------------------
def _fmt(value: float) -> str:
    """Shortest exact form of a param (repr round-trips every float, NaN as 'nan')."""
    value = float(value)
    if math.isnan(value):
        return "nan"
    return repr(value)


def _deg(value: float) -> str:
    """At least 8 decimals (Mission Planner's precision), more when needed to be exact."""
    text = f"{value:.8f}"
    return text if float(text) == value else f"{value:.15f}".rstrip("0") if float(f"{value:.15f}") == value else repr(value)


def _wpl_line(seq: int, current: int, frame: int, command: int, params, lat: str, lon: str, z: float, auto: int) -> str:
    fields = [str(seq), str(current), str(frame), str(command), *(_fmt(p) for p in params), lat, lon, _fmt(z), str(auto)]
    return "\t".join(fields)


def waypoints_to_text(mission: Mission) -> str:
    """The ``QGC WPL 110`` text: line 0 home, then the items (seq shifted by one)."""
    home = mission.home
    lines = [
        WPL_HEADER,
        _wpl_line(0, 1, int(MavFrame.GLOBAL), int(MavCmd.NAV_WAYPOINT), (0, 0, 0, 0),
                  _deg(home.lat_deg), _deg(home.lon_deg), home.alt_m, 1),
    ]
    for index, item in enumerate(mission.items):
        if item.frame in _GLOBAL_FRAMES:
            lat, lon = f"{e7_to_deg(item.x):.8f}", f"{e7_to_deg(item.y):.8f}"
        else:
            lat, lon = f"{float(item.x):.8f}", f"{float(item.y):.8f}"
        lines.append(
            _wpl_line(index + 1, item.current, int(item.frame), int(item.command),
                      (item.param1, item.param2, item.param3, item.param4), lat, lon, item.z, item.autocontinue)
        )
    return "\n".join(lines) + "\n"


def mission_from_waypoints_text(text: str, sidecar: Mapping[str, Any] | None = None) -> Mission:
    """Parse ``QGC WPL 110`` text (line 0 = home); ``sidecar`` adds what the format cannot hold."""
    lines = [line for line in text.replace("\r\n", "\n").split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines or lines[0].strip() != WPL_HEADER:
        first = lines[0].strip()[:40] if lines else ""
        raise FileFormatError(f"first line is {first!r}, not {WPL_HEADER!r}: not a Mission Planner waypoint file")
    rows = [(n, line) for n, line in enumerate(lines[1:], start=2) if line.strip() and not line.startswith("#")]
    if not rows:
        raise FileFormatError("the waypoint file has no home line: line 2 must be the home position")
    parsed = []
    for number, line in rows:
        fields = line.strip().split("\t") if "\t" in line else line.split()
        if len(fields) != 12:
            raise FileFormatError(f"line {number} has {len(fields)} fields, not 12: the file is truncated or malformed")
        try:
            ints = [int(fields[k]) for k in (0, 1, 2, 3, 11)]
            floats = [float(fields[k]) for k in range(4, 11)]
        except ValueError:
            raise FileFormatError(f"line {number} holds a non-number: each of its 12 fields must be numeric") from None
        parsed.append((number, ints, floats))
    number, ints, floats = parsed[0]
    if ints[0] != 0:
        raise FileFormatError(f"line {number} is seq {ints[0]}, not 0: the first line after the header must be home")
    lat, lon = floats[4], floats[5]
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise FileFormatError(f"home position {lat},{lon} is not a valid latitude, longitude")
    if not math.isfinite(floats[6]):
        raise FileFormatError("home altitude is not a number")
    home = GeoPoint(lat, lon, floats[6])
    items = []
    for index, (number, ints, floats) in enumerate(parsed[1:]):
        seq, current, frame_n, command_n, auto = ints
        if seq != index + 1:
            raise FileFormatError(f"line {number} is seq {seq}, expected {index + 1}: items must be numbered in order")
        frame = _enum(MavFrame, frame_n, f"line {number} frame")
        command = _enum(MavCmd, command_n, f"line {number} command")
        x, y = _item_xy(frame, floats[4], floats[5], f"line {number}")
        items.append(
            MissionItem(seq=index, frame=frame, command=command, current=current, autocontinue=auto,
                        param1=floats[0], param2=floats[1], param3=floats[2], param4=floats[3], x=x, y=y, z=floats[6])
        )
    extra = _sidecar_fields(sidecar) if sidecar is not None else {}
    return Mission(items=tuple(items), home=home, **extra)


def sidecar_path(path: str | Path) -> Path:
    """``FILE.waypoints`` -> ``FILE.waypoints.json``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def _sidecar_dict(mission: Mission) -> dict:
    return {
        "format": SIDECAR_FORMAT,
        "version": 1,
        "autopilot": mission.autopilot.value,
        "vehicle_type": mission.vehicle_type.value,
        "cruise_speed_m_s": mission.cruise_speed_m_s,
        "hover_speed_m_s": mission.hover_speed_m_s,
        "fence": [_zone_to_plan(z) for z in mission.fence],
        "rally": [[p.lat_deg, p.lon_deg, p.alt_m] for p in mission.rally],
        "metadata": dict(mission.metadata),
    }


def _sidecar_fields(data: Mapping[str, Any]) -> dict:
    if not isinstance(data, Mapping) or data.get("format") != SIDECAR_FORMAT:
        raise FileFormatError(f"the sidecar file is not a {SIDECAR_FORMAT} file")
    if data.get("version") != 1:
        raise FileFormatError(f"sidecar version {data.get('version')!r} is unsupported: expected 1")
    try:
        autopilot = Autopilot(data.get("autopilot", "generic"))
        vehicle = VehicleType(data.get("vehicle_type", "multirotor"))
    except ValueError as exc:
        raise FileFormatError(f"sidecar: {exc}") from None
    zones = data.get("fence", [])
    rally = data.get("rally", [])
    metadata = data.get("metadata", {})
    if not isinstance(zones, list) or not isinstance(rally, list) or not isinstance(metadata, dict):
        raise FileFormatError("sidecar 'fence' and 'rally' must be lists, 'metadata' an object")
    fence = tuple(_zone_from_plan(z, isinstance(z, dict) and "circle" in z, i) for i, z in enumerate(zones))
    speeds = {}
    for key in ("cruise_speed_m_s", "hover_speed_m_s"):
        value = data.get(key)
        speeds[key] = None if value is None else _finite(value, f"sidecar {key}")
    return dict(
        fence=fence,
        rally=tuple(_home(p, f"sidecar rally point {i + 1}") for i, p in enumerate(rally)),
        autopilot=autopilot,
        vehicle_type=vehicle,
        metadata=metadata,
        **speeds,
    )


# -- entry points ----------------------------------------------------------------
_FORMATS = (".plan", ".waypoints")


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in _FORMATS:
        raise InputError(f"mission file {path.name!r} has extension {suffix or '(none)'!r}: use .plan or .waypoints")
    return suffix


def _read_text(path: Path, what: str) -> str:
    if not path.is_file():
        raise InputError(f"{what} {path} does not exist: check the path")
    try:
        size = path.stat().st_size
        if size == 0:
            raise FileFormatError(f"{what} {path} is empty")
        if size > MAX_FILE_BYTES:
            raise FileFormatError(f"{what} {path} is {size} bytes, over the limit of {MAX_FILE_BYTES}")
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"{what} {path} is not UTF-8 text: {exc.reason}") from exc
    except OSError as exc:
        raise InputError(f"cannot read {what} {path}: {exc.strerror or exc}") from exc


def _parse_json(text: str, what: str) -> Any:
    def reject(constant: str) -> float:
        raise FileFormatError(f"{what} holds {constant}, which is not JSON: write null")

    try:
        return json.loads(text, parse_constant=reject)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{what} is not valid JSON (line {exc.lineno}: {exc.msg}): the file is malformed or truncated") from exc


def _dump_json(data: Any) -> str:
    try:
        # Indented for people, the plan's bulk geometry (obstacles, paths, DEM) on one line each.
        return dumps_readable(data) + "\n"
    except ValueError as exc:
        raise InputError(f"mission metadata holds a non-finite number: {exc}") from exc


def write_mission(path: str | Path, mission: Mission) -> Path:
    """Write ``mission`` to ``path`` atomically; the format follows the extension.

    A ``.waypoints`` file gets its sidecar ``FILE.waypoints.json`` (metadata, fence, rally).
    ``-`` writes the ``.plan`` JSON to stdout.
    """
    target = Path(path)
    if is_stdout(path) or _kind(target) == ".plan":
        return atomic_write_text(target, _dump_json(plan_to_dict(mission)))
    text = waypoints_to_text(mission)
    sidecar = _dump_json(_sidecar_dict(mission))
    atomic_write_text(target, text)
    atomic_write_text(sidecar_path(target), sidecar)
    return target


def read_mission(path: str | Path) -> Mission:
    """Read a ``.plan`` or ``.waypoints`` file (and its sidecar, when present) into a Mission.

    Raises FileFormatError with a one-line reason for malformed, truncated,
    wrong-version or incomplete files.
    """
    source = Path(path)
    kind = _kind(source)
    text = _read_text(source, "mission file")
    try:
        if kind == ".plan":
            return mission_from_plan_dict(_parse_json(text, f"mission file {source.name}"))
        extra = sidecar_path(source)
        sidecar = _parse_json(_read_text(extra, "sidecar file"), f"sidecar {extra.name}") if extra.is_file() else None
        return mission_from_waypoints_text(text, sidecar)
    except FileFormatError as exc:
        if str(exc).startswith(("mission file", "sidecar")):
            raise
        raise FileFormatError(f"mission file {source.name}: {exc}") from exc
