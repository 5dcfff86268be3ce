"""MAVLink rewriting: make what MAVSDK's server plugins send look like the configured autopilot.

MAVSDK heartbeats as "generic"; these functions change such messages in place: the
heartbeat (autopilot, type, armed flag, custom mode), the home position's altitude, and the
position's ``time_boot_ms`` (the vehicle's simulated clock, as an autopilot stamps it).
(Mission items are answered by :mod:`.mission_protocol`, from the autopilot model.)
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from pso_mission.mavlink.mission import Autopilot
from pso_mission.model.geodesy import GeoPoint

__all__ = ["rewrite_heartbeat", "rewrite_home", "rewrite_position_time"]


def rewrite_heartbeat(msg, autopilot: Autopilot, *, armed: bool, custom: int, in_air: bool) -> None:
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
    msg.custom_mode = int(custom)


def rewrite_home(msg, home: GeoPoint) -> None:
    """telemetry_server drops the home altitude; send the vehicle's ``home`` (where it is now, altitude included)."""
    msg.latitude, msg.longitude = round(home.lat_deg * 1e7), round(home.lon_deg * 1e7)
    msg.altitude = round(home.alt_m * 1000.0)


def rewrite_position_time(msg, sim_time_s: float) -> None:
    """GLOBAL_POSITION_INT's ``time_boot_ms`` on the simulated clock (telemetry_server stamps the wall
    clock): at a speed-up the vehicle's time runs that much faster, as a sped-up SITL's does."""
    msg.time_boot_ms = int(round(sim_time_s * 1000.0)) & 0xFFFFFFFF
