"""The simulated vehicle's state and kinematics: straight lines at the commanded speed.

It flies the stored mission item by item: horizontal speed from ``DO_CHANGE_SPEED``
within the climb and descent limits, a hold at ``NAV_LOITER_UNLIM``, RTL and land.
Nothing here knows about MAVLink or MAVSDK; the caller holds the state's lock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pymap3d

from pso_mission.mission import Autopilot, MavCmd

from .config import SimConfig

__all__ = [
    "StoredItem",
    "SimState",
    "MODE_READY",
    "MODE_TAKEOFF",
    "MODE_HOLD",
    "MODE_MISSION",
    "MODE_RTL",
    "MODE_LAND",
    "step",
]

MODE_READY, MODE_TAKEOFF, MODE_HOLD, MODE_MISSION, MODE_RTL, MODE_LAND = (
    "ready",
    "takeoff",
    "hold",
    "mission",
    "rtl",
    "land",
)


@dataclass
class StoredItem:
    """A stored mission item, as plain numbers."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int


@dataclass
class SimState:
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    armed: bool = False
    in_air: bool = False
    mode: str = MODE_READY
    speed_m_s: float = 5.0
    current_seq: int = 0
    mission: list[StoredItem] = field(default_factory=list)
    reached_seq: int = -1
    sim_time_s: float = 0.0
    takeoff_target_m: float = 0.0
    hold: tuple[float, float, float] | None = None
    loiter_since_s: float | None = None


def step(s: SimState, cfg: SimConfig, dt_s: float) -> int:
    """Advance the simulation by ``dt_s``; return how many mission items completed."""
    s.sim_time_s += dt_s
    if not s.armed:
        return 0
    if s.mode == MODE_TAKEOFF:
        _move_to(s, cfg, s.lat_deg, s.lon_deg, s.takeoff_target_m, dt_s)
        if abs(s.alt_rel_m - s.takeoff_target_m) < 0.05:
            s.mode = MODE_HOLD
            s.hold = (s.lat_deg, s.lon_deg, s.alt_rel_m)
        return 0
    if s.mode == MODE_HOLD and s.hold is not None:
        _move_to(s, cfg, *s.hold, dt_s)
        return 0
    if s.mode == MODE_RTL:
        home = cfg.home
        if _horizontal_m(s, home.lat_deg, home.lon_deg) > 0.5:
            _move_to(s, cfg, home.lat_deg, home.lon_deg, max(s.alt_rel_m, 10.0), dt_s)
        else:
            s.mode = MODE_LAND
        return 0
    if s.mode == MODE_LAND:
        _move_to(s, cfg, s.lat_deg, s.lon_deg, 0.0, dt_s)
        if s.alt_rel_m <= 0.01:
            s.alt_rel_m, s.in_air, s.armed, s.mode = 0.0, False, False, MODE_READY
        return 0
    if s.mode == MODE_MISSION:
        return _step_mission(s, cfg, dt_s)
    return 0


def _step_mission(s: SimState, cfg: SimConfig, dt_s: float) -> int:
    completed = 0
    budget_s = dt_s
    for _ in range(len(s.mission) + 1):
        if s.current_seq >= len(s.mission):
            s.mode = MODE_HOLD
            s.hold = (s.lat_deg, s.lon_deg, s.alt_rel_m)
            return completed
        item = s.mission[s.current_seq]
        done, budget_s = _fly_item(s, cfg, item, budget_s)
        if not done:
            return completed
        s.reached_seq = item.seq
        completed += 1
        s.current_seq += 1
        if budget_s <= 0:
            return completed
    return completed


def _fly_item(s: SimState, cfg: SimConfig, item: StoredItem, dt_s: float) -> tuple[bool, float]:
    """Work on one item for up to ``dt_s``; return (done, time left)."""
    cmd = item.command
    if cmd == MavCmd.DO_CHANGE_SPEED:
        if item.param2 > 0:
            s.speed_m_s = float(item.param2)
        return True, dt_s
    if cfg.autopilot is Autopilot.ARDUPILOT and item.seq == 0:
        return True, dt_s  # home
    if cmd == MavCmd.NAV_TAKEOFF:
        _move_to(s, cfg, s.lat_deg, s.lon_deg, item.z, dt_s)
        return abs(s.alt_rel_m - item.z) < 0.3, 0.0
    if cmd in (MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_LAND):
        s.mode = MODE_RTL if cmd == MavCmd.NAV_RETURN_TO_LAUNCH else MODE_LAND
        return True, 0.0
    if cmd in (
        MavCmd.NAV_WAYPOINT,
        MavCmd.NAV_SPLINE_WAYPOINT,
        MavCmd.NAV_LOITER_UNLIM,
        MavCmd.NAV_LOITER_TIME,
    ):
        lat, lon = item.x / 1e7, item.y / 1e7
        if item.x == 0 and item.y == 0:
            lat, lon = s.lat_deg, s.lon_deg
        alt = item.z
        used_s = _move_to(s, cfg, lat, lon, alt, dt_s)
        radius = cfg.acceptance_radius_m
        if cmd == MavCmd.NAV_WAYPOINT and item.param2 > 0:
            radius = float(item.param2)
        arrived = _distance_m(s, lat, lon, alt) <= radius
        if cmd == MavCmd.NAV_LOITER_UNLIM:
            return False, 0.0
        if cmd == MavCmd.NAV_LOITER_TIME and arrived:
            # Hold param1 seconds (simulated time) once there.
            if s.loiter_since_s is None:
                s.loiter_since_s = s.sim_time_s - (dt_s - used_s)
            if s.sim_time_s - s.loiter_since_s < float(item.param1):
                return False, 0.0
            s.loiter_since_s = None
        return arrived, dt_s - used_s if arrived else 0.0
    return True, dt_s  # commands the simulation does not model complete at once


def _move_to(s: SimState, cfg: SimConfig, lat: float, lon: float, alt_rel_m: float, dt_s: float) -> float:
    """Move toward the target at the speed and climb limits; return time used."""
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt_rel_m, s.lat_deg, s.lon_deg, s.alt_rel_m)
    dist = math.sqrt(e * e + n * n + u * u)
    if dist < 1e-6:
        return 0.0
    speed = s.speed_m_s if s.mode == MODE_MISSION else cfg.cruise_speed_m_s
    limit = cfg.climb_speed_m_s if u > 0 else cfg.descent_speed_m_s
    if abs(u) > 1e-9:
        speed = min(speed, limit * dist / abs(u))
    step_m = speed * dt_s
    if step_m >= dist:
        s.lat_deg, s.lon_deg, s.alt_rel_m = lat, lon, alt_rel_m
        return dist / speed
    k = step_m / dist
    s.lat_deg, s.lon_deg, s.alt_rel_m = pymap3d.enu2geodetic(
        e * k, n * k, u * k, s.lat_deg, s.lon_deg, s.alt_rel_m
    )
    s.lat_deg, s.lon_deg, s.alt_rel_m = float(s.lat_deg), float(s.lon_deg), float(s.alt_rel_m)
    return dt_s


def _distance_m(s: SimState, lat: float, lon: float, alt_rel_m: float) -> float:
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt_rel_m, s.lat_deg, s.lon_deg, s.alt_rel_m)
    return math.sqrt(e * e + n * n + u * u)


def _horizontal_m(s: SimState, lat: float, lon: float) -> float:
    e, n, _u = pymap3d.geodetic2enu(lat, lon, s.alt_rel_m, s.lat_deg, s.lon_deg, s.alt_rel_m)
    return math.hypot(e, n)
