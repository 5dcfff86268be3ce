"""MAVLink rewriting: make what MAVSDK's server plugins send look like the configured autopilot.

MAVSDK heartbeats as "generic" and echoes items as it received them; these functions
change such messages in place: the heartbeat (autopilot, type, armed flag, custom mode),
the home position's altitude, and each mission item as that autopilot stores it.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from pso_mission.mission import Autopilot, MavCmd, MavFrame

from .config import SimConfig
from .modes import custom_mode

__all__ = ["rewrite_heartbeat", "rewrite_home", "rewrite_stored_item", "rewrite_px4_frame"]

_APM_POSITIONAL = {
    MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TURNS, MavCmd.NAV_LOITER_TIME,
    MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF, MavCmd.NAV_SPLINE_WAYPOINT,
}


def rewrite_heartbeat(msg, autopilot: Autopilot, *, armed: bool, mode: str, in_air: bool) -> None:
    msg.type = mavlink2.MAV_TYPE_QUADROTOR
    base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    msg.base_mode = base
    msg.system_status = mavlink2.MAV_STATE_ACTIVE if in_air else mavlink2.MAV_STATE_STANDBY
    if autopilot is Autopilot.ARDUPILOT:
        msg.autopilot = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
    else:
        msg.autopilot = mavlink2.MAV_AUTOPILOT_PX4
    msg.custom_mode = custom_mode(autopilot, mode)


def rewrite_home(msg, cfg: SimConfig) -> None:
    """telemetry_server drops the home altitude; send the configured one."""
    home = cfg.home
    msg.latitude, msg.longitude = round(home.lat_deg * 1e7), round(home.lon_deg * 1e7)
    msg.altitude = round(home.alt_m * 1000.0)


def rewrite_px4_frame(msg) -> None:
    msg.frame = {0: 5, 3: 6}.get(msg.frame, msg.frame)


def rewrite_stored_item(msg, cfg: SimConfig) -> None:
    """Report an item as the configured autopilot stores it (see AUTOPILOT-NOTES)."""
    if cfg.autopilot is Autopilot.ARDUPILOT:
        msg.current = 0
        for name in ("param1", "param2", "param3", "param4", "z"):
            if math.isnan(getattr(msg, name)):
                setattr(msg, name, 0.0)
        if msg.frame in (MavFrame.MISSION, MavFrame.GLOBAL_INT):
            msg.frame = MavFrame.GLOBAL
        if msg.command not in _APM_POSITIONAL:
            # ArduPilot keeps no position (and so no frame) for DO_ commands.
            msg.frame, msg.x, msg.y, msg.z = MavFrame.GLOBAL, 0, 0, 0.0
        if msg.seq == 0:
            home = cfg.home
            msg.frame = MavFrame.GLOBAL
            msg.command = MavCmd.NAV_WAYPOINT
            msg.param1 = msg.param2 = msg.param3 = msg.param4 = 0.0
            msg.x = round(home.lat_deg * 1e7)
            msg.y = round(home.lon_deg * 1e7)
            msg.z = home.alt_m
    else:
        rewrite_px4_frame(msg)
        if msg.command == MavCmd.NAV_TAKEOFF:
            msg.param1 = 0.0
        if msg.command == MavCmd.NAV_WAYPOINT:
            msg.param3 = 0.0
