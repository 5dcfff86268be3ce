"""The mission on the vehicle as a :class:`~pso_mission.mavlink.mission.Mission` a ground station can load.

What an autopilot reports is its own storage (AUTOPILOT-NOTES): ArduPilot's seq 0 is its
home; PX4 reports frame 3 as 6 (GLOBAL_RELATIVE_ALT_INT) and frame 0 as 5. The mission
is written back in the frames QGroundControl edits (0, 3), without ArduPilot's home item
(the ``.waypoints`` writer puts home on line 0 and the ``.plan`` writer into
``plannedHomePosition``), and the fence items become zones again.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

from pso_mission.errors import VehicleError
from pso_mission.mavlink.mission import Autopilot, FenceZone, MavCmd, MavFrame, Mission, MissionItem
from pso_mission.model.geodesy import GeoPoint

__all__ = ["download_mission", "mission_from_items", "zones_from_fence_items"]

_FRAMES_BACK = {MavFrame.GLOBAL_INT: MavFrame.GLOBAL, MavFrame.GLOBAL_RELATIVE_ALT_INT: MavFrame.GLOBAL_RELATIVE_ALT}


def zones_from_fence_items(items: Sequence[MissionItem]) -> tuple[FenceZone, ...]:
    """Fence items (polygon vertices in runs of param1 = vertex count, circles) as zones."""
    zones: list[FenceZone] = []
    k = 0
    items = list(items)
    while k < len(items):
        item = items[k]
        cmd = int(item.command)
        if cmd in (MavCmd.NAV_FENCE_CIRCLE_INCLUSION, MavCmd.NAV_FENCE_CIRCLE_EXCLUSION):
            zones.append(FenceZone(cmd == MavCmd.NAV_FENCE_CIRCLE_INCLUSION, center_deg=(item.lat_deg, item.lon_deg),
                                   radius_m=float(item.param1)))
            k += 1
        elif cmd in (MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            n = int(round(item.param1))
            run = items[k : k + n]
            if n < 3 or len(run) < n or any(int(i.command) != cmd for i in run):
                raise VehicleError(f"fence item {k}: a polygon of {n} vertices is not followed by {n} such items")
            zones.append(FenceZone(cmd == MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                   vertices_deg=tuple((i.lat_deg, i.lon_deg) for i in run)))
            k += n
        else:
            k += 1  # return points and other fence items are not zones
    return tuple(zones)


def mission_from_items(
    items: Sequence[MissionItem], autopilot: Autopilot, home: GeoPoint, fence: Sequence[MissionItem] = ()
) -> Mission:
    """A Mission from a download: ArduPilot's seq 0 (home) is dropped, frames 5/6 become 0/3, seq renumbered."""
    items = list(items)
    if autopilot is Autopilot.ARDUPILOT and items:
        first = items[0]
        if int(first.seq) == 0 and (first.x or first.y):
            home = GeoPoint(first.lat_deg, first.lon_deg, float(first.z))
        items = items[1:]
    out = []
    for seq, item in enumerate(items):
        frame = item.frame
        try:
            frame = _FRAMES_BACK.get(MavFrame(int(frame)), MavFrame(int(frame)))
        except ValueError:
            pass
        out.append(replace(item, seq=seq, frame=frame, current=1 if seq == 0 else 0))
    return Mission(items=tuple(out), home=home, fence=zones_from_fence_items(fence), autopilot=autopilot)


async def download_mission(link, *, fence: bool = False) -> Mission:
    """Download the vehicle's mission (and fence) through ``link`` (a :class:`~.link.VehicleLink`)."""
    items = await link.download_mission()
    fence_items = await link.download_fence() if fence else ()
    home = await link.home()
    return mission_from_items(items, link.autopilot, home, fence_items)
