"""The simulated vehicle's answers to commands: takeoff, mode changes, mission start, land, RTL.

Each handler takes the state (the caller holds its lock) and a command's fields as
MAVSDK's JSON gives them, changes the state, and returns the MAV_RESULT to answer.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from pso_mission.mavlink.mission import Autopilot

from .config import SimConfig
from .modes import mode_from_custom
from .physics import MODE_HOLD, MODE_LAND, MODE_MISSION, MODE_READY, MODE_RTL, MODE_TAKEOFF, SimState

__all__ = ["takeoff", "set_mode", "enter_mode", "mission_start", "land", "rtl"]


def _number(value, default: float = float("nan")) -> float:
    """A COMMAND_LONG parameter from MAVSDK's JSON (NaN arrives as null)."""
    if value is None:
        return default
    value = float(value)
    return value if math.isfinite(value) else default


def takeoff(s: SimState, cfg: SimConfig, fields: dict) -> int:
    if not s.armed:
        return mavlink2.MAV_RESULT_DENIED
    if s.in_air:
        # ArduCopter refuses a take-off while flying; accepted, this sim dropped from the
        # serving altitude to the take-off altitude (seen on the second fly of #11).
        return mavlink2.MAV_RESULT_DENIED
    alt_m = cfg.takeoff_alt_m
    param7 = _number(fields.get("param7", fields.get("z")))
    if math.isfinite(param7):
        # PX4 takes AMSL, ArduPilot relative altitude.
        alt_m = param7 if cfg.autopilot is Autopilot.ARDUPILOT else param7 - cfg.home.alt_m
    s.takeoff_target_m = max(alt_m, 1.0)
    s.mode = MODE_TAKEOFF
    s.in_air = True
    return mavlink2.MAV_RESULT_ACCEPTED


def set_mode(s: SimState, cfg: SimConfig, fields: dict) -> int:
    """DO_SET_MODE: param2 is the custom (PX4: main) mode, param3 PX4's sub mode."""
    custom = round(_number(fields.get("param2"), 0.0))
    sub = round(_number(fields.get("param3"), 0.0))
    mode = mode_from_custom(cfg.autopilot, custom, sub)
    if mode is None:
        return mavlink2.MAV_RESULT_UNSUPPORTED
    return enter_mode(s, mode)


def mission_start(s: SimState, fields: dict) -> int:
    return enter_mode(s, MODE_MISSION)


def land(s: SimState, fields: dict) -> int:
    return enter_mode(s, MODE_LAND)


def rtl(s: SimState, fields: dict) -> int:
    return enter_mode(s, MODE_RTL)


def enter_mode(s: SimState, mode: str) -> int:
    if mode in (MODE_RTL, MODE_LAND) and not s.in_air:
        return mavlink2.MAV_RESULT_DENIED  # nothing to return from or land on the ground
    if mode == MODE_MISSION and not s.mission:
        return mavlink2.MAV_RESULT_DENIED  # AUTO with no mission is refused
    if mode in (MODE_MISSION, MODE_TAKEOFF) and not s.armed:
        return mavlink2.MAV_RESULT_DENIED
    if mode == MODE_HOLD and not s.in_air:
        s.mode = MODE_READY  # GUIDED on the ground: wait for takeoff
        return mavlink2.MAV_RESULT_ACCEPTED
    if mode == MODE_HOLD:
        s.hold = (s.lat_deg, s.lon_deg, s.alt_rel_m)
    if mode == MODE_MISSION:
        s.in_air = True
        s.reached_seq = -1
    s.mode = mode
    return mavlink2.MAV_RESULT_ACCEPTED
