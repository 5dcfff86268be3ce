"""Scenario files: everything one planning problem needs, as JSON.

Format (version 1), all lengths in metres in the local ENU frame (x east, y north,
z up) whose (0, 0, 0) is ``origin``::

    {
      "format": "pso-mission-scenario", "version": 1,
      "name": "paper-1", "description": "...",
      "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
      "area_m": [[0, 2000], [0, 2000]],
      "start_enu": [50, 50, 800], "user_enu": [1950, 1950, 0],
      "altitude_m": 800,                      # serving altitude, local z of B (above the user)
      "altitude_limits_m": [800, 800],        # optional: endpoint altitude search range
      "channel": "paper" | {"preset": "default", "tx_power_w": 0.5, ...},
      "requirement": {"min_plos": 0.83} | {"min_rate_fraction": 0.97} | {"min_rate_mbps": 10},
      "clearance_m": {"horizontal": 0, "vertical": 0},
      "speed_m_s": 46, "climb_limit_deg": 90,
      "serving_margin_m": 0,                  # optional: endpoint this far inside the region
      "energy": {"e0_j_per_m": 0.7, "e1_j": 0, "e2_j_per_m": 0, "mu0": 1},
      "obstacles": [
        {"type": "square", "center": [275, 575], "radius": 150, "height": 800},
        {"type": "rectangle", "center": [0, 0], "size": [40, 20], "height": 30},
        {"type": "circle", "center": [1500, 1200], "radius": 100, "height": 500},
        {"type": "polygon", "vertices": [[0, 0], [10, 0], [0, 10]], "height": 12}
      ]
    }

``circle`` and ``cylinder`` are synonyms, as are ``polygon`` and ``prism``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import channel as ch
from .endpoint import Requirement, ServingRegion
from .energy import EnergyParams
from .errors import FileFormatError, InputError
from .jsonfile import read_json_file
from .mission import GeoPoint
from .world import Clearance, Cylinder, Prism, World, rectangle, square

__all__ = ["Scenario", "load_scenario", "scenario_names", "scenario_from_dict", "scenario_to_dict"]

FORMAT = "pso-mission-scenario"
MAX_OBSTACLES = 100_000


@dataclass(frozen=True)
class Scenario:
    """One planning problem; see the module docstring for the file format."""

    name: str
    origin: GeoPoint
    start_enu: tuple[float, float, float]
    user_enu: tuple[float, float, float]
    altitude_m: float
    world: World
    channel: ch.ChannelParams
    requirement: Requirement
    speed_m_s: float = 10.0
    climb_limit_deg: float = 90.0
    energy: EnergyParams = EnergyParams()
    altitude_limits_m: tuple[float, float] | None = None
    description: str = ""
    channel_preset: str = "default"
    serving_margin_m: float = 0.0
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def region(self) -> ServingRegion:
        return ServingRegion(self.user_enu, self.channel, self.requirement, self.altitude_m, self.serving_margin_m)

    def with_(self, **changes: Any) -> "Scenario":
        return replace(self, **changes)


def scenario_names() -> dict[str, Path]:
    """Built-in scenario names (file stem) and their files (package data of :mod:`pso_mission.scenarios`)."""
    root = resources.files("pso_mission.scenarios")
    files = sorted((p for p in root.iterdir() if p.name.endswith(".json")), key=lambda p: p.name)
    return {Path(p.name).stem: p for p in files if _looks_like_scenario(p)}


def _looks_like_scenario(path: Path) -> bool:
    try:
        return json.loads(path.read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (``paper-1``) or a scenario JSON file by path."""
    text = str(name_or_path)
    names = scenario_names()
    if text in names:
        path = names[text]
    else:
        path = Path(text)
        if not path.suffix:
            known = ", ".join(names) or "none"
            raise InputError(f"unknown scenario {text!r}: use one of {known}, or a path to a scenario .json file")
        if not path.is_file():
            raise InputError(f"scenario file {text} does not exist: check the path")
    data = read_json_file(path, "scenario file")
    try:
        return scenario_from_dict(data)
    except FileFormatError as exc:
        raise FileFormatError(f"scenario file {path}: {exc}") from exc


def _number(data: dict, key: str, default: float | None = None, *, minimum: float | None = None) -> float:
    if key not in data:
        if default is None:
            raise FileFormatError(f"missing {key!r}")
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FileFormatError(f"{key!r} must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise FileFormatError(f"{key!r} must be >= {minimum:g}, got {value!r}")
    return float(value)


def _vector(data: dict, key: str, n: int) -> tuple[float, ...]:
    value = data.get(key)
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise FileFormatError(f"{key!r} must be a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise FileFormatError(f"{key!r} must hold finite numbers, got {value!r}")
        out.append(float(v))
    return tuple(out)


def _channel(spec: Any) -> tuple[ch.ChannelParams, str]:
    if spec is None:
        return ch.preset("default"), "default"
    if isinstance(spec, str):
        try:
            return ch.preset(spec), spec
        except InputError as exc:
            raise FileFormatError(str(exc)) from None
    if not isinstance(spec, dict):
        raise FileFormatError(f"'channel' must be a preset name or an object, got {spec!r}")
    spec = dict(spec)
    name = spec.pop("preset", "default")
    try:
        base = ch.preset(name)
    except InputError as exc:
        raise FileFormatError(str(exc)) from None
    fields = set(ch.ChannelParams.__dataclass_fields__)
    unknown = set(spec) - fields
    if unknown:
        raise FileFormatError(f"unknown channel parameter(s) {sorted(unknown)}: valid are {sorted(fields)}")
    for key in spec:
        _number(spec, key)
    try:
        return base.with_(**{k: float(v) for k, v in spec.items()}), name
    except InputError as exc:
        raise FileFormatError(str(exc)) from None


def _obstacle(index: int, spec: Any) -> Cylinder | Prism:
    where = f"obstacle {index}"
    if not isinstance(spec, dict):
        raise FileFormatError(f"{where} must be an object, got {spec!r}")
    kind = spec.get("type")
    try:
        height = _number(spec, "height", minimum=0.0)
        name = str(spec.get("name", ""))
        if kind in ("circle", "cylinder"):
            return Cylinder(_vector(spec, "center", 2), _number(spec, "radius"), height, name)
        if kind == "square":
            return square(_vector(spec, "center", 2), _number(spec, "radius"), height, name)
        if kind == "rectangle":
            return rectangle(_vector(spec, "center", 2), _vector(spec, "size", 2), height, name)
        if kind in ("polygon", "prism"):
            vertices = spec.get("vertices")
            if not isinstance(vertices, list):
                raise FileFormatError("'vertices' must be a list of [x, y] pairs")
            return Prism(tuple(_vector({"v": v}, "v", 2) for v in vertices), height, name)
    except InputError as exc:
        raise FileFormatError(f"{where}: {exc}") from None
    raise FileFormatError(f"{where}: unknown type {kind!r}: use circle, cylinder, square, rectangle or polygon")


def scenario_from_dict(data: Any) -> Scenario:
    """Validate and build a Scenario from parsed JSON; raises FileFormatError."""
    if not isinstance(data, dict):
        raise FileFormatError("a scenario must be a JSON object")
    if data.get("format") != FORMAT:
        raise FileFormatError(f"'format' must be {FORMAT!r}")
    if data.get("version") != 1:
        raise FileFormatError(f"unsupported scenario version {data.get('version')!r}: this tool reads version 1")
    origin = data.get("origin")
    if not isinstance(origin, dict):
        raise FileFormatError("missing 'origin' {lat_deg, lon_deg, alt_m}")
    lat, lon = _number(origin, "lat_deg"), _number(origin, "lon_deg")
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise FileFormatError(f"origin {lat},{lon} is out of range")
    geo_origin = GeoPoint(lat, lon, _number(origin, "alt_m", 0.0))

    area = data.get("area_m")
    area_m = None
    if area is not None:
        if not (isinstance(area, list) and len(area) == 2):
            raise FileFormatError("'area_m' must be [[xmin, xmax], [ymin, ymax]]")
        xs, ys = _vector({"x": area[0]}, "x", 2), _vector({"y": area[1]}, "y", 2)
        if not (xs[0] < xs[1] and ys[0] < ys[1]):
            raise FileFormatError("'area_m' must have xmin < xmax and ymin < ymax")
        area_m = (xs, ys)

    obstacles = data.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise FileFormatError("'obstacles' must be a list")
    if len(obstacles) > MAX_OBSTACLES:
        raise FileFormatError(f"{len(obstacles)} obstacles is more than the limit of {MAX_OBSTACLES}")
    clearance_spec = data.get("clearance_m", {})
    if not isinstance(clearance_spec, dict):
        raise FileFormatError("'clearance_m' must be {horizontal, vertical}")
    clearance = Clearance(
        _number(clearance_spec, "horizontal", 0.0, minimum=0.0), _number(clearance_spec, "vertical", 0.0, minimum=0.0)
    )
    world = World(tuple(_obstacle(i, o) for i, o in enumerate(obstacles)), clearance, area_m)
    channel, preset_name = _channel(data.get("channel"))
    energy_spec = data.get("energy", {})
    if not isinstance(energy_spec, dict):
        raise FileFormatError("'energy' must be an object")
    defaults = EnergyParams()
    energy = EnergyParams(**{k: _number(energy_spec, k, getattr(defaults, k), minimum=0.0) for k in defaults.__dataclass_fields__})
    if "requirement" not in data:
        raise FileFormatError("missing 'requirement', e.g. {\"min_plos\": 0.83}")
    try:
        requirement = Requirement.from_dict(data["requirement"])
    except InputError as exc:
        raise FileFormatError(str(exc)) from None
    limits = data.get("altitude_limits_m")
    altitude_limits = None
    if limits is not None:
        altitude_limits = _vector({"a": limits}, "a", 2)
        if not 0 <= altitude_limits[0] <= altitude_limits[1]:
            raise FileFormatError("'altitude_limits_m' must be [low, high] with 0 <= low <= high")
    climb = _number(data, "climb_limit_deg", 90.0)
    if not 0 < climb <= 90:
        raise FileFormatError(f"'climb_limit_deg' must be in (0, 90], got {climb}")
    altitude = _number(data, "altitude_m")
    start = _vector(data, "start_enu", 3)
    user = _vector(data, "user_enu", 3)
    if altitude <= user[2]:
        raise FileFormatError(f"'altitude_m' {altitude} must be above the user ({user[2]} m)")
    speed = _number(data, "speed_m_s", 10.0)
    if speed <= 0:
        raise FileFormatError("'speed_m_s' must be positive")
    return Scenario(
        name=str(data.get("name", "unnamed")),
        origin=geo_origin,
        start_enu=start,
        user_enu=user,
        altitude_m=altitude,
        world=world,
        channel=channel,
        requirement=requirement,
        speed_m_s=speed,
        climb_limit_deg=climb,
        energy=energy,
        altitude_limits_m=altitude_limits,
        description=str(data.get("description", "")),
        channel_preset=preset_name,
        serving_margin_m=_number(data, "serving_margin_m", 0.0, minimum=0.0),
        extra={k: data[k] for k in ("paper_table5",) if k in data},
    )


def _obstacle_to_dict(obstacle: Cylinder | Prism) -> dict:
    if isinstance(obstacle, Cylinder):
        out = {"type": "circle", "center": list(obstacle.center_m), "radius": obstacle.radius_m, "height": obstacle.height_m}
    else:
        out = {"type": "polygon", "vertices": [list(v) for v in obstacle.vertices_m], "height": obstacle.height_m}
    if obstacle.name:
        out["name"] = obstacle.name
    return out


def scenario_to_dict(scenario: Scenario) -> dict:
    """The JSON form of a scenario (inverse of :func:`scenario_from_dict`)."""
    base = ch.preset(scenario.channel_preset) if scenario.channel_preset in ch.PRESETS else ch.preset("default")
    changed = {
        k: getattr(scenario.channel, k)
        for k in ch.ChannelParams.__dataclass_fields__
        if getattr(scenario.channel, k) != getattr(base, k)
    }
    channel: Any = scenario.channel_preset if not changed else {"preset": scenario.channel_preset, **changed}
    out = {
        "format": FORMAT,
        "version": 1,
        "name": scenario.name,
        "description": scenario.description,
        "origin": {"lat_deg": scenario.origin.lat_deg, "lon_deg": scenario.origin.lon_deg, "alt_m": scenario.origin.alt_m},
        "start_enu": list(scenario.start_enu),
        "user_enu": list(scenario.user_enu),
        "altitude_m": scenario.altitude_m,
        "channel": channel,
        "requirement": scenario.requirement.to_dict(),
        "clearance_m": {
            "horizontal": scenario.world.clearance.horizontal_m,
            "vertical": scenario.world.clearance.vertical_m,
        },
        "speed_m_s": scenario.speed_m_s,
        "climb_limit_deg": scenario.climb_limit_deg,
        "serving_margin_m": scenario.serving_margin_m,
        "energy": {k: getattr(scenario.energy, k) for k in EnergyParams.__dataclass_fields__},
        "obstacles": [_obstacle_to_dict(o) for o in scenario.world.obstacles],
    }
    if scenario.world.area_m is not None:
        out["area_m"] = [list(scenario.world.area_m[0]), list(scenario.world.area_m[1])]
    if scenario.altitude_limits_m is not None:
        out["altitude_limits_m"] = list(scenario.altitude_limits_m)
    out.update(scenario.extra)
    return out
