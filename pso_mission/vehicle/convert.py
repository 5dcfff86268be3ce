"""Conversion between :class:`~pso_mission.mavlink.mission.MissionItem` and MAVSDK's ``mission_raw`` items."""

from __future__ import annotations

from pso_mission.mavlink.mission import MavCmd, MavFrame, MissionItem, MissionType

__all__ = ["to_mavsdk", "from_mavsdk"]


def to_mavsdk(item: MissionItem):
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    return RawItem(
        int(item.seq), int(item.frame), int(item.command), int(item.current), int(item.autocontinue),
        float(item.param1), float(item.param2), float(item.param3), float(item.param4),
        int(item.x), int(item.y), float(item.z), int(item.mission_type),
    )


def from_mavsdk(raw) -> MissionItem:
    def enum_or_int(enum_type, value):
        try:
            return enum_type(int(value))
        except ValueError:
            return int(value)

    return MissionItem(
        seq=int(raw.seq), frame=enum_or_int(MavFrame, raw.frame), command=enum_or_int(MavCmd, raw.command),
        current=int(raw.current), autocontinue=int(raw.autocontinue),
        param1=float(raw.param1), param2=float(raw.param2), param3=float(raw.param3), param4=float(raw.param4),
        x=int(raw.x), y=int(raw.y), z=float(raw.z), mission_type=enum_or_int(MissionType, raw.mission_type),
    )
