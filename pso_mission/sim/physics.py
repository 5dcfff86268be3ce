"""The simulated vehicle's state and kinematics: a point mass within an autopilot's limits.

It flies the stored mission item by item toward each position, within the navigation
limits of the autopilot it imitates (:meth:`SimConfig.flight_limits`, the same values and
rules :mod:`pso_mission.mavlink.flighttime` predicts with): horizontal speed from
``DO_CHANGE_SPEED``, climb and descent limits, acceleration (jerk-limited while speeding
up), braking so as to arrive at the next waypoint no faster than the speed at which the
autopilot turns there (:func:`~pso_mission.mavlink.flighttime.corner_speed_m_s`), and the switch
to the next item within the acceptance radius, turning within the acceleration limit. It
holds at ``NAV_LOITER_UNLIM``, returns and lands. Item altitudes are read in their frame:
relative to home (3), AMSL (0, against home's AMSL altitude) or above the terrain (10,
ArduPilot: with ``SimConfig.terrain``, a DEM, else a terrain failsafe returns it home).

The dynamics are integrated in small time steps in a local frame (x east, y north, z up,
metres from home on the ground); they are not the predictor's closed forms, so a flight
on this vehicle checks the prediction. Nothing here knows about MAVLink or MAVSDK; the
caller holds the state's lock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d

from pso_mission.mavlink.flighttime import (
    FlightLimits,
    braking_speed_m_s,
    corner_speed_m_s,
    kinematic_limit,
    overlap_corner,
    stop_ahead_speed_m_s,
)
from pso_mission.mavlink.autopilot import model_for
from pso_mission.mavlink.mission import Autopilot, MavCmd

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
    "home_enu",
    "disarm",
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
    #: the hold position in the local frame (``hold``, once converted, or where the vehicle stopped)
    hold_enu: tuple[float, float, float] | None = None
    #: local position and velocity (m, m/s; x east, y north, z up from home on the ground)
    pos_enu: tuple[float, float, float] | None = None
    vel_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_m_s2: float = 0.0
    #: where the current leg began, and corners computed for it (keyed by item)
    leg_start_enu: tuple[float, float, float] | None = None
    corners: dict = field(default_factory=dict)
    loiter_since_s: float | None = None
    #: the geodetic position last written from ``pos_enu`` (a change means someone moved the vehicle)
    written: tuple[float, float, float] | None = None
    #: the vehicle's home (None: the configured one); it moves as the autopilot moves it
    #: (:func:`pso_mission.sim.commands.update_home`): where it arms, and on PX4 where it lands
    home_lat_lon_deg: tuple[float, float] | None = None
    #: the autopilot's own mode number set by a command, and the simulator mode it stands for
    #: (ArduCopter's GUIDED and BRAKE are both "hold"; only one of them can arm)
    custom_mode: tuple[int, str] | None = None
    #: the mode the vehicle landed in (rtl or land): real autopilots stay in it, disarmed
    landed_in: str | None = None
    #: the mode a landing under way started in (rtl: its last phase; None: a land command or item)
    landing_from: str | None = None
    #: the mode the vehicle was in when told to return or land (PX4 reports it again once landed)
    mode_before_landing: str | None = None
    #: it disarmed since the mission was last started (PX4 then restarts a finished mission)
    disarmed_since_start: bool = False


#: The dynamics' time step (s): a step of the simulation is split into steps no longer.
MAX_DT_S = 0.02
_POSITIONAL = (MavCmd.NAV_WAYPOINT, MavCmd.NAV_SPLINE_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TIME)
_LIMITS_CACHE: dict[int, tuple[SimConfig, FlightLimits]] = {}


def _limits(cfg: SimConfig) -> FlightLimits:
    cached = _LIMITS_CACHE.get(id(cfg))
    if cached is None or cached[0] is not cfg:
        cached = (cfg, cfg.flight_limits())
        _LIMITS_CACHE[id(cfg)] = cached
    return cached[1]


def _to_enu(cfg: SimConfig, lat: float, lon: float, alt_rel_m: float) -> np.ndarray:
    home = cfg.home
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt_rel_m, home.lat_deg, home.lon_deg, 0.0)
    return np.array([float(e), float(n), float(u)])


def _sync_in(s: SimState, cfg: SimConfig) -> np.ndarray:
    """The local position; re-read from lat/lon/alt if they were changed from outside."""
    here = (s.lat_deg, s.lon_deg, s.alt_rel_m)
    if s.pos_enu is None or s.written != here:
        s.pos_enu = tuple(_to_enu(cfg, *here))
        if s.written is not None:
            s.vel_enu, s.accel_m_s2 = (0.0, 0.0, 0.0), 0.0
    return np.array(s.pos_enu)


def _sync_out(s: SimState, cfg: SimConfig, pos: np.ndarray) -> None:
    home = cfg.home
    lat, lon, alt = pymap3d.enu2geodetic(pos[0], pos[1], pos[2], home.lat_deg, home.lon_deg, 0.0)
    s.pos_enu = (float(pos[0]), float(pos[1]), float(pos[2]))
    s.lat_deg, s.lon_deg, s.alt_rel_m = float(lat), float(lon), float(alt)
    s.written = (s.lat_deg, s.lon_deg, s.alt_rel_m)


def step(s: SimState, cfg: SimConfig, dt_s: float) -> int:
    """Advance the simulation by ``dt_s``; return how many mission items completed."""
    s.sim_time_s += dt_s
    if not s.armed:
        return 0
    limits = _limits(cfg)
    pos = _sync_in(s, cfg)
    n = max(1, int(math.ceil(dt_s / MAX_DT_S - 1e-9)))
    h = dt_s / n
    completed = 0
    targets: dict[int, np.ndarray] = {}
    for _ in range(n):
        pos, done = _substep(s, cfg, limits, pos, h, targets)
        completed += done
        if not s.armed:
            break
    _sync_out(s, cfg, pos)
    if s.mode == MODE_READY and not s.armed:
        s.vel_enu, s.accel_m_s2 = (0.0, 0.0, 0.0), 0.0
    return completed


def _substep(s: SimState, cfg: SimConfig, limits: FlightLimits, pos: np.ndarray, h: float, targets: dict) -> tuple[np.ndarray, int]:
    if s.mode == MODE_TAKEOFF:
        target = np.array([pos[0], pos[1], s.takeoff_target_m])
        pos = _fly(s, limits, pos, target, None, h, cfg.cruise_speed_m_s, takeoff=True)
        if abs(pos[2] - s.takeoff_target_m) < 0.05:
            s.mode, s.hold, s.hold_enu = MODE_HOLD, None, tuple(pos)
        return pos, 0
    if s.mode == MODE_HOLD:
        if s.hold is not None:  # set by a command, in geodetic terms
            s.hold_enu, s.hold = tuple(_to_enu(cfg, *s.hold)), None
        if s.hold_enu is None:
            s.hold_enu = tuple(pos)
        return _fly(s, limits, pos, np.array(s.hold_enu), None, h, cfg.cruise_speed_m_s), 0
    if s.mode == MODE_RTL:
        home = home_enu(s, cfg)
        if math.hypot(pos[0] - home[0], pos[1] - home[1]) > 0.5:
            target = np.array([home[0], home[1], max(pos[2], 10.0)])
            return _fly(s, limits, pos, target, None, h, cfg.cruise_speed_m_s), 0
        s.mode, s.landing_from = MODE_LAND, MODE_RTL
        return pos, 0
    if s.mode == MODE_LAND:
        target = np.array([pos[0], pos[1], 0.0])
        if s.landing_from == MODE_RTL:
            # A return lands on home itself, as both autopilots do (it arrived within 0.5 m):
            # landing where it stopped, each round drifted home a little further (PX4
            # moves home to where it lands, and both to where they arm).
            home = home_enu(s, cfg)
            target = np.array([home[0], home[1], 0.0])
        pos = _fly(s, limits, pos, target, None, h, cfg.cruise_speed_m_s)
        if pos[2] <= 0.01:
            pos = np.array([pos[0], pos[1], 0.0])
            landing_mode = s.landing_from or MODE_LAND
            if not model_for(cfg.autopilot).stays_in_landing_mode:
                landing_mode = s.mode_before_landing or landing_mode
            s.landed_in, s.landing_from, s.mode_before_landing = landing_mode, None, None
            disarm(s, cfg)
            s.vel_enu, s.accel_m_s2 = (0.0, 0.0, 0.0), 0.0
        return pos, 0
    if s.mode == MODE_MISSION:
        return _step_mission(s, cfg, limits, pos, h, targets)
    return pos, 0


#: MAV_FRAME values whose altitude is AMSL (GLOBAL, GLOBAL_INT) or above the terrain
#: (GLOBAL_TERRAIN_ALT, GLOBAL_TERRAIN_ALT_INT); every other frame is relative to home.
_AMSL_FRAMES = (0, 5)
_TERRAIN_FRAMES = (10, 11)


def ground_rel_m(cfg: SimConfig, lat_deg: float, lon_deg: float) -> float | None:
    """The DEM's ground at a position, relative to home's altitude (None: no DEM, or the
    position is off it or on no data)."""
    from pso_mission.errors import InputError

    if cfg.terrain is None:
        return None
    home = cfg.home
    key = (id(cfg.terrain), home, float(lat_deg), float(lon_deg))
    if key not in _GROUND_CACHE:  # items' positions: the same few, every step
        if len(_GROUND_CACHE) > 4096:
            _GROUND_CACHE.clear()
        e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, 0.0, home.lat_deg, home.lon_deg, 0.0)
        try:
            ground = float(cfg.terrain.ground_amsl_m(np.array([[float(e), float(n)]]), home, "the vehicle")[0])
            _GROUND_CACHE[key] = ground - home.alt_m
        except InputError:
            _GROUND_CACHE[key] = None
    return _GROUND_CACHE[key]


_GROUND_CACHE: dict = {}


def _item_lat_lon(s: SimState, item: StoredItem) -> tuple[float, float]:
    return (s.lat_deg, s.lon_deg) if item.x == 0 and item.y == 0 else (item.x / 1e7, item.y / 1e7)


def item_alt_rel_m(cfg: SimConfig, item: StoredItem, lat_deg: float, lon_deg: float) -> float:
    """An item's altitude as the height above home it stands for, in the item's frame:
    AMSL minus home's AMSL altitude (frames 0/5), the DEM's ground under the position
    plus the item's height (frames 10/11; without a DEM the vehicle never flies to such an
    item, see :func:`_fly_item`), else the altitude itself (relative to home)."""
    frame = int(item.frame)
    if frame in _AMSL_FRAMES:
        return float(item.z) - cfg.home.alt_m
    if frame in _TERRAIN_FRAMES:
        return float(item.z) + (ground_rel_m(cfg, lat_deg, lon_deg) or 0.0)
    return float(item.z)


def _item_enu(cfg: SimConfig, s: SimState, item: StoredItem, pos: np.ndarray, targets: dict) -> np.ndarray:
    cached = targets.get(item.seq)
    if cached is None:
        lat, lon = _item_lat_lon(s, item)
        if item.x == 0 and item.y == 0:
            cached = np.array([pos[0], pos[1], item_alt_rel_m(cfg, item, lat, lon)])
        else:
            cached = _to_enu(cfg, lat, lon, item_alt_rel_m(cfg, item, lat, lon))
        targets[item.seq] = cached
    return cached


def _next_position(cfg: SimConfig, s: SimState, after: int, pos: np.ndarray, targets: dict) -> np.ndarray | None:
    """Where the mission goes after item index ``after`` (for the corner speed); None = it stops."""
    for item in s.mission[after + 1 :]:
        if item.command == MavCmd.DO_CHANGE_SPEED:
            continue
        if item.command in _POSITIONAL:
            return _item_enu(cfg, s, item, pos, targets)
        return None
    return None


def _step_mission(s: SimState, cfg: SimConfig, limits: FlightLimits, pos: np.ndarray, h: float, targets: dict):
    completed = 0
    for _ in range(len(s.mission) + 1):
        if s.current_seq >= len(s.mission):
            s.mode, s.hold, s.hold_enu = MODE_HOLD, None, tuple(pos)
            return pos, completed
        item = s.mission[s.current_seq]
        done, pos, moved = _fly_item(s, cfg, limits, item, pos, h, targets)
        if done:
            s.reached_seq = item.seq
            completed += 1
            s.current_seq += 1
            s.leg_start_enu = tuple(pos) if item.command != MavCmd.NAV_WAYPOINT else tuple(_item_enu(cfg, s, item, pos, targets))
        if s.mode != MODE_MISSION:  # a return or landing item handed over to RTL / LAND: that mode flies on
            return pos, completed
        if moved or not done:
            return pos, completed
    return pos, completed


def _fly_item(s: SimState, cfg: SimConfig, limits: FlightLimits, item: StoredItem, pos: np.ndarray, h: float, targets: dict):
    """Work on one item for ``h``; return (done, position, whether the vehicle moved)."""
    cmd = item.command
    if cmd == MavCmd.DO_CHANGE_SPEED:
        if item.param2 > 0:
            s.speed_m_s = float(item.param2)
        return True, pos, False
    if cfg.autopilot is Autopilot.ARDUPILOT and item.seq == 0:
        return True, pos, False  # home
    if (cmd in (MavCmd.NAV_TAKEOFF, *_POSITIONAL) and int(item.frame) in _TERRAIN_FRAMES
            and ground_rel_m(cfg, *_item_lat_lon(s, item)) is None):
        # ArduCopter without terrain data there cannot set a terrain-relative destination:
        # its terrain failsafe returns to launch ("Failsafe: Terrain data missing").
        s.mode = MODE_RTL
        return False, pos, False
    if cmd == MavCmd.NAV_TAKEOFF:
        z = item_alt_rel_m(cfg, item, s.lat_deg, s.lon_deg)
        target = np.array([pos[0], pos[1], z])
        pos = _fly(s, limits, pos, target, None, h, s.speed_m_s, takeoff=True)
        there = abs(pos[2] - z) < max(0.3, limits.vertical_acceptance_m if limits.vertical_acceptance_m else 0.3)
        if limits.corner_rule == "overlap":
            # ArduCopter's take-off completes at the altitude, at rest: the first leg's S-curve starts from there
            there = there and math.hypot(*s.vel_enu) < 0.1
        return there, pos, True
    if cmd in (MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_LAND):
        s.mode = MODE_RTL if cmd == MavCmd.NAV_RETURN_TO_LAUNCH else MODE_LAND
        s.landing_from = None
        return True, pos, False
    if cmd in _POSITIONAL:
        target = _item_enu(cfg, s, item, pos, targets)
        index = s.mission.index(item)
        after = _next_position(cfg, s, index, pos, targets) if cmd in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_SPLINE_WAYPOINT) else None
        corner = None
        if after is not None and limits.corner_rule == "overlap":
            # ArduCopter starts the next leg while braking on this one: switch that far out,
            # at the blended speed (cached per item: the leg's start does not change).
            key = ("overlap", item.seq)
            if key not in s.corners:
                start = np.array(s.leg_start_enu) if s.leg_start_enu is not None else pos
                s.corners[key] = overlap_corner(start, target, after, limits, s.speed_m_s)
            corner = s.corners[key]
        pos = _fly(s, limits, pos, target, after, h, s.speed_m_s, corner=corner)
        if cmd == MavCmd.NAV_LOITER_UNLIM:
            return False, pos, True
        radius = limits.acceptance_radius_m
        if corner is not None and corner[1] > radius:
            radius = corner[1]
        if cfg.autopilot is not Autopilot.ARDUPILOT and cmd == MavCmd.NAV_WAYPOINT and item.param2 > 0:
            radius = float(item.param2)  # PX4 honours the item's acceptance radius; ArduCopter uses WPNAV_RADIUS
        if cmd != MavCmd.NAV_WAYPOINT or after is None:
            radius = min(radius, 0.3)  # a stop: arrive
        arrived = float(np.linalg.norm(target - pos)) <= max(radius, 1e-3)
        if cmd == MavCmd.NAV_LOITER_TIME:
            if s.loiter_since_s is None and model_for(cfg.autopilot).hold_timer_at_acceptance:
                # PX4 starts a hold's timer once within NAV_ACC_RAD horizontally and NAV_MC_ALT_RAD
                # vertically, while still braking, and the item is done when it runs out
                # (MissionBlock::is_mission_item_reached_or_completed); ArduCopter only once its
                # S-curve has ended at the point, at rest (ModeAuto::verify_loiter_time).
                gap = target - pos
                if (math.hypot(gap[0], gap[1]) <= max(limits.acceptance_radius_m, 1e-3)
                        and abs(gap[2]) <= max(limits.vertical_acceptance_m, 1e-3)):
                    s.loiter_since_s = s.sim_time_s
            elif s.loiter_since_s is None and arrived:
                s.loiter_since_s = s.sim_time_s
            if s.loiter_since_s is None or s.sim_time_s - s.loiter_since_s < float(item.param1):
                return False, pos, True  # hold param1 seconds (simulated time) once there
            s.loiter_since_s = None
            return True, pos, True
        return arrived, pos, True
    return True, pos, False  # commands the simulation does not model complete at once


def _fly(s: SimState, limits: FlightLimits, pos: np.ndarray, target: np.ndarray, after: np.ndarray | None, h: float, speed_m_s: float, *, takeoff: bool = False, corner: tuple[float, float] | None = None) -> np.ndarray:
    """One time step toward ``target`` (then ``after``, or a stop); return the new position.

    The speed wanted is the leg's limit, or less so as to brake to the corner speed at
    the target; the velocity moves toward it within the acceleration limits, and the
    acceleration grows no faster than the jerk limit while speeding up.
    """
    vel = np.array(s.vel_enu)
    d_vec = target - pos
    dist = float(np.linalg.norm(d_vec))
    jerk = limits.jerk_m_s3
    if dist < 1e-9:
        want = np.zeros(3)
        accel = limits.accel_m_s2
    else:
        u = d_vec / dist
        vertical = math.hypot(u[0], u[1]) < 1e-6
        if takeoff and vertical and u[2] > 0:
            slow = limits.takeoff_slow_alt_m == 0 or pos[2] < limits.takeoff_slow_alt_m
            v_max = limits.takeoff_speed_m_s if slow else limits.climb_speed_m_s
            accel = limits.takeoff_accel_m_s2 if slow else limits.accel_up_m_s2
        else:
            v_max = kinematic_limit(u, speed_m_s, limits.climb_speed_m_s, limits.descent_speed_m_s)
            accel = kinematic_limit(u, limits.accel_m_s2, limits.accel_up_m_s2, limits.accel_down_m_s2)
        jerk = limits.vertical_jerk_m_s3 if vertical else limits.jerk_m_s3
        end_speed, before_m = 0.0, 0.0
        if corner is not None:
            end_speed, before_m = min(corner[0], v_max), corner[1]
        elif after is not None:
            end_speed = min(corner_speed_m_s(pos, target, after, limits), stop_ahead_speed_m_s(target, after, limits), v_max)
        brake = braking_speed_m_s(max(dist - before_m, 0.0), end_speed, accel, jerk, limits.braking)
        want = u * min(v_max, brake)
    dv = want - vel
    dv_norm = float(np.linalg.norm(dv))
    if dv_norm > 0:
        a_needed = dv_norm / h
        a_cap = accel
        speed_now, speed_want = float(np.linalg.norm(vel)), float(np.linalg.norm(want))
        along = speed_now < 1e-6 or float(vel @ want) > 0.95 * speed_now * speed_want
        if math.isfinite(jerk) and along and speed_want > speed_now + 1e-9:
            # speeding up along the track, an S-curve: the acceleration ramps up at the jerk
            # limit, and down again so that it is 0 when the speed wanted is reached
            a_cap = min(a_cap, s.accel_m_s2 + jerk * h, math.sqrt(2.0 * jerk * (speed_want - speed_now)) + jerk * h)
        a = min(a_needed, a_cap)
        vel = vel + dv * (a / a_needed)
        s.accel_m_s2 = a
    else:
        s.accel_m_s2 = 0.0
    step_vec = vel * h
    if dist > 0 and float(np.linalg.norm(step_vec)) >= dist and after is None and float(step_vec @ d_vec) > 0:
        new = target.copy()  # never overshoot a stop
        vel = np.zeros(3) if not math.isinf(limits.accel_m_s2) else vel
    else:
        new = pos + step_vec
    s.vel_enu = (float(vel[0]), float(vel[1]), float(vel[2]))
    return new


def _horizontal_m(s: SimState, lat: float, lon: float) -> float:
    e, n, _u = pymap3d.geodetic2enu(lat, lon, s.alt_rel_m, s.lat_deg, s.lon_deg, s.alt_rel_m)
    return math.hypot(e, n)


def home_enu(s: SimState, cfg: SimConfig) -> np.ndarray:
    """The vehicle's home in the local frame (on the ground)."""
    if s.home_lat_lon_deg is None:
        return np.zeros(3)
    return _to_enu(cfg, s.home_lat_lon_deg[0], s.home_lat_lon_deg[1], 0.0)


def disarm(s: SimState, cfg: SimConfig) -> None:
    """The vehicle disarms on the ground; ArduCopter also resets its mission to the first item."""
    s.in_air, s.armed, s.mode = False, False, MODE_READY
    s.disarmed_since_start = True
    if model_for(cfg.autopilot).resets_mission_on_disarm:
        s.current_seq = 0
