"""MAVLink mission items: the one place raw MAVLink numbers appear, as named enums.

A :class:`Mission` is autopilot-neutral: ``items`` never contain the home position
(ArduPilot's seq 0 is added by the vehicle link and the ``.waypoints`` writer).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from typing import Mapping

__all__ = [
    "MavCmd",
    "MavFrame",
    "MissionType",
    "Autopilot",
    "VehicleType",
    "MissionItem",
    "FenceZone",
    "GeoPoint",
    "Mission",
    "deg_to_e7",
    "e7_to_deg",
]


class MavCmd(enum.IntEnum):
    """MAV_CMD values used by pso-mission (common.xml)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_SPLINE_WAYPOINT = 82
    DO_CHANGE_SPEED = 178
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class MavFrame(enum.IntEnum):
    """MAV_FRAME values (common.xml)."""

    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    LOCAL_ENU = 4
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


class MissionType(enum.IntEnum):
    """MAV_MISSION_TYPE."""

    MISSION = 0
    FENCE = 1
    RALLY = 2


class Autopilot(str, enum.Enum):
    """Autopilot families whose mission rules differ."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"
    GENERIC = "generic"


class VehicleType(str, enum.Enum):
    MULTIROTOR = "multirotor"
    FIXED_WING = "fixed_wing"


def deg_to_e7(angle_deg: float) -> int:
    """Degrees to MAVLink's integer 1e-7 degrees, rounded to nearest (never truncated).

    >>> deg_to_e7(-35.36326155), deg_to_e7(0.0)
    (-353632616, 0)
    """
    return int(round(float(angle_deg) * 1e7))


def e7_to_deg(angle_e7: int) -> float:
    """MAVLink's integer 1e-7 degrees to degrees."""
    return int(angle_e7) / 1e7


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT, field for field.

    ``x``/``y`` are latitude/longitude in 1e-7 degrees for global frames, ``z`` the
    altitude in metres (relative to home in frame 3).
    """

    seq: int
    frame: MavFrame
    command: MavCmd
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: MissionType = MissionType.MISSION

    @property
    def lat_deg(self) -> float:
        return e7_to_deg(self.x)

    @property
    def lon_deg(self) -> float:
        return e7_to_deg(self.y)

    def with_seq(self, seq: int) -> "MissionItem":
        return replace(self, seq=seq)


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 position; ``alt_m`` is AMSL (metres)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


@dataclass(frozen=True)
class FenceZone:
    """A geofence zone: a polygon (``vertices_deg`` as (lat, lon) pairs) or a circle."""

    inclusion: bool
    vertices_deg: tuple[tuple[float, float], ...] = ()
    center_deg: tuple[float, float] | None = None
    radius_m: float = 0.0

    @property
    def is_circle(self) -> bool:
        return self.center_deg is not None


@dataclass(frozen=True)
class Mission:
    """An autopilot-neutral mission: items (no home), fence, rally points, home.

    ``metadata`` carries pso-mission's own facts (user position, requirement...) that
    the ``.plan`` file keeps and ``fly`` reads back.
    """

    items: tuple[MissionItem, ...]
    home: GeoPoint
    fence: tuple[FenceZone, ...] = ()
    rally: tuple[GeoPoint, ...] = ()
    autopilot: Autopilot = Autopilot.GENERIC
    vehicle_type: VehicleType = VehicleType.MULTIROTOR
    cruise_speed_m_s: float | None = None
    hover_speed_m_s: float | None = None
    metadata: Mapping[str, object] = field(default_factory=dict)
