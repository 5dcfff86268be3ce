"""Item adaptation: an autopilot-neutral mission as the exact item list one autopilot accepts.

:func:`adapt_items` turns a :class:`~pso_mission.mavlink.mission.Mission` into the
MISSION_ITEM_INT list to upload (ArduPilot: seq 0 is home, takeoff first; PX4:
``DO_CHANGE_SPEED``/RTL in frame 2, no splines, hold in frame 3); :func:`fence_items`
does the same for the geofence; :func:`serving_index` finds the serving point.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

from pso_mission.mavlink.autopilot import model_for
from pso_mission.errors import InputError
from pso_mission.mavlink.mission import Autopilot, FenceZone, MavCmd, MavFrame, Mission, MissionItem, MissionType, deg_to_e7

__all__ = ["adapt_items", "fence_items", "serving_index", "is_positional"]

_POSITIONAL = (
    MavCmd.NAV_WAYPOINT,
    MavCmd.NAV_SPLINE_WAYPOINT,
    MavCmd.NAV_LOITER_UNLIM,
    MavCmd.NAV_LOITER_TIME,
    MavCmd.NAV_LOITER_TURNS,
    MavCmd.NAV_TAKEOFF,
    MavCmd.NAV_LAND,
)


def is_positional(item: MissionItem) -> bool:
    return item.command in _POSITIONAL and not (item.x == 0 and item.y == 0)


def adapt_items(mission: Mission, autopilot: Autopilot) -> tuple[MissionItem, ...]:
    """The MISSION_ITEM_INT list to upload to ``autopilot``: seq 0..n-1, first item current.

    ArduPilot: a home item (frame 0, AMSL) is seq 0, and a takeoff item comes first after
    it (one is inserted at the first waypoint's altitude if the mission has none).
    PX4 and generic: ``DO_CHANGE_SPEED`` and RTL go to frame 2, splines become plain
    waypoints, an unlimited loiter in frame 2 gets frame 3 and the previous position.
    Terrain frames go to ArduPilot only (it flies them over its own terrain data, which
    it must have: TERRAIN_ENABLE and the tiles on its card or from the ground station;
    without, its terrain failsafe returns it home); for PX4 they are refused (``InputError``).

    >>> from pso_mission.mavlink.mission import Mission
    >>> from pso_mission.model.geodesy import GeoPoint
    >>> adapt_items(Mission(items=(), home=GeoPoint(0, 0)), Autopilot.PX4)
    ()
    """
    items = [replace(i, mission_type=MissionType.MISSION) for i in mission.items]
    for item in items:
        if item.frame in (MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT) and autopilot is not Autopilot.ARDUPILOT:
            raise InputError(
                f"mission item {item.seq} uses a terrain frame ({int(item.frame)}), which only ArduPilot flies: "
                "plan with --altitude-frame relative or amsl"
            )
    model = model_for(autopilot)
    if model.takeoff_first and items and items[0].command != MavCmd.NAV_TAKEOFF:
        first = next((i for i in items if is_positional(i)), None)
        alt_m = first.z if first is not None else 10.0
        items.insert(0, MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_TAKEOFF, z=alt_m))
    if not model.home_at_seq0:
        last_position: tuple[int, int] | None = None
        adapted = []
        for item in items:
            if item.command in (MavCmd.DO_CHANGE_SPEED, MavCmd.NAV_RETURN_TO_LAUNCH):
                item = replace(item, frame=model.do_frame)
            elif item.command == MavCmd.NAV_SPLINE_WAYPOINT and not model.supports_splines:
                item = replace(item, command=MavCmd.NAV_WAYPOINT)
            elif item.command == MavCmd.NAV_LOITER_UNLIM and item.frame == MavFrame.MISSION:
                x, y = (item.x, item.y) if (item.x or item.y) else (last_position or (0, 0))
                item = replace(item, frame=MavFrame.GLOBAL_RELATIVE_ALT, x=x, y=y)
            elif item.command == MavCmd.NAV_TAKEOFF and item.x == 0 and item.y == 0:
                # ArduPilot reads 0, 0 as "here"; PX4 SITL flew off towards 0 N, 0 E
                # ("First waypoint far away from home") and refused the mission: take off at home.
                item = replace(item, x=deg_to_e7(mission.home.lat_deg), y=deg_to_e7(mission.home.lon_deg))
            if is_positional(item):
                last_position = (item.x, item.y)
            adapted.append(item)
        items = adapted
    elif items:
        items.insert(0, model.home_item(mission.home))
    return tuple(
        replace(item, seq=seq, current=1 if seq == 0 else 0) for seq, item in enumerate(items)
    )


def fence_items(fence: Sequence[FenceZone]) -> tuple[MissionItem, ...]:
    """Fence zones as MISSION_ITEM_INTs of mission type FENCE (frame 0, as QGC sends them).

    >>> z = FenceZone(inclusion=False, center_deg=(47.0, 8.0), radius_m=20.0)
    >>> [(i.command.name, i.param1) for i in fence_items([z])]
    [('NAV_FENCE_CIRCLE_EXCLUSION', 20.0)]
    """
    out: list[MissionItem] = []
    for zone in fence:
        if zone.is_circle:
            if not zone.radius_m > 0:
                raise InputError(f"fence circle radius must be positive, got {zone.radius_m}")
            cmd = MavCmd.NAV_FENCE_CIRCLE_INCLUSION if zone.inclusion else MavCmd.NAV_FENCE_CIRCLE_EXCLUSION
            lat, lon = zone.center_deg
            out.append(
                MissionItem(len(out), MavFrame.GLOBAL, cmd, param1=float(zone.radius_m),
                            x=deg_to_e7(lat), y=deg_to_e7(lon), mission_type=MissionType.FENCE)
            )
        else:
            if len(zone.vertices_deg) < 3:
                raise InputError(f"fence polygon needs at least 3 vertices, got {len(zone.vertices_deg)}")
            cmd = (
                MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION if zone.inclusion
                else MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            )
            for lat, lon in zone.vertices_deg:
                out.append(
                    MissionItem(len(out), MavFrame.GLOBAL, cmd, param1=float(len(zone.vertices_deg)),
                                x=deg_to_e7(lat), y=deg_to_e7(lon), mission_type=MissionType.FENCE)
                )
    return tuple(replace(i, current=0) for i in out)


def serving_index(items: Sequence[MissionItem]) -> int:
    """Index of the serving point in an uploaded list: the last positional item.

    >>> serving_index([MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, x=1, y=1)])
    0
    """
    for index in range(len(items) - 1, -1, -1):
        item = items[index]
        if is_positional(item) and item.command not in (MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF):
            return index
    raise InputError("the mission has no waypoint to serve from")

