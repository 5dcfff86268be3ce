"""Trajectory -> :class:`~pso_mission.mavlink.mission.Mission`: the MAVLink items and the fence.

Item order: NAV_TAKEOFF (vertical, at home), DO_CHANGE_SPEED (cruise speed), one
NAV_WAYPOINT (or NAV_SPLINE_WAYPOINT) per waypoint, the hold at the serving point
(NAV_LOITER_UNLIM, or NAV_LOITER_TIME with ``hold_s``), then optionally
NAV_RETURN_TO_LAUNCH or NAV_LAND. Positions are in frame 3 (GLOBAL_RELATIVE_ALT:
altitude above home), latitude and longitude rounded to 1e-7 degrees; with
``altitude_frame`` "amsl" in frame 0 (GLOBAL: above mean sea level, home's altitude
plus the local z) or "terrain" in frame 10 (GLOBAL_TERRAIN_ALT, ArduPilot only: above
the ground under each position, from the plan's terrain; docs/model.md §6a).

Where the autopilots differ (see AUTOPILOT-NOTES):

===================  ===========================  =================================
rule                 ArduPilot                    PX4 (and ``generic``)
===================  ===========================  =================================
home                 seq 0 (added on upload and   not an item
                     in ``.waypoints``)
DO_CHANGE_SPEED      frame 3                      frame 2 (MISSION)
RETURN_TO_LAUNCH     frame 3                      frame 2 (MISSION)
spline waypoints     NAV_SPLINE_WAYPOINT allowed  refused (InputError)
waypoint yaw         0 (ignored by Copter)        NaN: keep the yaw mode
===================  ===========================  =================================

``generic`` follows PX4's rules, which ArduPilot accepts too (frame 2 comes back as 0).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from .autopilot import model_for
from ..planning.contract import Plan
from ..errors import InputError
from ..model.geodesy import GeoPoint, enu_to_geodetic
from .mission import Autopilot, FenceZone, MavCmd, MavFrame, Mission, MissionItem, VehicleType, deg_to_e7
from ..planning.trajectory import CORNER_STOP_S
from ..model.world import Cylinder, World

__all__ = ["MissionOptions", "ThenAction", "AltitudeFrame", "build_mission", "item_alt_amsl_m", "fence_zones", "mission_metadata", "FENCE_GROWTH_FRACTION", "FENCE_MAX_ITEMS", "fence_item_count"]

#: Fence zones grow the obstacles by this fraction of the horizontal clearance, so they
#: sit strictly inside the band the path keeps clear (PX4 marks a mission with a
#: waypoint inside an exclusion zone invalid).
FENCE_GROWTH_FRACTION = 0.9
#: Fence items an autopilot can store, from its model (:mod:`pso_mission.mavlink.autopilot`; a
#: 39-zone city fence of 475 items was refused with TOO_MANY_MISSION_ITEMS on ArduCopter SITL).
FENCE_MAX_ITEMS = {a: model_for(a).fence_max_items for a in Autopilot}
#: PX4's geofence predicts where the vehicle would stop and fails safe (HOLD) when that
#: point is in a zone: seen on PX4 SITL with zones 0.5 m off a 10 m/s track. Zones keep
#: the braking distance v^2 / (2 a) plus a margin away from the track there.
PX4_BRAKING_M_S2 = 2.5
FENCE_STANDOFF_MARGIN_M = 2.0


def fence_standoff_m(autopilot: Autopilot, speed_m_s: float) -> float:
    """How far fence zones keep from the track: 0 on ArduPilot (it fences on entry only)."""
    if autopilot is Autopilot.ARDUPILOT:
        return 0.0
    return speed_m_s**2 / (2.0 * PX4_BRAKING_M_S2) + FENCE_STANDOFF_MARGIN_M


class AltitudeFrame(str, enum.Enum):
    """What a mission's altitudes are measured from."""

    RELATIVE = "relative"  # frame 3: above home
    AMSL = "amsl"  # frame 0: above mean sea level
    TERRAIN = "terrain"  # frame 10: above the ground under the position (ArduPilot)

    @property
    def mav_frame(self) -> MavFrame:
        return {"relative": MavFrame.GLOBAL_RELATIVE_ALT, "amsl": MavFrame.GLOBAL,
                "terrain": MavFrame.GLOBAL_TERRAIN_ALT}[self.value]

    def describe(self) -> str:
        return {
            "relative": "frame 3 (GLOBAL_RELATIVE_ALT), metres above home",
            "amsl": "frame 0 (GLOBAL), metres above mean sea level",
            "terrain": "frame 10 (GLOBAL_TERRAIN_ALT), metres above the ground under each position",
        }[self.value]


class ThenAction(str, enum.Enum):
    """What follows the hold (None: hold until the pilot acts)."""

    RTL = "rtl"
    LAND = "land"


@dataclass(frozen=True)
class MissionOptions:
    """How to turn a trajectory into items.

    speed_m_s: cruise speed (DO_CHANGE_SPEED, ground speed).
    hold_s: hold time at the serving point; None holds until told otherwise.
    then: "rtl", "land" or None, after the hold (needs ``hold_s``: an unlimited hold
      never ends).
    spline: NAV_SPLINE_WAYPOINT instead of NAV_WAYPOINT (ArduPilot only).
    fence: add exclusion zones for the obstacles.
    acceptance_radius_m: NAV_WAYPOINT param2. Autopilots switch to the next waypoint
      within this distance and round the corner inside it (PX4's default NAV_ACC_RAD is
      10 m): a small explicit radius keeps the flown corner near the checked one.
    """

    autopilot: Autopilot = Autopilot.GENERIC
    speed_m_s: float = 10.0
    hold_s: float | None = None
    then: ThenAction | str | None = None
    spline: bool = False
    fence: bool = False
    vehicle_type: VehicleType = VehicleType.MULTIROTOR
    acceptance_radius_m: float = 2.0
    max_fence_items: int | None = None
    altitude_frame: AltitudeFrame | str = "relative"

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "altitude_frame", AltitudeFrame(self.altitude_frame))
        except ValueError:
            valid = ", ".join(a.value for a in AltitudeFrame)
            raise InputError(
                f"mission.altitude_frame {self.altitude_frame!r} is unknown: use one of {valid}", field="mission.altitude_frame"
            ) from None
        try:
            object.__setattr__(self, "autopilot", Autopilot(self.autopilot))
        except ValueError:
            valid = ", ".join(a.value for a in Autopilot)
            raise InputError(f"mission.autopilot {self.autopilot!r} is unknown: use one of {valid}", field="mission.autopilot") from None
        if self.max_fence_items is not None and self.max_fence_items < 1:
            raise InputError(f"mission.max_fence_items {self.max_fence_items} must be at least 1", field="mission.max_fence_items")
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise InputError(f"mission.speed_m_s {self.speed_m_s!r} must be positive", field="mission.speed_m_s")
        if not (math.isfinite(self.acceptance_radius_m) and self.acceptance_radius_m >= 0):
            raise InputError(
                f"mission.acceptance_radius_m {self.acceptance_radius_m!r} must be zero or positive", field="mission.acceptance_radius_m"
            )
        if self.hold_s is not None and not (math.isfinite(self.hold_s) and self.hold_s > 0):
            raise InputError(f"mission.hold_s {self.hold_s!r} must be a positive number of seconds", field="mission.hold_s")
        if self.then is not None:
            try:
                object.__setattr__(self, "then", ThenAction(self.then))
            except ValueError:
                valid = ", ".join(t.value for t in ThenAction)
                raise InputError(f"mission.then {self.then!r} is unknown: use one of {valid}", field="mission.then") from None
        if self.then is not None and self.hold_s is None:
            raise InputError(
                f"mission.then {self.then.value} never runs after an unlimited hold: give mission.hold_s SECONDS too", field="mission.then"
            )
        if self.altitude_frame is AltitudeFrame.TERRAIN and self.autopilot is not Autopilot.ARDUPILOT:
            raise InputError(
                "mission.altitude_frame terrain (frame 10) is flown by ArduPilot only (PX4 refuses the frame): "
                "add mission.autopilot ardupilot or use mission.altitude_frame relative or amsl",
                field="mission.altitude_frame",
            )
        if self.spline and not model_for(self.autopilot).supports_splines:
            raise InputError(
                "mission.spline (NAV_SPLINE_WAYPOINT) is supported by ArduPilot only: add mission.autopilot ardupilot "
                "or drop mission.spline",
                field="mission.spline",
            )


def item_alt_amsl_m(item: MissionItem, home_alt_m: float, ground_amsl_m=None) -> float:
    """A stored or uploaded item's altitude AMSL, read in its own frame: AMSL itself
    (frames 0/5), the ground under it plus its height (frames 10/11: ``ground_amsl_m(lat,
    lon) -> metres AMSL``, e.g. from the plan's terrain), else relative to home
    (``home_alt_m`` AMSL). Raises InputError for a terrain frame without a ground."""
    frame = int(item.frame)
    if frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT):
        return float(item.z)
    if frame in (MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT):
        if ground_amsl_m is None:
            raise InputError(
                f"mission item {item.seq} is in frame {frame} (above terrain): fly it with the plan that carries "
                "its terrain (plan --terrain FILE --altitude-frame terrain)", field="mission.altitude_frame")
        return float(ground_amsl_m(item.lat_deg, item.lon_deg)) + float(item.z)
    return home_alt_m + float(item.z)


def _geo(points_enu: np.ndarray, origin: GeoPoint, home: GeoPoint, frame: AltitudeFrame = AltitudeFrame.RELATIVE,
         ground_m: np.ndarray | None = None) -> list[tuple[int, int, float]]:
    """(x_e7, y_e7, z in ``frame``) of each local point ``(n, 3)``.

    ground_m: (n,) ground under each point relative to the origin (frame "terrain").
    Heights are the local z itself (height above the origin's level), not the ellipsoidal
    height of the tangent-plane point, which rises by d^2 / 2R away from the origin (7 mm
    at 300 m): a level leg must stay at exactly one altitude, or PX4 main's smoother hunts
    for the centimetre steps (AUTOPILOT-NOTES).
    """
    points = np.asarray(points_enu, dtype=float).reshape(-1, 3)
    geo = enu_to_geodetic(points, origin)
    amsl = origin.alt_m + points[:, 2]
    if frame is AltitudeFrame.RELATIVE:
        alts = amsl - home.alt_m
    elif frame is AltitudeFrame.AMSL:
        alts = amsl
    else:
        alts = points[:, 2] - np.asarray(ground_m, dtype=float)
    # Centimetres: below any clearance, and files stay readable.
    return [(deg_to_e7(lat), deg_to_e7(lon), round(float(alt), 2)) for (lat, lon, _), alt in zip(geo, alts)]


def build_mission(
    path_enu: np.ndarray,
    origin: GeoPoint,
    options: MissionOptions = MissionOptions(),
    *,
    world: World | None = None,
    metadata: Mapping[str, Any] | None = None,
    holds_s: Mapping[int, float] | None = None,
    corner_radius_m: np.ndarray | None = None,
) -> Mission:
    """The mission that flies ``path_enu`` (k, 3) of a :class:`~pso_mission.planning.trajectory.Trajectory`.

    ``path_enu[0]`` is home (on the ground), ``path_enu[1]`` the top of the vertical
    take-off, the last point the hold position. ``world`` gives the fence zones (with
    ``options.fence``) and refuses a landing on an obstacle. ``corner_radius_m`` (k,) is
    the trajectory's per-point corner radius (:attr:`Trajectory.corner_radius_m`): a
    waypoint with 0 gets a hold of ``CORNER_STOP_S`` so the vehicle stops on it.

    ``holds_s`` (a tour of several users, :mod:`pso_mission.multi`): path index ->
    seconds; those points become NAV_LOITER_TIME items, and the last point is a plain
    waypoint unless it is one of them (``options.hold_s`` is then not used).
    """
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    if len(path) < 2 or not np.all(np.isfinite(path)):
        raise InputError("a mission needs a finite path of at least a home and a take-off point")
    if not np.any(path[0]):
        home = origin  # exactly: no round-off from the projection
    else:
        home_lat, home_lon, _ = enu_to_geodetic(path[:1], origin)[0]
        home = GeoPoint(float(home_lat), float(home_lon), round(float(origin.alt_m + path[0, 2]), 3))
    frame = options.altitude_frame
    ground = world.ground_m(path) if world is not None else np.zeros(len(path))
    positions = _geo(path, origin, home, frame, ground)
    autopilot = options.autopilot
    yaw = 0.0 if autopilot is Autopilot.ARDUPILOT else math.nan
    items: list[MissionItem] = []

    def add(command: MavCmd, frame: MavFrame, *params: float, at: tuple[int, int, float] | None = None) -> None:
        p = list(params) + [0.0] * (4 - len(params))
        x, y, z = at if at is not None else (0, 0, 0.0)
        items.append(MissionItem(len(items), frame, command, param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z))

    rel = frame.mav_frame
    takeoff = positions[1]
    add(MavCmd.NAV_TAKEOFF, rel, 0.0, 0.0, 0.0, yaw, at=(positions[0][0], positions[0][1], takeoff[2]))
    # param1 1 = ground speed; param3 -1 = throttle unchanged; param4 0 = absolute speed.
    add(MavCmd.DO_CHANGE_SPEED, model_for(autopilot).do_frame, 1.0, options.speed_m_s, -1.0, 0.0)
    waypoint = MavCmd.NAV_SPLINE_WAYPOINT if options.spline else MavCmd.NAV_WAYPOINT
    radius = options.acceptance_radius_m if waypoint is MavCmd.NAV_WAYPOINT else 0.0
    corners = None if corner_radius_m is None else np.asarray(corner_radius_m, dtype=float).reshape(-1)
    if corners is not None and len(corners) != len(path):
        raise InputError(f"corner_radius_m has {len(corners)} values for a path of {len(path)} points")
    for index, position in enumerate(positions[2:-1], start=2):
        if holds_s and index in holds_s:
            add(MavCmd.NAV_LOITER_TIME, rel, float(holds_s[index]), 0.0, 0.0, 0.0, at=position)
        elif corners is not None and corners[index] == 0:
            # The rounded corner would enter the clearance: stop on the waypoint
            # (a hold makes both autopilots fly to it instead of cutting the corner).
            add(waypoint, rel, CORNER_STOP_S, radius, 0.0, yaw, at=position)
        else:
            add(waypoint, rel, 0.0, radius, 0.0, yaw, at=position)
    hold = positions[-1]
    last = len(positions) - 1
    if holds_s is not None:
        if last in holds_s:
            add(MavCmd.NAV_LOITER_TIME, rel, float(holds_s[last]), 0.0, 0.0, 0.0, at=hold)
        else:
            add(waypoint, rel, 0.0, radius, 0.0, yaw, at=hold)
    elif options.hold_s is None:
        add(MavCmd.NAV_LOITER_UNLIM, rel, 0.0, 0.0, 0.0, yaw, at=hold)
    else:
        # param3 0 = loiter radius default; param4 (exit xtrack) 0 for multirotors.
        add(MavCmd.NAV_LOITER_TIME, rel, float(options.hold_s), 0.0, 0.0, 0.0, at=hold)
    if options.then == ThenAction.RTL:
        add(MavCmd.NAV_RETURN_TO_LAUNCH, model_for(autopilot).do_frame)
    elif options.then == ThenAction.LAND:
        below = np.array([[path[-1, 0], path[-1, 1], float(ground[-1])]])
        if world is not None:
            # The landing spot is on the ground: only the buildings can be in its way.
            if world.without_terrain().points_blocked(below)[0]:
                raise InputError(
                    "mission.then land would land on or within the clearance of an obstacle below the serving point: "
                    "use mission.then rtl",
                    field="mission.then",
                )
        # On the ground, exactly: the ground's height in the mission's frame.
        land_z = {AltitudeFrame.RELATIVE: round(float(ground[-1]) + origin.alt_m - home.alt_m, 2),
                  AltitudeFrame.AMSL: round(float(ground[-1]) + origin.alt_m, 2), AltitudeFrame.TERRAIN: 0.0}[frame]
        add(MavCmd.NAV_LAND, rel, 0.0, 0.0, 0.0, yaw, at=(hold[0], hold[1], land_z))
    budget = options.max_fence_items if options.max_fence_items is not None else FENCE_MAX_ITEMS[options.autopilot]
    standoff = fence_standoff_m(options.autopilot, options.speed_m_s)
    fence = (
        fence_zones(world, origin, path, max_items=budget, standoff_m=standoff)
        if (options.fence and world is not None)
        else ()
    )
    return Mission(
        items=tuple(items),
        home=home,
        fence=fence,
        autopilot=autopilot,
        vehicle_type=options.vehicle_type,
        cruise_speed_m_s=options.speed_m_s,
        hover_speed_m_s=options.speed_m_s,
        metadata=dict(metadata or {}),
    )


def fence_item_count(zone: FenceZone) -> int:
    """Mission items a zone takes: one per polygon vertex, one per circle."""
    return 1 if zone.is_circle else len(zone.vertices_deg)


def _min_convex_angle_rad(vertices: np.ndarray) -> float:
    """Smallest interior angle at a convex vertex of a polygon (any orientation)."""
    v = vertices if Polygon(vertices).exterior.is_ccw else vertices[::-1]
    prev, nxt = np.roll(v, 1, axis=0) - v, np.roll(v, -1, axis=0) - v
    cross = prev[:, 0] * nxt[:, 1] - prev[:, 1] * nxt[:, 0]
    angle = np.arctan2(np.abs(cross), np.einsum("ij,ij->i", prev, nxt))
    convex = cross < 0  # turning left on a CCW ring
    return float(angle[convex].min()) if np.any(convex) else math.pi


def _swept_track(xy: np.ndarray, reach_m: float):
    """The ground track with every leg carried on ``reach_m`` past its end.

    At a corner, PX4's geofence predicts the vehicle running on straight ahead.
    """
    from shapely.geometry import MultiLineString

    legs = []
    for a, b in zip(xy[:-1], xy[1:]):
        length = float(np.hypot(*(b - a)))
        end = b + (b - a) / length * reach_m if length > 1e-9 else b
        legs.append([tuple(a), tuple(end)])
    return MultiLineString(legs) if legs else Point(xy[0])


def fence_zones(
    world: World,
    origin: GeoPoint,
    path_enu: np.ndarray | None = None,
    *,
    max_items: int | None = None,
    standoff_m: float = 0.0,
) -> tuple[FenceZone, ...]:
    """Exclusion zones around the obstacles, inside ``FENCE_GROWTH_FRACTION`` of the clearance.

    Circles grow by that fraction; polygons keep their vertex count (a mitre offset,
    shrunk so that even the sharpest corner's tip stays within that fraction). A 2-D
    fence would forbid flying over an obstacle, so an obstacle whose zone the path's
    ground track crosses gets no zone. A zone nearer the track than ``standoff_m`` is
    shrunk (into the obstacle) until it is that far, or dropped if nothing is left.
    With ``max_items``, the zones nearest the track are kept until the autopilot's fence
    storage is full. Polygons come first, then
    circles, the order a ``.plan`` file keeps them in.
    """
    grow_m = FENCE_GROWTH_FRACTION * world.clearance.horizontal_m
    track = None
    if path_enu is not None:
        xy = np.asarray(path_enu, dtype=float).reshape(-1, 3)[:, :2]
        track = LineString(xy) if len(xy) > 1 else Point(xy[0])
    ahead = track if (track is None or standoff_m <= 0) else _swept_track(xy, standoff_m)
    candidates: list[tuple[float, FenceZone]] = []
    for obstacle in world.obstacles:
        if isinstance(obstacle, Cylinder):
            radius_m = obstacle.radius_m + grow_m
            shape = Point(obstacle.center_m).buffer(radius_m, quad_segs=16)
        else:
            vertices = np.asarray(obstacle.vertices_m, dtype=float)
            shape = Polygon(vertices)
            offset_m = grow_m * math.sin(_min_convex_angle_rad(vertices) / 2.0)
            if offset_m > 0:
                shape = shape.buffer(offset_m, join_style="mitre", mitre_limit=10.0)
        if track is not None and shape.intersects(track):
            continue
        distance_m = 0.0 if track is None else float(shape.distance(ahead))
        if track is not None and distance_m < standoff_m:
            shrink_m = standoff_m - distance_m
            if isinstance(obstacle, Cylinder):
                radius_m -= shrink_m
                if radius_m <= 0:
                    continue
            else:
                shape = shape.buffer(-shrink_m, join_style="mitre", mitre_limit=10.0)
                if shape.is_empty or shape.geom_type != "Polygon" or shape.distance(ahead) < standoff_m - 1e-6:
                    continue
            distance_m = standoff_m
        if isinstance(obstacle, Cylinder):
            lat, lon, _ = enu_to_geodetic(np.array([[*obstacle.center_m, 0.0]]), origin)[0]
            zone = FenceZone(False, center_deg=(round(float(lat), 7), round(float(lon), 7)), radius_m=radius_m)
        else:
            ring = np.asarray(shapely.get_coordinates(shape.exterior))[:-1]
            geo = enu_to_geodetic(np.column_stack([ring, np.zeros(len(ring))]), origin)
            # 1e-7 degrees (< 1 cm) as the mission items; the zone stays well inside the clearance.
            zone = FenceZone(False, vertices_deg=tuple((round(float(a), 7), round(float(b), 7)) for a, b, _ in geo))
        candidates.append((distance_m, zone))
    zones: list[FenceZone] = []
    used = 0
    for _, zone in sorted(candidates, key=lambda c: c[0]):
        cost = fence_item_count(zone)
        if max_items is not None and used + cost > max_items:
            continue
        zones.append(zone)
        used += cost
    return tuple(sorted(zones, key=lambda zone: zone.is_circle))


def mission_metadata(plan: Plan, **extra: Any) -> dict[str, Any]:
    """The metadata a mission file keeps (in the ``.plan`` or the ``.waypoints`` sidecar).

    ``{"plan": plan.to_dict()}``: the plan contract, unchanged, which ``fly`` reads back
    with :func:`pso_mission.planning.contract.plan_from_metadata`; ``extra`` adds facts the
    contract does not hold yet (the several users of :mod:`pso_mission.multi`).
    """
    return {"plan": plan.to_dict(), **extra}
