"""The plan contract: what a plan is, as one typed, versioned, serialisable value.

Three frozen values cross every stage boundary (docs/model.md §7):

- :class:`PlanProblem`: what to plan (the local frame's geodetic ``origin``, the
  world with its area, obstacles and clearance, start, user, serving altitude,
  channel, the one :class:`~pso_mission.model.endpoint.Requirement`, serving margin,
  speed, climb limit, energy model);
- :class:`PlanResult`: what a planner returned (cf. scipy's ``OptimizeResult``);
- :class:`Plan`: a problem, its result and the
  :class:`~pso_mission.planning.trajectory.Trajectory` (the exact path flown), or None before a
  trajectory was built.

:meth:`Plan.to_dict` / :meth:`Plan.from_dict` are the only (de)serialisation of a
plan. The same dict is embedded unchanged as ``"plan"`` in the report JSON and in a
mission file's metadata (``.plan`` extras, ``.waypoints`` sidecar), so ``fly``,
``plot``, ``sweep`` and the flight log read only it. Layout (schema version 1)::

    {"format": "pso-mission-plan", "schema_version": 1,
     "problem": {"origin": {lat_deg, lon_deg, alt_m} | null, "area_m": [[x0, x1], [y0, y1]] | null,
                 "start_enu": [x, y, z], "user_enu": [x, y, z], "altitude_m": ..., "altitude_limits_m": [lo, hi] | null,
                 "channel": {ChannelParams fields}, "requirement": {"min_plos": 0.75},
                 "serving_margin_m": ..., "clearance_m": {"horizontal": ..., "vertical": ...},
                 "speed_m_s": ..., "climb_limit_deg": ..., "energy": {EnergyParams fields},
                 "time_limit_s": ... | null, "obstacles": [{"type": "circle"|"polygon", ..., "base"?}, ...],
                 "terrain"?: {TerrainGrid.to_dict} | null},
     "result": {"planner", "success", "message", "nit", "nfev", "seed", "info",
                "path_enu": [[x, y, z], ...]},
     "trajectory": {"path_enu": [[x, y, z], ...], "takeoff_alt_m", "method", "max_deviation_m"} | null}

Lengths are metres in the local ENU frame (x east, y north, z up) whose (0, 0, 0) is
``origin``. Schema version 2 adds ``problem.users``: ``[]`` for one user, else every
user as ``{"name", "position_enu", "requirement": {...} | null, "weight", "hold_s": s | null}``
(the first at ``user_enu``, which stays). Version 1 files (no ``users``) are read too.
With a DEM (``terrain``, docs/model.md §6a) the origin is home on the ground,
``user_enu`` stands on the user's ground, an obstacle's ``base`` is the ground it stands
on and ``height`` its height above it; both keys are optional (absent: flat ground at
home's altitude, what every plan meant before terrain), so older plans read unchanged.

A plan written to a file carries only the obstacles within reach of its flight
(:mod:`pso_mission.planning.carry`, issue #16): then ``problem.obstacle_scope`` =
``{"region_enu": [[x, y], ...], "margin_m", "n_left_out", "source", "source_sha256"}``
says where the obstacles are complete, how many were left out and from which file
(absent when none was: every such plan reads as before; a reader that does not know
the key refuses the file, naming it).

The problem's reader also takes the shorthands a person writes in a scenario file: a
channel preset name (``"paper"``) or ``{"preset": NAME, overrides...}``, and obstacles
of type ``square``/``rectangle``/``cylinder``/``prism``. Errors are
:class:`~pso_mission.errors.FileFormatError` naming the field
(``problem.requirement.min_plos 1.5 must be in (0, 1]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping

import numpy as np

from ..model import channel as ch
from ..model.endpoint import Requirement, ServingRegion
from ..model.energy import EnergyParams, PathMetrics, path_metrics
from ..errors import FileFormatError, InfeasibleError, InputError
from ..model.geodesy import GeoPoint
from ..model.terrain import TerrainGrid
from .trajectory import Trajectory
from ..model.world import Clearance, Cylinder, Prism, World, rectangle, square

__all__ = [
    "FORMAT",
    "SCHEMA_VERSION",
    "READABLE_SCHEMA_VERSIONS",
    "GroundUser",
    "PlanProblem",
    "PlanResult",
    "Plan",
    "obstacle_to_dict",
    "obstacle_from_dict",
    "geopoint_to_dict",
    "geopoint_from_dict",
    "plan_from_metadata",
    "MAX_OBSTACLES",
    "ObstacleScope",
]

FORMAT = "pso-mission-plan"
SCHEMA_VERSION = 2
#: Versions this tool reads: 1 had no ``users`` (one user at ``user_enu``).
READABLE_SCHEMA_VERSIONS = (1, 2)
#: More obstacles than this in one file is a mistake, not a map.
MAX_OBSTACLES = 100_000


@dataclass(frozen=True)
class GroundUser:
    """One of several users (``PlanProblem.users``): local position (3,) metres, a name,
    and optionally its own requirement (None: the problem's), a weight (its share of
    the service, > 0) and its own hold in seconds (see :mod:`pso_mission.multi`)."""

    position_enu: tuple[float, float, float]
    name: str
    requirement: Requirement | None = None
    weight: float = 1.0
    hold_s: float | None = None

    def __post_init__(self) -> None:
        position = tuple(float(v) for v in self.position_enu)
        if len(position) != 3 or not all(math.isfinite(v) for v in position):
            raise InputError(f"user {self.name}: position {self.position_enu!r} must be 3 finite numbers (metres)",
                             field="users.position_enu")
        object.__setattr__(self, "position_enu", position)
        if not (math.isfinite(self.weight) and self.weight > 0):
            raise InputError(f"user {self.name}: weight {self.weight!r} must be a positive number", field="users.weight")
        if self.hold_s is not None and not (math.isfinite(self.hold_s) and self.hold_s > 0):
            raise InputError(f"user {self.name}: hold_s {self.hold_s!r} must be a positive number of seconds",
                             field="users.hold_s")

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "position_enu": _floats(self.position_enu),
            "requirement": None if self.requirement is None else self.requirement.to_dict(),
            "weight": float(self.weight),
            "hold_s": None if self.hold_s is None else float(self.hold_s),
        }

    @staticmethod
    def from_dict(data: Any, where: str = "user") -> "GroundUser":
        """The inverse of :meth:`to_dict`; raises FileFormatError naming the field."""
        reader = _Reader(where)
        reader.fields(data, {"name", "position_enu", "requirement", "weight", "hold_s"}, "a user", where)
        requirement = data.get("requirement")
        hold = data.get("hold_s")
        return reader.wrap(lambda _: GroundUser(
            reader.vector(data, "position_enu", 3),
            str(data.get("name", "")),
            None if requirement is None else Requirement.from_dict(requirement),
            reader.number(data, "weight", 1.0),
            None if hold is None else reader.number(data, "hold_s"),
        ), None)


@dataclass(frozen=True)
class ObstacleScope:
    """Where a problem's obstacles are complete: a plan written to a file carries only the
    obstacles that reach into ``region_enu`` (issue #16, :mod:`pso_mission.planning.carry`).

    region_enu: the region's ring ``(k, 2)``, local metres (counter-clockwise, not closed): the
    planned flight's convex hull (path, home, user) grown by ``margin_m``. ``n_left_out``
    obstacles of the planned world lay wholly outside it and are not carried; ``source``
    and ``source_sha256`` name the obstacle file they came from (empty / None: not from a
    file), so a reader can tell what the plan was checked against. A position farther
    inside the region than the clearance watch looks (its ``search_m``) sees every
    obstacle near it; beyond that the watch says so.
    """

    region_enu: tuple[tuple[float, float], ...]
    margin_m: float
    n_left_out: int
    source: str = ""
    source_sha256: str | None = None

    def __post_init__(self) -> None:
        ring = tuple((float(x), float(y)) for x, y in self.region_enu)
        if len(ring) < 3 or not all(math.isfinite(v) for xy in ring for v in xy):
            raise InputError("obstacle_scope.region_enu must be a ring of at least 3 finite [x, y] points",
                             field="obstacle_scope.region_enu")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0) or self.n_left_out < 0:
            raise InputError("obstacle_scope: margin_m and n_left_out must be zero or positive", field="obstacle_scope")
        object.__setattr__(self, "region_enu", ring)

    def to_dict(self) -> dict[str, Any]:
        return {"region_enu": [list(xy) for xy in self.region_enu], "margin_m": float(self.margin_m),
                "n_left_out": int(self.n_left_out), "source": self.source, "source_sha256": self.source_sha256}

    @staticmethod
    def from_dict(data: Any, where: str = "obstacle_scope") -> "ObstacleScope":
        """The inverse of :meth:`to_dict`; raises FileFormatError naming the field."""
        reader = _Reader(where)
        reader.fields(data, {"region_enu", "margin_m", "n_left_out", "source", "source_sha256"}, "an obstacle_scope",
                      where)
        ring = data.get("region_enu")
        if not isinstance(ring, list):
            raise FileFormatError(f"{reader.name('region_enu')} must be a list of [x, y] points")
        sha = data.get("source_sha256")
        if sha is not None and not (isinstance(sha, str) and len(sha) == 64):
            raise FileFormatError(f"{reader.name('source_sha256')} must be 64 hex digits or null")
        n_left = reader.number(data, "n_left_out", minimum=0.0)
        if n_left != int(n_left):
            raise FileFormatError(f"{reader.name('n_left_out')} must be a whole number")
        return reader.wrap(lambda _: ObstacleScope(
            tuple(reader.vector({"region_enu": xy}, "region_enu", 2) for xy in ring),
            reader.number(data, "margin_m", minimum=0.0), int(n_left), str(data.get("source", "")), sha), None)


@dataclass(frozen=True)
class PlanProblem:
    """What to plan: from ``start_enu`` into the serving region of ``user_enu``.

    ``altitude_m`` is the serving altitude (B is this high above the user);
    ``altitude_limits_m`` bounds the endpoint altitude (None: exactly ``altitude_m``).
    ``climb_limit_deg`` bounds every segment's climb or descent angle.
    ``serving_margin_m``: the endpoint lies at least this far inside the serving
    region, so that holding within that distance of it still meets the requirement.
    ``origin``: the geodetic position of the local (0, 0, 0); a mission needs it, a
    planner does not (None for problems posed in local metres only).
    ``users``: several users (:mod:`pso_mission.multi`), every one of them with its
    optional requirement, weight and hold; the first is at ``user_enu``. Empty for the
    one-user problem the planners solve.
    ``obstacle_scope``: set when the world carries only the obstacles within reach of a
    planned flight (a plan read back from a file, :class:`ObstacleScope`); such a
    problem is not planned again (:meth:`validate` refuses it).
    """

    world: World
    start_enu: tuple[float, float, float]
    user_enu: tuple[float, float, float]
    channel: ch.ChannelParams
    requirement: Requirement
    altitude_m: float
    altitude_limits_m: tuple[float, float] | None = None
    energy: EnergyParams = EnergyParams()
    speed_m_s: float = 10.0
    climb_limit_deg: float = 90.0
    time_limit_s: float | None = None
    serving_margin_m: float = 0.0
    origin: GeoPoint | None = None
    users: tuple[GroundUser, ...] = ()
    obstacle_scope: ObstacleScope | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "users", tuple(self.users))
        if self.users and tuple(float(v) for v in self.users[0].position_enu) != tuple(float(v) for v in self.user_enu):
            raise InputError("users[0] must be the user at user_enu (the first user)", field="users")
        for name, n in (("start_enu", 3), ("user_enu", 3)):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != n or not all(math.isfinite(v) for v in value):
                raise InputError(f"{name} {getattr(self, name)!r} must be {n} finite numbers (metres)", field=name)
            object.__setattr__(self, name, value)
        checks = (
            ("altitude_m", self.altitude_m, math.isfinite(self.altitude_m) and self.altitude_m > self.user_enu[2],
             f"must be above the user ({self.user_enu[2]:g} m)"),
            ("speed_m_s", self.speed_m_s, math.isfinite(self.speed_m_s) and self.speed_m_s > 0, "must be positive"),
            ("climb_limit_deg", self.climb_limit_deg, 0 < self.climb_limit_deg <= 90, "must be in (0, 90] degrees"),
            ("serving_margin_m", self.serving_margin_m,
             math.isfinite(self.serving_margin_m) and self.serving_margin_m >= 0, "must be zero or positive"),
        )
        for name, value, ok, rule in checks:
            if not ok:
                raise InputError(f"{name} {value:g} {rule}", field=name)
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise InputError(f"time_limit_s {self.time_limit_s:g} must be positive", field="time_limit_s")
        if self.altitude_limits_m is not None:
            low, high = (float(v) for v in self.altitude_limits_m)
            if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
                raise InputError(
                    f"altitude_limits_m {low:g}..{high:g} must be LOW,HIGH with 0 <= LOW <= HIGH", field="altitude_limits_m"
                )
            object.__setattr__(self, "altitude_limits_m", (low, high))

    @property
    def region(self) -> ServingRegion:
        """Where the endpoint may lie: the serving region shrunk by the serving margin."""
        return ServingRegion(self.user_enu, self.channel, self.requirement, self.altitude_m, self.serving_margin_m)

    @property
    def service_region(self) -> ServingRegion:
        """Where the requirement holds (no margin): what a flight is judged by."""
        return replace(self.region, margin_m=0.0)

    @property
    def start(self) -> np.ndarray:
        return np.asarray(self.start_enu, dtype=float)

    @property
    def user(self) -> np.ndarray:
        return np.asarray(self.user_enu, dtype=float)

    @property
    def altitude_range_m(self) -> tuple[float, float]:
        return self.altitude_limits_m or (self.altitude_m, self.altitude_m)

    def metrics(self, path_enu: np.ndarray) -> PathMetrics:
        """Distance, energy and time of flying ``path_enu`` (k, 3) at this problem's speed."""
        return path_metrics(np.asarray(path_enu, dtype=float), self.energy, self.speed_m_s)

    def link(self, point_enu: np.ndarray) -> ch.LinkQuality:
        """P_LoS, rate and rate fraction (of the rate at B) at ``point_enu`` (3,) or (n, 3)."""
        return ch.link_quality(np.asarray(point_enu, dtype=float), self.user, self.channel, self.altitude_m)

    def validate(self) -> None:
        """Raise a clear error for problems no planner can solve (the fields' ranges hold already)."""
        scope = self.obstacle_scope
        if scope is not None:
            of = f" of {scope.source}" if scope.source else ""
            raise InputError(
                f"this problem carries only the obstacles within {scope.margin_m:g} m of its planned flight "
                f"({scope.n_left_out} of the obstacles{of} left out): a new path could meet them; plan again from "
                "the obstacle file", field="obstacle_scope")
        start = self.start
        bare = self.world.with_clearance(Clearance())
        inside = bare.blocking_obstacles(start)
        if inside:
            raise InputError(
                f"start_enu is inside obstacle {_obstacle_name(self.world, inside[0])}: start from open ground",
                field="start_enu",
            )
        near = self.world.blocking_obstacles(start)
        if near:
            c = self.world.clearance
            raise InputError(
                f"start_enu is within the clearance ({c.horizontal_m:g} m sideways, {c.vertical_m:g} m above) of "
                f"obstacle {_obstacle_name(self.world, near[0])}: move it or lower the clearance",
                field="start_enu",
            )
        if not self.world.points_in_area(start)[0]:
            raise InputError(f"start_enu {self._outside_area(start)}: move it inside or widen area_m", field="start_enu")
        if self.world.terrain_blocked(start):
            terrain = self.world.terrain
            top = float(terrain.top_under(start[None, :])[0])
            raise InputError(
                f"start_enu (the top of the vertical take-off, {start[2]:g} m) is within the clearance "
                f"({self.world.clearance.vertical_m:g} m) of the terrain near home (up to {top:.1f} m above home's "
                "ground within the clearance): raise the take-off altitude",
                field="takeoff_alt_m",
            )
        # The clearance is the UAV's margin: a user on the pavement beside a wall is fine.
        user_hits = bare.blocking_obstacles(self.user)
        if user_hits:
            raise InputError(
                f"user_enu is inside obstacle {_obstacle_name(self.world, user_hits[0])}: "
                "give the user's position on open ground",
                field="user_enu",
            )
        low, high = self.altitude_range_m
        if low <= self.user[2]:
            raise InputError(
                f"altitude_limits_m {low:g} m must be above the user's ({self.user[2]:g} m)", field="altitude_limits_m"
            )
        altitudes = np.linspace(low, high, 5)
        radii = np.array([self.region.radius_at(z) for z in altitudes])
        # A user may stand outside the area (the UAV flies inside it) as long as its serving
        # region reaches in; one so far out that no serving point can be inside is bad input.
        out_m = self._distance_outside_area_m(self.user)
        if out_m > 0.0 and out_m >= radii.max(initial=-1.0):
            raise InputError(
                f"user_enu {self._outside_area(self.user)}, {out_m:.0f} m from it, farther than any point that "
                f"serves it reaches ({max(radii.max(), 0.0):.0f} m): move it inside or widen area_m",
                field="user_enu",
            )
        if np.all(radii < 0):
            raise InfeasibleError(
                f"no point at {low:g}-{high:g} m meets {self.requirement.describe()}: "
                "raise the altitude or relax the requirement"
            )
        if not np.any(self._free_region_samples(altitudes[radii >= 0], radii[radii >= 0])):
            raise InfeasibleError(
                f"every point that meets {self.requirement.describe()} lies inside an obstacle or outside "
                "the planning area: raise the altitude, relax the requirement or lower the clearance"
            )

    def _distance_outside_area_m(self, point: np.ndarray) -> float:
        """Horizontal distance from ``point`` to the planning area (0 inside, or with no area)."""
        if self.world.area_m is None:
            return 0.0
        (x0, x1), (y0, y1) = self.world.area_m
        return float(np.hypot(max(x0 - point[0], 0.0, point[0] - x1), max(y0 - point[1], 0.0, point[1] - y1)))

    def _outside_area(self, point: np.ndarray) -> str:
        (x0, x1), (y0, y1) = self.world.area_m
        return f"({point[0]:g}, {point[1]:g}) lies outside the planning area (x {x0:g}..{x1:g}, y {y0:g}..{y1:g} m)"

    def _free_region_samples(self, altitudes_m: np.ndarray, radii_m: np.ndarray, n: int = 4096) -> np.ndarray:
        """Whether sample points of the serving discs are free and in the area, ``(len * n,)``."""
        golden = np.pi * (3.0 - np.sqrt(5.0))  # deterministic sunflower pattern, no RNG needed
        k = np.arange(n)
        rho = np.sqrt((k + 0.5) / n)
        phi = k * golden
        points = []
        for z, r in zip(altitudes_m, radii_m):
            xy = self.user[:2] + r * np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])
            points.append(np.column_stack([xy, np.full(n, z)]))
        pts = np.concatenate(points)
        return ~self.world.points_blocked(pts) & self.world.points_in_area(pts)

    # -- serialisation ---------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready problem (the ``"problem"`` of :meth:`Plan.to_dict`)."""
        world = self.world
        return {
            "origin": None if self.origin is None else geopoint_to_dict(self.origin),
            "area_m": None if world.area_m is None else [list(map(float, axis)) for axis in world.area_m],
            "start_enu": _floats(self.start_enu),
            "user_enu": _floats(self.user_enu),
            "altitude_m": float(self.altitude_m),
            "altitude_limits_m": None if self.altitude_limits_m is None else _floats(self.altitude_limits_m),
            "channel": {f.name: float(getattr(self.channel, f.name)) for f in fields(ch.ChannelParams)},
            "requirement": self.requirement.to_dict(),
            "serving_margin_m": float(self.serving_margin_m),
            "clearance_m": {"horizontal": world.clearance.horizontal_m, "vertical": world.clearance.vertical_m},
            "speed_m_s": float(self.speed_m_s),
            "climb_limit_deg": float(self.climb_limit_deg),
            "energy": {f.name: float(getattr(self.energy, f.name)) for f in fields(EnergyParams)},
            "time_limit_s": None if self.time_limit_s is None else float(self.time_limit_s),
            "obstacles": [obstacle_to_dict(o) for o in world.obstacles],
            "users": [u.to_dict() for u in self.users],
            "terrain": None if world.terrain is None else world.terrain.to_dict(),
            # Only when obstacles were left out: every other problem's dict is as before.
            **({} if self.obstacle_scope is None else {"obstacle_scope": self.obstacle_scope.to_dict()}),
        }

    @staticmethod
    def from_dict(data: Any, where: str = "") -> "PlanProblem":
        """The problem from :meth:`to_dict`'s form (or a scenario's shorthands); raises FileFormatError."""
        reader = _Reader(where)
        reader.fields(data, _PROBLEM_KEYS, "a problem", where or "a problem")
        origin = data.get("origin")
        geo = None if origin is None else geopoint_from_dict(origin, reader.name("origin"))
        area_m = reader.area(data.get("area_m"))
        obstacles = data.get("obstacles", [])
        if not isinstance(obstacles, list):
            raise FileFormatError(f"{reader.name('obstacles')} must be a list")
        if len(obstacles) > MAX_OBSTACLES:
            raise FileFormatError(f"{len(obstacles)} obstacles is more than the limit of {MAX_OBSTACLES}")
        clearance_spec = data.get("clearance_m", {})
        if not isinstance(clearance_spec, Mapping):
            raise FileFormatError(f"{reader.name('clearance_m')} must be {{horizontal, vertical}}")
        clearance = Clearance(
            reader.number(clearance_spec, "horizontal", 0.0, minimum=0.0, parent="clearance_m"),
            reader.number(clearance_spec, "vertical", 0.0, minimum=0.0, parent="clearance_m"),
        )
        terrain = data.get("terrain")
        world = World(
            tuple(obstacle_from_dict(o, f"{reader.name('obstacles')}[{i}]") for i, o in enumerate(obstacles)),
            clearance,
            area_m,
            None if terrain is None else TerrainGrid.from_dict(terrain, reader.name("terrain")),
        )
        energy_spec = data.get("energy", {})
        if not isinstance(energy_spec, Mapping):
            raise FileFormatError(f"{reader.name('energy')} must be an object")
        unknown = sorted(set(energy_spec) - {f.name for f in fields(EnergyParams)})
        if unknown:
            raise FileFormatError(f"{reader.name(unknown[0], parent='energy')} is not an energy parameter")
        defaults = EnergyParams()
        energy = EnergyParams(**{
            f.name: reader.number(energy_spec, f.name, getattr(defaults, f.name), minimum=0.0, parent="energy")
            for f in fields(EnergyParams)
        })
        if "requirement" not in data:
            raise FileFormatError(f"missing {reader.name('requirement')}, e.g. {{\"min_plos\": 0.83}}")
        requirement = reader.wrap(Requirement.from_dict, data["requirement"])
        limits = data.get("altitude_limits_m")
        altitude_limits = None if limits is None else reader.vector({"altitude_limits_m": limits}, "altitude_limits_m", 2)
        time_limit = data.get("time_limit_s")
        users = data.get("users", [])
        if not isinstance(users, list):
            raise FileFormatError(f"{reader.name('users')} must be a list")
        users = tuple(GroundUser.from_dict(u, f"{reader.name('users')}[{i}]") for i, u in enumerate(users))
        scope = data.get("obstacle_scope")
        scope = None if scope is None else ObstacleScope.from_dict(scope, reader.name("obstacle_scope"))
        return reader.wrap(lambda _: PlanProblem(
            world=world,
            start_enu=reader.vector(data, "start_enu", 3),
            user_enu=reader.vector(data, "user_enu", 3),
            channel=reader.channel(data.get("channel")),
            requirement=requirement,
            altitude_m=reader.number(data, "altitude_m"),
            altitude_limits_m=altitude_limits,
            energy=energy,
            speed_m_s=reader.number(data, "speed_m_s", 10.0),
            climb_limit_deg=reader.number(data, "climb_limit_deg", 90.0),
            time_limit_s=None if time_limit is None else reader.number(data, "time_limit_s"),
            serving_margin_m=reader.number(data, "serving_margin_m", 0.0),
            origin=geo,
            users=users,
            obstacle_scope=scope,
        ), None)


_PROBLEM_KEYS = frozenset({
    "origin", "area_m", "start_enu", "user_enu", "altitude_m", "altitude_limits_m", "channel", "requirement",
    "serving_margin_m", "clearance_m", "speed_m_s", "climb_limit_deg", "energy", "time_limit_s", "obstacles", "users",
    "terrain", "obstacle_scope",
})


@dataclass(frozen=True, eq=False)
class PlanResult:
    """What a planner returns (cf. scipy's OptimizeResult).

    path_enu: (k, 3) polyline from the start to the endpoint, metres.
    info: planner-specific figures (JSON values only: numbers, strings, lists).
    planning_time_s is a measurement of one run, not part of the plan: :meth:`to_dict`
    leaves it out (the same seed gives the same dict, hence the same mission file; the
    report records the time beside the plan).
    """

    path_enu: np.ndarray
    planner: str
    success: bool
    message: str
    nit: int = 0
    nfev: int = 0
    seed: int | None = None
    planning_time_s: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def endpoint_enu(self) -> np.ndarray:
        return self.path_enu[-1]

    def __eq__(self, other: object) -> bool:
        """Equal when their dicts are (the path compared exactly, the planning time ignored)."""
        return type(other) is type(self) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def metrics(self, problem: PlanProblem) -> PathMetrics:
        return problem.metrics(self.path_enu)

    def to_dict(self) -> dict[str, Any]:
        return {
            "planner": self.planner,
            "success": bool(self.success),
            "message": self.message,
            "nit": int(self.nit),
            "nfev": int(self.nfev),
            "seed": None if self.seed is None else int(self.seed),
            "info": _json_safe(dict(self.info)),
            "path_enu": _floats(self.path_enu),
        }

    @staticmethod
    def from_dict(data: Any, where: str = "result") -> "PlanResult":
        if not isinstance(data, Mapping):
            raise FileFormatError(f"{where} must be a JSON object")
        reader = _Reader(where)
        planner, message = data.get("planner"), data.get("message", "")
        if not isinstance(planner, str) or not isinstance(message, str):
            raise FileFormatError(f"{where}.planner and {where}.message must be strings")
        if not isinstance(data.get("success"), bool):
            raise FileFormatError(f"{where}.success must be true or false")
        seed = data.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise FileFormatError(f"{where}.seed must be a whole number or null, got {seed!r}")
        info = data.get("info", {})
        if not isinstance(info, Mapping):
            raise FileFormatError(f"{where}.info must be an object")
        return PlanResult(
            path_enu=reader.path(data.get("path_enu"), "path_enu"),
            planner=planner,
            success=data["success"],
            message=message,
            nit=int(reader.number(data, "nit", 0.0, minimum=0.0)),
            nfev=int(reader.number(data, "nfev", 0.0, minimum=0.0)),
            seed=seed,
            info=dict(info),
        )


def _trajectory_to_dict(trajectory: Trajectory) -> dict[str, Any]:
    return {
        "path_enu": _floats(trajectory.path_enu),
        "takeoff_alt_m": float(trajectory.takeoff_alt_m),
        "method": trajectory.method,
        "max_deviation_m": float(trajectory.max_deviation_m),
        # Per point: the corner radius checked (0 = stop on it, null = not a rounded corner).
        "corner_radius_m": [None if not math.isfinite(r) else float(r) for r in np.asarray(trajectory.corner_radius_m, dtype=float)],
    }


def _trajectory_from_dict(data: Any, where: str = "trajectory") -> Trajectory:
    if not isinstance(data, Mapping):
        raise FileFormatError(f"{where} must be a JSON object or null")
    reader = _Reader(where)
    method = data.get("method")
    if not isinstance(method, str):
        raise FileFormatError(f"{where}.method must be a string")
    path = reader.path(data.get("path_enu"), "path_enu")
    radii = data.get("corner_radius_m")
    corner = None
    if radii is not None:
        if not isinstance(radii, list) or len(radii) != len(path) or not all(
            r is None or (isinstance(r, (int, float)) and not isinstance(r, bool) and math.isfinite(r) and r >= 0)
            for r in radii
        ):
            raise FileFormatError(f"{where}.corner_radius_m must be one number >= 0 (or null) per path point")
        corner = np.array([np.nan if r is None else float(r) for r in radii])
    return Trajectory(
        path_enu=path,
        takeoff_alt_m=reader.number(data, "takeoff_alt_m", minimum=0.0),
        method=method,
        max_deviation_m=reader.number(data, "max_deviation_m", minimum=0.0),
        corner_radius_m=corner,
    )


@dataclass(frozen=True, eq=False)
class Plan:
    """A problem, the planner's result and the trajectory flown (None before it was built)."""

    problem: PlanProblem
    result: PlanResult
    trajectory: Trajectory | None = None

    def __eq__(self, other: object) -> bool:
        """Equal when their dicts are: what the files would say."""
        return type(other) is type(self) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    @property
    def path_enu(self) -> np.ndarray:
        """The path flown, ``(k, 3)``: the trajectory's, else the planner's polyline."""
        return np.asarray(self.result.path_enu if self.trajectory is None else self.trajectory.path_enu, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "schema_version": SCHEMA_VERSION,
            "problem": self.problem.to_dict(),
            "result": self.result.to_dict(),
            "trajectory": None if self.trajectory is None else _trajectory_to_dict(self.trajectory),
        }

    @staticmethod
    def from_dict(data: Any) -> "Plan":
        """The inverse of :meth:`to_dict`; an unknown or old ``schema_version`` is a one-line error."""
        if not isinstance(data, Mapping) or data.get("format") != FORMAT:
            raise FileFormatError(f"a plan must be a JSON object with 'format': {FORMAT!r}")
        version = data.get("schema_version")
        if isinstance(version, bool) or version not in READABLE_SCHEMA_VERSIONS:
            raise FileFormatError(
                f"plan schema_version {version!r} is not supported: this tool reads versions "
                f"{', '.join(map(str, READABLE_SCHEMA_VERSIONS))} (re-plan with this version of pso-mission)"
            )
        trajectory = data.get("trajectory")
        return Plan(
            problem=PlanProblem.from_dict(data.get("problem"), "problem"),
            result=PlanResult.from_dict(data.get("result")),
            trajectory=None if trajectory is None else _trajectory_from_dict(trajectory),
        )


def plan_from_metadata(metadata: Mapping[str, Any] | None) -> Plan | None:
    """The plan a mission file's metadata carries (its ``"plan"``), or None for a foreign mission."""
    data = (metadata or {}).get("plan")
    if data is None:
        return None
    try:
        return Plan.from_dict(data)
    except FileFormatError as exc:
        raise FileFormatError(f"mission metadata: {exc}") from exc


# -- pieces shared by every reader -----------------------------------------------


def geopoint_to_dict(point: GeoPoint) -> dict[str, float]:
    return {"lat_deg": float(point.lat_deg), "lon_deg": float(point.lon_deg), "alt_m": float(point.alt_m)}


def geopoint_from_dict(data: Any, where: str = "origin") -> GeoPoint:
    """``{lat_deg, lon_deg[, alt_m]}`` to a GeoPoint; a FileFormatError naming ``where`` otherwise."""
    if not isinstance(data, Mapping):
        raise FileFormatError(f"{where} must be {{lat_deg, lon_deg, alt_m}}, got {data!r}")
    reader = _Reader(where)
    lat, lon = reader.number(data, "lat_deg"), reader.number(data, "lon_deg")
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise FileFormatError(f"{where} {lat:g},{lon:g} is out of range (latitude -90..90, longitude -180..180)")
    return GeoPoint(lat, lon, reader.number(data, "alt_m", 0.0))


def obstacle_to_dict(obstacle: Cylinder | Prism) -> dict[str, Any]:
    """An obstacle as ``{"type": "circle", "center", "radius", "height"}`` or a polygon."""
    if isinstance(obstacle, Cylinder):
        out: dict[str, Any] = {
            "type": "circle", "center": list(obstacle.center_m), "radius": obstacle.radius_m, "height": obstacle.height_m,
        }
    else:
        out = {"type": "polygon", "vertices": [list(v) for v in obstacle.vertices_m], "height": obstacle.height_m}
    if obstacle.name:
        out["name"] = obstacle.name
    if obstacle.base_m:
        out["base"] = obstacle.base_m
    return out


def obstacle_from_dict(spec: Any, where: str = "obstacle") -> Cylinder | Prism:
    """The inverse of :func:`obstacle_to_dict`, also reading ``square`` and ``rectangle``."""
    if not isinstance(spec, Mapping):
        raise FileFormatError(f"{where} must be an object, got {spec!r}")
    reader = _Reader(where)
    kind = spec.get("type")
    try:
        height = reader.number(spec, "height", minimum=0.0)
        name = str(spec.get("name", ""))
        base = reader.number(spec, "base", 0.0)
        if kind in ("circle", "cylinder"):
            return Cylinder(reader.vector(spec, "center", 2), reader.number(spec, "radius"), height, name, base)
        if kind == "square":
            return replace(square(reader.vector(spec, "center", 2), reader.number(spec, "radius"), height, name), base_m=base)
        if kind == "rectangle":
            return replace(
                rectangle(reader.vector(spec, "center", 2), reader.vector(spec, "size", 2), height, name), base_m=base
            )
        if kind in ("polygon", "prism"):
            vertices = spec.get("vertices")
            if not isinstance(vertices, list):
                raise FileFormatError(f"{reader.name('vertices')} must be a list of [x, y] pairs")
            return Prism(tuple(reader.vector({"vertices": v}, "vertices", 2) for v in vertices), height, name, base)
    except FileFormatError:
        raise
    except InputError as exc:
        raise FileFormatError(f"{where}: {exc}") from None
    raise FileFormatError(f"{where}: unknown type {kind!r}: use circle, cylinder, square, rectangle or polygon")


class _Reader:
    """Field readers whose errors name the field with its dotted path (``problem.start_enu``)."""

    def __init__(self, where: str) -> None:
        self.where = where

    def name(self, key: str, parent: str = "") -> str:
        """The dotted path of ``key``; a key that is not plain text is quoted (errors stay one line)."""
        key = key if key.isprintable() and not any(c.isspace() for c in key) else repr(key)
        return ".".join(part for part in (self.where, parent, key) if part)

    def fields(self, data: Any, allowed, kind: str, what: str) -> None:
        """Raise unless ``data`` is a JSON object holding only ``allowed`` keys; ``kind`` names
        such an object in the error ("a user"), ``what`` names this one ("users[0]")."""
        if not isinstance(data, Mapping):
            raise FileFormatError(f"{what} must be a JSON object")
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise FileFormatError(f"{self.name(unknown[0])} is not {kind} field: valid are "
                                  f"{', '.join(sorted(allowed))}")

    def number(self, data: Mapping, key: str, default: float | None = None, *, minimum: float | None = None,
               parent: str = "") -> float:
        if key not in data:
            if default is None:
                raise FileFormatError(f"missing {self.name(key, parent)}")
            return default
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise FileFormatError(f"{self.name(key, parent)} must be a finite number, got {value!r}")
        if minimum is not None and value < minimum:
            raise FileFormatError(f"{self.name(key, parent)} must be >= {minimum:g}, got {value!r}")
        return float(value)

    def vector(self, data: Mapping, key: str, n: int) -> tuple[float, ...]:
        value = data.get(key)
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise FileFormatError(f"{self.name(key)} must be a list of {n} numbers, got {value!r}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise FileFormatError(f"{self.name(key)} must hold finite numbers, got {value!r}")
            out.append(float(v))
        return tuple(out)

    def path(self, value: Any, key: str) -> np.ndarray:
        try:
            path = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            path = np.zeros((0,))
        if path.ndim != 2 or path.shape[1] != 3 or len(path) < 1 or not np.all(np.isfinite(path)):
            raise FileFormatError(f"{self.name(key)} must be a non-empty list of [x, y, z] numbers")
        return path

    def area(self, area: Any) -> tuple[tuple[float, float], tuple[float, float]] | None:
        if area is None:
            return None
        if not (isinstance(area, list) and len(area) == 2):
            raise FileFormatError(f"{self.name('area_m')} must be [[xmin, xmax], [ymin, ymax]]")
        xs = self.vector({"area_m": area[0]}, "area_m", 2)
        ys = self.vector({"area_m": area[1]}, "area_m", 2)
        if not (xs[0] < xs[1] and ys[0] < ys[1]):
            raise FileFormatError(f"{self.name('area_m')} must have xmin < xmax and ymin < ymax")
        return (xs, ys)

    def channel(self, spec: Any) -> ch.ChannelParams:
        """A preset name, ``{"preset": NAME, overrides...}`` or plain ChannelParams fields."""
        if spec is None:
            return ch.preset("default")
        if isinstance(spec, str):
            return self.wrap(ch.preset, spec)
        if not isinstance(spec, Mapping):
            raise FileFormatError(f"{self.name('channel')} must be a preset name or an object, got {spec!r}")
        spec = dict(spec)
        base = self.wrap(ch.preset, spec.pop("preset", "default"))
        known = {f.name for f in fields(ch.ChannelParams)}
        unknown = sorted(set(spec) - known)
        if unknown:
            raise FileFormatError(
                f"{self.name(unknown[0], parent='channel')} is not a channel parameter: valid are {', '.join(sorted(known))}"
            )
        values = {key: self.number(spec, key, parent="channel") for key in spec}
        return self.wrap(lambda v: base.with_(**v), values)

    def wrap(self, fn, value):
        """``fn(value)``, an InputError becoming a FileFormatError under this reader's path."""
        try:
            return fn(value)
        except FileFormatError:
            raise
        except InputError as exc:
            prefix = f"{self.where}." if self.where and exc.field else (f"{self.where}: " if self.where else "")
            raise FileFormatError(f"{prefix}{exc}", field=exc.field) from None


def _obstacle_name(world: World, index: int) -> str:
    name = world.obstacles[index].name
    return f"{index} ({name})" if name else str(index)


def _floats(values: Any) -> list:
    return np.asarray(values, dtype=float).tolist()


def _json_safe(value: Any) -> Any:
    """numpy scalars and arrays inside ``value`` as plain JSON values."""
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
