"""MAVLink mission items: the one place raw MAVLink numbers appear, as named enums.

A :class:`Mission` is autopilot-neutral: ``items`` never contain the home position
(ArduPilot's seq 0 is added by the vehicle link and the ``.waypoints`` writer).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from typing import Mapping

from ..model.geodesy import GeoPoint

__all__ = [
    "MavCmd",
    "MavFrame",
    "MissionType",
    "MissionResult",
    "Px4MainMode",
    "Px4AutoMode",
    "CopterMode",
    "Autopilot",
    "VehicleType",
    "MissionItem",
    "FenceZone",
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
    NAV_CONTINUE_AND_CHANGE_ALT = 30
    NAV_LOITER_TO_ALT = 31
    NAV_SPLINE_WAYPOINT = 82
    NAV_VTOL_TAKEOFF = 84
    NAV_VTOL_LAND = 85
    NAV_GUIDED_ENABLE = 92
    NAV_PAYLOAD_PLACE = 94
    DO_SET_MODE = 176
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_RETURN_PATH_START = 188
    DO_LAND_START = 189
    DO_GO_AROUND = 191
    DO_SET_ROI_LOCATION = 195
    DO_SET_ROI = 201
    MISSION_START = 300
    COMPONENT_ARM_DISARM = 400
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


class MissionResult(enum.IntEnum):
    """MAV_MISSION_RESULT: the type of a MISSION_ACK."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class Px4MainMode(enum.IntEnum):
    """PX4's main flight mode (HEARTBEAT ``custom_mode`` bits 16-23)."""

    POSCTL = 3
    AUTO = 4


class Px4AutoMode(enum.IntEnum):
    """PX4's AUTO sub mode (HEARTBEAT ``custom_mode`` bits 24-31)."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class CopterMode(enum.IntEnum):
    """ArduCopter's flight modes (HEARTBEAT ``custom_mode``)."""

    STABILIZE = 0
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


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
