"""The simulated vehicle's answers to commands: takeoff, mode changes, mission start, land, RTL, arming.

Each handler takes the state (the caller holds its lock) and a command's fields as
MAVSDK's JSON gives them, changes the state, and returns the MAV_RESULT to answer.
Arming and home follow the autopilot model (:mod:`pso_mission.mavlink.autopilot`):
:func:`arm_refusal` and :func:`update_home`.
"""

from __future__ import annotations

import math

import pymap3d
from pymavlink.dialects.v20 import common as mavlink2

from pso_mission.mavlink.autopilot import model_for
from pso_mission.mavlink.mission import Autopilot
from pso_mission.model.geodesy import GeoPoint

from .config import SimConfig
from .modes import custom_mode, mode_from_custom, reported_custom_mode
from .physics import MODE_HOLD, MODE_LAND, MODE_MISSION, MODE_READY, MODE_RTL, MODE_TAKEOFF, SimState

__all__ = ["takeoff", "set_mode", "enter_mode", "mission_start", "land", "rtl", "arm_refusal", "armed", "home", "update_home"]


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
    result = enter_mode(s, mode, cfg)
    if result == mavlink2.MAV_RESULT_ACCEPTED and cfg.autopilot is Autopilot.ARDUPILOT:
        # Several Copter modes are one simulator mode (GUIDED, LOITER, BRAKE: hold); report
        # the one asked for, which decides whether the vehicle can arm.
        s.custom_mode = (custom, s.mode)
    return result


def mission_start(s: SimState, cfg: SimConfig, fields: dict) -> int:
    return enter_mode(s, MODE_MISSION, cfg)


def land(s: SimState, cfg: SimConfig, fields: dict) -> int:
    return enter_mode(s, MODE_LAND, cfg)


def rtl(s: SimState, cfg: SimConfig, fields: dict) -> int:
    return enter_mode(s, MODE_RTL, cfg)


def enter_mode(s: SimState, mode: str, cfg: SimConfig | None = None) -> int:
    if mode in (MODE_RTL, MODE_LAND) and not s.in_air:
        if cfg is not None and cfg.autopilot is Autopilot.ARDUPILOT and not s.armed:
            # ArduCopter switches a landed, disarmed vehicle to RTL or LAND (seen on SITL)
            # and stays there: it cannot arm in either.
            s.mode, s.landed_in = MODE_READY, None
            s.custom_mode = (custom_mode(cfg.autopilot, mode), MODE_READY)
            return mavlink2.MAV_RESULT_ACCEPTED
        return mavlink2.MAV_RESULT_DENIED  # nothing to return from or land on the ground
    if mode == MODE_MISSION and not s.mission:
        return mavlink2.MAV_RESULT_DENIED  # AUTO with no mission is refused
    if mode in (MODE_MISSION, MODE_TAKEOFF) and not s.armed:
        return mavlink2.MAV_RESULT_DENIED
    s.landed_in, s.custom_mode = None, None
    if mode in (MODE_RTL, MODE_LAND) and s.mode not in (MODE_RTL, MODE_LAND):
        s.mode_before_landing = s.mode
    if mode == MODE_HOLD and not s.in_air:
        s.mode = MODE_READY  # GUIDED on the ground: wait for takeoff
        return mavlink2.MAV_RESULT_ACCEPTED
    if mode == MODE_HOLD:
        s.hold = (s.lat_deg, s.lon_deg, s.alt_rel_m)
    if mode == MODE_MISSION:
        if s.disarmed_since_start and cfg is not None:
            # The autopilot's rule for where a mission starts after the vehicle disarmed.
            s.current_seq = model_for(cfg.autopilot).start_seq(s.current_seq, len(s.mission))
        s.disarmed_since_start = False
        s.in_air = True
        s.reached_seq = -1
    s.mode = mode
    return mavlink2.MAV_RESULT_ACCEPTED


# ---------------------------------------------------------------- arming and home
def arm_refusal(s: SimState, cfg: SimConfig) -> str | None:
    """The text an arm request is refused with in the vehicle's present mode (the model's rule); None if it arms."""
    if s.armed:
        return None
    return model_for(cfg.autopilot).arm_refusal(reported_custom_mode(s, cfg.autopilot))


def home(s: SimState, cfg: SimConfig) -> GeoPoint:
    """The vehicle's home now (on the ground, at the configured home's altitude)."""
    if s.home_lat_lon_deg is None:
        return cfg.home
    return GeoPoint(s.home_lat_lon_deg[0], s.home_lat_lon_deg[1], cfg.home.alt_m)


def armed(s: SimState, cfg: SimConfig) -> None:
    """The vehicle just armed: home moves to where it stands (PX4 and ArduPilot both reset it at arming)."""
    s.armed = True
    s.landed_in = None
    if not s.in_air:
        s.home_lat_lon_deg = (s.lat_deg, s.lon_deg)


def update_home(s: SimState, cfg: SimConfig) -> bool:
    """Move home as the autopilot does while the vehicle is landed and disarmed; True if it moved.

    PX4 moves it to a landed, disarmed vehicle standing more than the model's
    ``home_follows_landed_m`` from it (it landed elsewhere); ArduPilot keeps it.
    """
    limit_m = model_for(cfg.autopilot).home_follows_landed_m
    if limit_m is None or s.armed or s.in_air:
        return False
    here = home(s, cfg)
    e, n, _u = pymap3d.geodetic2enu(s.lat_deg, s.lon_deg, here.alt_m, here.lat_deg, here.lon_deg, here.alt_m)
    if math.hypot(e, n) <= limit_m:
        return False
    s.home_lat_lon_deg = (s.lat_deg, s.lon_deg)
    return True
