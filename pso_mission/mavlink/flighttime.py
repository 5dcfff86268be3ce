"""How long a multicopter really takes to fly a path, per autopilot (issue #17).

The paper's time is ``distance / speed``. A real vehicle takes longer: it climbs no
faster than its climb limit, accelerates and brakes within acceleration and jerk
limits, and slows at each waypoint to turn inside the acceptance radius. This module
predicts that time (and the energy along the predicted speed profile) from the flown
path and the mission's speed, with the navigation parameters of the autopilot that
flies it: their defaults below, or the vehicle's own values read over MAVLink
(:func:`limits_from_params`).

Model, per straight leg of the path (``(k, 3)`` local metres, the first point on the
ground, the second the top of the vertical take-off, the last the serving point):

- The leg's speed limit is the largest speed along its direction whose horizontal
  part stays within the cruise speed and whose vertical part stays within the climb
  or descent limit (:func:`kinematic_limit`); the same for its acceleration.
- Speed changes are jerk-limited S-curves (constant jerk ``J`` up to the acceleration
  ``A``: a change ``dv`` takes ``dv/A + A/J``, or ``2 sqrt(dv/J)`` when ``dv < A^2/J``,
  and covers the mean speed times that time). With ``J = inf`` they are the
  trapezoid profile of constant acceleration.
- **ArduCopter** (``AC_WPNav`` + ``SCurve``): every leg is its own rest-to-rest S-curve;
  at a waypoint the next leg starts while this one is still braking, as soon as the
  blended position half-way through the overlap is within ``WPNAV_RADIUS`` of the
  waypoint, the blended speed below both legs' limits and its acceleration below the
  cornering acceleration (``WPNAV_ACCEL_C``, 0 = twice ``WPNAV_ACCEL``). Its
  raised-cosine jerk ramps (snap limit from ``ATC_INPUT_TC``) lengthen each ramp by
  ``tj``; modelled as an effective jerk ``A / (A/J + tj)``.
- **PX4** (``FlightTaskAuto`` + ``PositionSmoothing`` / ``TrajMath``): the speed at a
  waypoint is the speed of the circle tangent to both legs at the acceptance radius,
  ``sqrt(MPC_ACC_HOR * MPC_XY_TRAJ_P * NAV_ACC_RAD * tan(alpha / 2))`` (``alpha`` the
  horizontal angle between the legs, 180 deg = straight on); it accelerates as a
  jerk-limited S-curve (``MPC_JERK_AUTO``) and brakes along PX4's braking law
  ``v^2 + b v = 2 A d + v_end^2``, ``b = 4 A^2 / J`` (``computeMaxSpeedFromDistance``).
  Take-off below ``MPC_LAND_ALT1`` climbs at ``MPC_TKO_SPEED`` with the acceleration
  ramp ``MPC_TKO_SPEED / MPC_TKO_RAMP_T``.
- Junction speeds are made reachable within each leg by a backward and a forward pass.
- A hold (NAV_LOITER_TIME, a tour's users) stops the vehicle on its point; the next leg
  starts from rest when the hold ends, by the autopilot's clock (:func:`hold_pause_s`).

Parameter defaults are those of the sources, cited on :data:`ARDUPILOT_DEFAULTS` and
:data:`PX4_DEFAULTS`. Energy along the profile uses the rotary-wing power model of
Zeng, Xu and Zhang (:func:`rotor_power_w`).

>>> path = np.array([[0, 0, 0], [0, 0, 10], [100, 0, 10.]])
>>> p = predict_flight(path, autopilot_defaults("px4"), speed_m_s=10.0)
>>> round(p.distance_m, 1), p.time_s > p.distance_m / 10.0
(110.0, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

from ..errors import InputError
from .mission import Autopilot

__all__ = [
    "Braking",
    "CornerRule",
    "FlightLimits",
    "ARDUPILOT_DEFAULTS",
    "PX4_DEFAULTS",
    "PARAM_NAMES",
    "autopilot_defaults",
    "limits_from_params",
    "kinematic_limit",
    "speed_change",
    "braking_speed_m_s",
    "corner_speed_m_s",
    "stop_ahead_speed_m_s",
    "overlap_corner",
    "LegProfile",
    "leg_profile",
    "FlightPrediction",
    "predict_flight",
    "hold_pause_s",
    "rotor_power_w",
    "format_limits",
    "predicted_figures",
    "Tracking",
    "track_response",
    "predict_from_mission_start",
    "batch_time_s",
    "batch_profile_energy_j",
    "OBJECTIVES",
    "PREDICTED_AUTOPILOTS",
]

CornerRule = str  # "overlap" (ArduCopter's blended S-curves) or "circle" (PX4's tangent circle)
Braking = str  # "s-curve" or "distance-law" (PX4's computeMaxSpeedFromDistance)

#: ArduCopter 4.7.0-dev defaults (ArduPilot/ardupilot, libraries/AC_WPNav/AC_WPNav.cpp:
#: WPNAV_WP_SPEED_CMS 1000, WPNAV_WP_SPEED_UP_CMS 250, WPNAV_WP_SPEED_DOWN_CMS 150,
#: WPNAV_WP_RADIUS_CM 200, WPNAV_WP_ACCEL_Z_DEFAULT_CMSS 100, "JERK" 1.0, "ACCEL_C" 0;
#: AC_WPNav.h: WPNAV_ACCELERATION 250; libraries/AC_AttitudeControl/AC_AttitudeControl.cpp:
#: ATC_INPUT_TC 0.15 s; AC_PosControl.cpp: PSC_JERK_Z 5 m/s^3). Units as the autopilot
#: stores them (centimetres).
ARDUPILOT_DEFAULTS: dict[str, float] = {
    "WPNAV_SPEED": 1000.0,  # cm/s
    "WPNAV_SPEED_UP": 250.0,  # cm/s
    "WPNAV_SPEED_DN": 150.0,  # cm/s
    "WPNAV_ACCEL": 250.0,  # cm/s/s
    "WPNAV_ACCEL_Z": 100.0,  # cm/s/s
    "WPNAV_ACCEL_C": 0.0,  # cm/s/s, 0 = 2 x WPNAV_ACCEL
    "WPNAV_JERK": 1.0,  # m/s/s/s
    "WPNAV_RADIUS": 200.0,  # cm
    "ATC_INPUT_TC": 0.15,  # s
    "PSC_JERK_Z": 5.0,  # m/s/s/s
}

#: PX4 v1.16.2 multicopter defaults (PX4/PX4-Autopilot, src/modules/mc_pos_control/
#: multicopter_autonomous_params.c: MPC_XY_CRUISE 5, MPC_Z_V_AUTO_UP 3, MPC_Z_V_AUTO_DN 1.5,
#: MPC_ACC_HOR 3, MPC_JERK_AUTO 4, MPC_XY_TRAJ_P 0.5; multicopter_position_control_limits_params.c:
#: MPC_XY_VEL_MAX 12; multicopter_altitude_mode_params.c: MPC_ACC_UP_MAX 4, MPC_ACC_DOWN_MAX 3;
#: multicopter_takeoff_land_params.c: MPC_TKO_SPEED 1.5, MPC_TKO_RAMP_T 3, MPC_LAND_ALT1 10;
#: src/modules/navigator/navigator_params.c: NAV_ACC_RAD 10, NAV_MC_ALT_RAD 0.8, and
#: ROMFS/px4fmu_common/init.d/rc.mc_defaults sets NAV_ACC_RAD 2 for every multicopter).
#: How the vehicle follows the trajectory (:class:`Tracking`): multicopter_position_control_gain_params.c:
#: MPC_XY_P 0.95, MPC_XY_VEL_P_ACC 1.8, MPC_XY_VEL_I_ACC 0.4, MPC_XY_VEL_D_ACC 0.2, MPC_Z_P 1,
#: MPC_Z_VEL_P_ACC 4, MPC_Z_VEL_I_ACC 2; multicopter_autonomous_params.c: MPC_XY_ERR_MAX 2;
#: multicopter_position_control_limits_params.c: MPC_TILTMAX_AIR 45 deg. The airframe's drag:
#: src/modules/ekf2/params_drag.yaml: EKF2_MCOEF 0.15 1/s (the rotors' momentum drag, a linear drag
#: per unit mass); on the SIH simulator its own airframe, src/modules/simulation/simulator_sih/
#: sih_params.c: SIH_KDV 1 N/(m/s), SIH_MASS 1 kg (NaN here: a vehicle without them is not SIH).
PX4_DEFAULTS: dict[str, float] = {
    "MPC_XY_CRUISE": 5.0,
    "MPC_XY_VEL_MAX": 12.0,
    "MPC_Z_V_AUTO_UP": 3.0,
    "MPC_Z_V_AUTO_DN": 1.5,
    "MPC_ACC_HOR": 3.0,
    "MPC_ACC_UP_MAX": 4.0,
    "MPC_ACC_DOWN_MAX": 3.0,
    "MPC_JERK_AUTO": 4.0,
    "MPC_XY_TRAJ_P": 0.5,
    "MPC_TKO_SPEED": 1.5,
    "MPC_TKO_RAMP_T": 3.0,
    "MPC_LAND_ALT1": 10.0,
    "NAV_ACC_RAD": 2.0,
    "NAV_MC_ALT_RAD": 0.8,
    "MPC_XY_P": 0.95,
    "MPC_XY_VEL_P_ACC": 1.8,
    "MPC_XY_VEL_I_ACC": 0.4,
    "MPC_XY_VEL_D_ACC": 0.2,
    "MPC_Z_P": 1.0,
    "MPC_Z_VEL_P_ACC": 4.0,
    "MPC_Z_VEL_I_ACC": 2.0,
    "MPC_XY_ERR_MAX": 2.0,
    "MPC_TILTMAX_AIR": 45.0,
    "EKF2_MCOEF": 0.15,
    "SIH_KDV": math.nan,
    "SIH_MASS": math.nan,
}

#: The parameters read from a connected vehicle, per autopilot.
PARAM_NAMES: dict[Autopilot, tuple[str, ...]] = {
    Autopilot.ARDUPILOT: tuple(ARDUPILOT_DEFAULTS),
    Autopilot.PX4: tuple(PX4_DEFAULTS),
    Autopilot.GENERIC: tuple(PX4_DEFAULTS),
}

_UNITS = {
    "WPNAV_SPEED": "cm/s", "WPNAV_SPEED_UP": "cm/s", "WPNAV_SPEED_DN": "cm/s", "WPNAV_ACCEL": "cm/s/s",
    "WPNAV_ACCEL_Z": "cm/s/s", "WPNAV_ACCEL_C": "cm/s/s", "WPNAV_JERK": "m/s/s/s", "WPNAV_RADIUS": "cm",
    "ATC_INPUT_TC": "s", "PSC_JERK_Z": "m/s/s/s", "MPC_TKO_RAMP_T": "s", "MPC_LAND_ALT1": "m",
    "NAV_ACC_RAD": "m", "NAV_MC_ALT_RAD": "m", "MPC_XY_TRAJ_P": "", "MPC_JERK_AUTO": "m/s/s/s",
    "MPC_ACC_HOR": "m/s/s", "MPC_ACC_UP_MAX": "m/s/s", "MPC_ACC_DOWN_MAX": "m/s/s",
    "MPC_XY_P": "1/s", "MPC_XY_VEL_P_ACC": "1/s", "MPC_XY_VEL_I_ACC": "1/s/s", "MPC_XY_VEL_D_ACC": "",
    "MPC_Z_P": "1/s", "MPC_Z_VEL_P_ACC": "1/s", "MPC_Z_VEL_I_ACC": "1/s/s", "MPC_XY_ERR_MAX": "m",
    "MPC_TILTMAX_AIR": "deg", "EKF2_MCOEF": "1/s", "SIH_KDV": "N/(m/s)", "SIH_MASS": "kg",
}


@dataclass(frozen=True)
class Tracking:
    """How the airframe follows the autopilot's trajectory setpoints (PX4's controller cascade).

    PX4 v1.16.2, src/modules/mc_pos_control/PositionControl/PositionControl.cpp: the velocity
    setpoint is the trajectory's velocity plus ``position_p`` times the position error; the
    acceleration is the trajectory's plus a PID on the velocity error (``velocity_p``,
    ``velocity_i``, ``velocity_d``; vertical ``z_*``), its horizontal part limited by the
    tilt, ``(g + a_up) tan(tilt_max)``, with the tracking anti-windup (gain ``2 / velocity_p``).
    src/lib/motion_planning/PositionSmoothing.cpp ``_generateTrajectory``: while the vehicle
    is behind its setpoint, the trajectory's time runs slower by ``1 - error / max_error``
    (``MPC_XY_ERR_MAX``): the setpoint waits for the vehicle instead of pulling it on.
    Nothing in PX4 feeds the drag forward: the airframe's drag (``drag_per_s``: drag force
    per unit speed and mass, horizontal; ``vertical_drag_per_s``) is countered only through
    the velocity error and the slow integrator. On SIH's quadrotor (1 N/(m/s) on 1 kg) that
    costs 10 m/s^2 at 10 m/s, near the 45 deg tilt's g: the vehicle creeps up to cruise
    speed over ~20 s and falls behind in every turn, which the trajectory then waits for.
    """

    position_p_per_s: float
    velocity_p_per_s: float
    velocity_i_per_s2: float
    velocity_d: float
    z_position_p_per_s: float
    z_velocity_p_per_s: float
    z_velocity_i_per_s2: float
    max_error_m: float
    tilt_max_deg: float
    drag_per_s: float
    vertical_drag_per_s: float
    drag_source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        for name in ("position_p_per_s", "velocity_p_per_s", "z_position_p_per_s", "z_velocity_p_per_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"tracking gain {name}={value!r} must be a positive number")
        for name in ("velocity_i_per_s2", "velocity_d", "z_velocity_i_per_s2", "max_error_m", "drag_per_s",
                     "vertical_drag_per_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"tracking {name}={value!r} must be zero or positive")
        if not (0 < self.tilt_max_deg < 90):
            raise InputError(f"tracking tilt_max_deg={self.tilt_max_deg!r} must be between 0 and 90")


@dataclass(frozen=True)
class FlightLimits:
    """A multicopter's navigation limits in SI units, and the parameters they came from.

    speed_m_s: horizontal cruise speed when the mission sets none (a mission's
      DO_CHANGE_SPEED replaces it, up to ``max_speed_m_s``).
    climb_speed_m_s, descent_speed_m_s: vertical speed limits in missions.
    accel_m_s2, accel_up_m_s2, accel_down_m_s2: horizontal and vertical accelerations.
    jerk_m_s3: jerk of the acceleration ramps (effective: ArduCopter's snap limit included).
    corner_rule: "overlap" (ArduCopter) or "circle" (PX4).
    braking: "s-curve" (symmetric with the acceleration) or "distance-law" (PX4).
    acceptance_radius_m: the waypoint radius (WPNAV_RADIUS, NAV_ACC_RAD).
    corner_accel_m_s2: lateral acceleration allowed in a turn.
    takeoff_speed_m_s, takeoff_accel_m_s2: the vertical take-off, up to ``takeoff_slow_alt_m``
      (PX4 below MPC_LAND_ALT1), then the climb limit.
    params: the autopilot parameters, as the autopilot stores them, and where they came from.
    """

    autopilot: Autopilot
    speed_m_s: float
    max_speed_m_s: float
    climb_speed_m_s: float
    descent_speed_m_s: float
    accel_m_s2: float
    accel_up_m_s2: float
    accel_down_m_s2: float
    jerk_m_s3: float
    corner_rule: CornerRule
    braking: Braking
    acceptance_radius_m: float
    corner_accel_m_s2: float
    takeoff_speed_m_s: float
    takeoff_accel_m_s2: float
    takeoff_slow_alt_m: float = 0.0
    vertical_jerk_m_s3: float = math.inf
    vertical_acceptance_m: float = 0.0
    #: how the airframe follows the setpoints (None: exactly, as ArduCopter SITL's quad and the
    #: built-in vehicle do); see :class:`Tracking`
    tracking: Tracking | None = None
    params: tuple[tuple[str, float], ...] = field(default=(), compare=False)
    source: str = field(default="defaults", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "autopilot", Autopilot(self.autopilot))
        positive = (
            "speed_m_s", "max_speed_m_s", "climb_speed_m_s", "descent_speed_m_s", "accel_m_s2",
            "accel_up_m_s2", "accel_down_m_s2", "jerk_m_s3", "corner_accel_m_s2", "takeoff_speed_m_s",
            "takeoff_accel_m_s2", "vertical_jerk_m_s3",
        )
        for name in positive:
            value = getattr(self, name)
            if not (value > 0 and not math.isnan(value)):
                raise InputError(f"flight limit {name}={value!r} must be a positive number")
        for name in ("acceptance_radius_m", "takeoff_slow_alt_m", "vertical_acceptance_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"flight limit {name}={value!r} must be zero or positive")
        if self.corner_rule not in ("overlap", "circle"):
            raise InputError(f"corner rule {self.corner_rule!r} is unknown: use overlap or circle")
        if self.braking not in ("s-curve", "distance-law"):
            raise InputError(f"braking {self.braking!r} is unknown: use s-curve or distance-law")


def _param(params: Mapping[str, float], defaults: Mapping[str, float], name: str) -> float:
    value = params.get(name)
    if value is None or not math.isfinite(float(value)):
        return float(defaults[name])
    return float(value)


def limits_from_params(autopilot: Autopilot | str, params: Mapping[str, float] | None = None, *, source: str = "vehicle") -> FlightLimits:
    """The limits of ``autopilot`` from its parameters (missing ones take the defaults).

    ``params`` maps names of :data:`PARAM_NAMES` to values as the autopilot stores them
    (ArduPilot: centimetres). ``generic`` uses PX4's rules.

    >>> limits_from_params("ardupilot", {"WPNAV_SPEED_UP": 500}).climb_speed_m_s
    5.0
    """
    autopilot = Autopilot(autopilot)
    params = dict(params or {})
    if autopilot is Autopilot.ARDUPILOT:
        d = ARDUPILOT_DEFAULTS
        p = {name: _param(params, d, name) for name in d}
        accel = p["WPNAV_ACCEL"] / 100.0
        jerk = p["WPNAV_JERK"] if p["WPNAV_JERK"] > 0 else accel
        # SCurve's raised-cosine jerk ramp: tj = J pi / (2 snap), snap = J pi / (2 max(tc, 0.1)) / 2.
        tj_s = 2.0 * max(p["ATC_INPUT_TC"], 0.1)
        jerk_eff = accel / (accel / jerk + tj_s)
        corner = p["WPNAV_ACCEL_C"] / 100.0 if p["WPNAV_ACCEL_C"] > 0 else 2.0 * accel
        climb = p["WPNAV_SPEED_UP"] / 100.0
        return FlightLimits(
            autopilot=autopilot,
            speed_m_s=p["WPNAV_SPEED"] / 100.0,
            max_speed_m_s=20.0,  # WPNAV_SPEED's range
            climb_speed_m_s=climb,
            descent_speed_m_s=p["WPNAV_SPEED_DN"] / 100.0,
            accel_m_s2=accel,
            accel_up_m_s2=p["WPNAV_ACCEL_Z"] / 100.0,
            accel_down_m_s2=p["WPNAV_ACCEL_Z"] / 100.0,
            jerk_m_s3=jerk_eff,
            corner_rule="overlap",
            braking="s-curve",
            acceptance_radius_m=p["WPNAV_RADIUS"] / 100.0,
            corner_accel_m_s2=corner,
            takeoff_speed_m_s=climb,
            takeoff_accel_m_s2=p["WPNAV_ACCEL_Z"] / 100.0,
            takeoff_slow_alt_m=0.0,
            vertical_jerk_m_s3=p["PSC_JERK_Z"],
            params=tuple(p.items()),
            source=source,
        )
    d = PX4_DEFAULTS
    p = {name: _param(params, d, name) for name in d}
    tko = min(p["MPC_TKO_SPEED"], p["MPC_Z_V_AUTO_UP"])
    sih = math.isfinite(p["SIH_KDV"]) and math.isfinite(p["SIH_MASS"]) and p["SIH_MASS"] > 0
    if sih:
        drag, vertical_drag = p["SIH_KDV"] / p["SIH_MASS"], p["SIH_KDV"] / p["SIH_MASS"]
        drag_source = f"SIH airframe: SIH_KDV / SIH_MASS = {drag:g} 1/s"
    else:
        drag, vertical_drag = max(p["EKF2_MCOEF"], 0.0), 0.0
        drag_source = f"rotor momentum drag EKF2_MCOEF = {drag:g} 1/s"
    tracking = Tracking(
        position_p_per_s=p["MPC_XY_P"], velocity_p_per_s=p["MPC_XY_VEL_P_ACC"], velocity_i_per_s2=p["MPC_XY_VEL_I_ACC"],
        velocity_d=p["MPC_XY_VEL_D_ACC"], z_position_p_per_s=p["MPC_Z_P"], z_velocity_p_per_s=p["MPC_Z_VEL_P_ACC"],
        z_velocity_i_per_s2=p["MPC_Z_VEL_I_ACC"], max_error_m=p["MPC_XY_ERR_MAX"], tilt_max_deg=p["MPC_TILTMAX_AIR"],
        drag_per_s=drag, vertical_drag_per_s=vertical_drag, drag_source=drag_source,
    )
    return FlightLimits(
        autopilot=autopilot,
        speed_m_s=p["MPC_XY_CRUISE"],
        max_speed_m_s=p["MPC_XY_VEL_MAX"],
        climb_speed_m_s=p["MPC_Z_V_AUTO_UP"],
        descent_speed_m_s=p["MPC_Z_V_AUTO_DN"],
        accel_m_s2=p["MPC_ACC_HOR"],
        accel_up_m_s2=p["MPC_ACC_UP_MAX"],
        accel_down_m_s2=p["MPC_ACC_DOWN_MAX"],
        jerk_m_s3=p["MPC_JERK_AUTO"],
        corner_rule="circle",
        braking="distance-law",
        acceptance_radius_m=p["NAV_ACC_RAD"],
        corner_accel_m_s2=p["MPC_ACC_HOR"] * p["MPC_XY_TRAJ_P"],
        takeoff_speed_m_s=tko,
        takeoff_accel_m_s2=min(p["MPC_ACC_UP_MAX"], tko / max(p["MPC_TKO_RAMP_T"], 1e-3)),
        takeoff_slow_alt_m=p["MPC_LAND_ALT1"],
        vertical_jerk_m_s3=p["MPC_JERK_AUTO"],
        vertical_acceptance_m=p["NAV_MC_ALT_RAD"],
        tracking=tracking,
        params=tuple((k, v) for k, v in p.items() if math.isfinite(v)),
        source=source,
    )


def autopilot_defaults(autopilot: Autopilot | str) -> FlightLimits:
    """The limits of ``autopilot`` with its default parameters (``generic``: PX4's)."""
    return limits_from_params(autopilot, {}, source="defaults")


def format_limits(limits: FlightLimits) -> str:
    """One line: the autopilot, where the values came from, and each parameter with its unit."""
    parts = []
    for name, value in limits.params:
        unit = _UNITS.get(name, "m/s")
        parts.append(f"{name}={value:g}{(' ' + unit) if unit else ''}")
    line = f"flight-time model {limits.autopilot.value} ({limits.source}): " + ", ".join(parts)
    if limits.tracking is not None:
        line += f"; airframe drag from the {limits.tracking.drag_source}"
    return line


def kinematic_limit(direction: np.ndarray, horizontal: float, up: float, down: float) -> float:
    """Largest magnitude along ``direction`` (3,) whose horizontal part is within
    ``horizontal`` and vertical part within ``up`` (climbing) or ``down``.

    >>> kinematic_limit(np.array([1.0, 0, 1.0]), 10.0, 2.5, 1.5) == 2.5 * math.sqrt(2)
    True
    """
    d = np.asarray(direction, dtype=float)
    norm = float(np.linalg.norm(d))
    if norm <= 0:
        return 0.0
    xy = math.hypot(d[0], d[1]) / norm
    z = d[2] / norm
    limits = []
    if xy > 1e-12:
        limits.append(horizontal / xy)
    if abs(z) > 1e-12:
        limits.append((up if z > 0 else down) / abs(z))
    return float(min(limits))


# --------------------------------------------------------------------- 1-D profiles
def _change_time_s(dv: float, accel: float, jerk: float) -> float:
    dv = abs(dv)
    if dv <= 0:
        return 0.0
    if math.isinf(jerk):
        return dv / accel
    if dv >= accel * accel / jerk:
        return dv / accel + accel / jerk
    return 2.0 * math.sqrt(dv / jerk)


def speed_change(v0_m_s: float, v1_m_s: float, accel_m_s2: float, jerk_m_s3: float = math.inf) -> tuple[float, float]:
    """(duration s, distance m) of a jerk-limited change from ``v0`` to ``v1``.

    Symmetric S-curve: the distance is the mean speed times the duration. With
    ``jerk = inf`` the trapezoid's ramp, ``|v1^2 - v0^2| / (2 a)``:

    >>> speed_change(0.0, 10.0, 2.0)
    (5.0, 25.0)
    """
    t = _change_time_s(v1_m_s - v0_m_s, accel_m_s2, jerk_m_s3)
    return t, 0.5 * (v0_m_s + v1_m_s) * t


#: PX4's braking law never quite arrives: it ends at least this far before a stop.
_MIN_STOP_M = 0.05
#: Slower than this is standing still.
_CRAWL_M_S = 0.05


def _law_b(accel: float, jerk: float) -> float:
    return 0.0 if math.isinf(jerk) else 4.0 * accel * accel / jerk


def _law_speed(distance_m: float, v_end: float, accel: float, b: float) -> float:
    """PX4's computeMaxSpeedFromDistance: the speed allowed ``distance_m`` before the target."""
    v = 0.5 * (-b + math.sqrt(b * b + 4.0 * (2.0 * accel * max(distance_m, 0.0) + v_end * v_end)))
    return max(v, v_end)


def _law_brake3(v_from: float, v_end: float, accel: float, jerk: float, stop_m: float) -> tuple[float, float, float]:
    """(duration, distance, final speed) of braking along PX4's law toward ``v_end``.

    Along the law ``d(v) = (v^2 + b v - v_end^2) / (2 a)`` (``d`` the distance left), so
    ``dt = (2 v + b) / (2 a v) dv``; the law reaches ``v_end`` at ``b v_end / (2 a)`` and
    holds it. PX4 switches to the next item ``stop_m`` before the point (the acceptance
    radius; at the end the serving tolerance), so braking ends there, at the law's speed.
    """
    b = _law_b(accel, jerk)
    stop = max(stop_m, _MIN_STOP_M if v_end <= 0 else 0.0)
    d_reach = b * v_end / (2.0 * accel)  # where the law reaches v_end
    v_stop = _law_speed(stop, v_end, accel, b) if stop >= d_reach else v_end
    if v_from <= v_stop + 1e-12:
        return 0.0, 0.0, v_from
    dist = (v_from * v_from + b * v_from - v_end * v_end) / (2.0 * accel) - stop
    t = (v_from - v_stop) / accel + ((b / (2.0 * accel)) * math.log(v_from / v_stop) if b else 0.0)
    if stop < d_reach and v_end > 0:
        t += (d_reach - stop) / v_end  # the law's constant tail at v_end
    return t, max(dist, 0.0), v_stop


def _law_brake(v_from: float, v_end: float, accel: float, jerk: float, stop_m: float) -> tuple[float, float]:
    t, d, _ = _law_brake3(v_from, v_end, accel, jerk, stop_m)
    return t, d


def _law_eval(v_from: float, v_end: float, accel: float, jerk: float, stop_m: float, tau: np.ndarray):
    """(distance, speed, acceleration) at times ``tau`` while braking along PX4's law."""
    total, distance, v_stop = _law_brake3(v_from, v_end, accel, jerk, stop_m)
    b = _law_b(accel, jerk)
    vs = np.linspace(v_from, max(v_stop, 1e-9), 400)
    t_of_v = (v_from - vs) / accel + ((b / (2.0 * accel)) * np.log(v_from / vs) if b else 0.0)
    d0 = (v_from * v_from + b * v_from - v_end * v_end) / (2.0 * accel)
    s_of_v = d0 - (vs * vs + b * vs - v_end * v_end) / (2.0 * accel)
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, total)
    v = np.interp(tau, t_of_v, vs)
    s = np.interp(tau, t_of_v, s_of_v)
    tail = tau > t_of_v[-1]
    v[tail] = v_stop
    s[tail] = s_of_v[-1] + v_stop * (tau[tail] - t_of_v[-1])
    a = -2.0 * accel * v / (2.0 * v + b)
    a[tail] = 0.0
    return np.minimum(s, distance), v, a


@dataclass(frozen=True)
class LegProfile:
    """The speed along one straight leg over time.

    t_s, s_m, v_m_s, a_m_s2: (n,) samples from 0 to ``duration_s`` of the time, the
      distance along the leg, the speed and the acceleration along it.
    accel_end_s: when the acceleration phase ends; decel_start_s: when braking begins.
    """

    length_m: float
    v_start_m_s: float
    v_end_m_s: float
    v_peak_m_s: float
    duration_s: float
    accel_end_s: float
    decel_start_s: float
    t_s: np.ndarray
    s_m: np.ndarray
    v_m_s: np.ndarray
    a_m_s2: np.ndarray


def _scurve_eval(v0: float, v1: float, accel: float, jerk: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(distance, speed, acceleration) at times ``tau`` (n,) of the S-curve from v0 to v1."""
    dv = abs(v1 - v0)
    sign = 1.0 if v1 >= v0 else -1.0
    total = _change_time_s(dv, accel, jerk)
    if math.isinf(jerk):
        tj, a_peak = 0.0, accel
    else:
        tj = min(accel / jerk, math.sqrt(dv / jerk)) if dv > 0 else 0.0
        a_peak = jerk * tj
    ta = max(total - 2.0 * tj, 0.0)
    j = 0.0 if math.isinf(jerk) else jerk
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, total)
    s = np.empty_like(tau)
    v = np.empty_like(tau)
    a = np.empty_like(tau)
    # phase 1: jerk up
    p1 = tau <= tj
    u = tau[p1]
    a[p1] = sign * j * u
    v[p1] = v0 + sign * j * u**2 / 2
    s[p1] = v0 * u + sign * j * u**3 / 6
    v_a = v0 + sign * j * tj**2 / 2
    s_a = v0 * tj + sign * j * tj**3 / 6
    # phase 2: constant acceleration
    p2 = (tau > tj) & (tau <= tj + ta)
    u = tau[p2] - tj
    a[p2] = sign * a_peak
    v[p2] = v_a + sign * a_peak * u
    s[p2] = s_a + v_a * u + sign * a_peak * u**2 / 2
    v_b = v_a + sign * a_peak * ta
    s_b = s_a + v_a * ta + sign * a_peak * ta**2 / 2
    # phase 3: jerk down
    p3 = tau > tj + ta
    u = tau[p3] - tj - ta
    a[p3] = sign * (a_peak - j * u)
    v[p3] = v_b + sign * (a_peak * u - j * u**2 / 2)
    s[p3] = s_b + v_b * u + sign * (a_peak * u**2 / 2 - j * u**3 / 6)
    return s, v, a


def _brake(limits_braking: Braking, v_from: float, v_to: float, accel: float, jerk: float, stop_m: float) -> tuple[float, float]:
    if limits_braking == "distance-law" and not math.isinf(jerk):
        return _law_brake(v_from, v_to, accel, jerk, stop_m)
    return speed_change(v_from, v_to, accel, jerk)


def braking_speed_m_s(distance_m: float, end_speed_m_s: float, accel_m_s2: float, jerk_m_s3: float, braking: Braking = "s-curve") -> float:
    """The highest speed from which the vehicle can brake to ``end_speed`` within ``distance_m``.

    PX4's law in closed form; the S-curve by the quadratic of its long form (speed
    changes of at least ``A^2 / J``) or bisection below. The built-in vehicle flies by it.

    >>> braking_speed_m_s(25.0, 0.0, 2.0, math.inf)  # sqrt(2 a d)
    10.0
    """
    d = max(distance_m, 0.0)
    c = max(end_speed_m_s, 0.0)
    a, j = accel_m_s2, jerk_m_s3
    if math.isinf(a):
        return math.inf
    if braking == "distance-law" and not math.isinf(j):
        return _law_speed(d, c, a, _law_b(a, j))
    if math.isinf(j):
        return math.sqrt(c * c + 2.0 * a * d)
    k = a * a / j
    v = 0.5 * (-k + math.sqrt(k * k - 4.0 * (c * k - c * c - 2.0 * a * d)))
    if v - c >= k:
        return v
    return _bisect_max(lambda x: speed_change(x, c, a, j)[1] <= d, c, c + k, 40)


def _bisect_max(f, lo: float, hi: float, iterations: int = 60) -> float:
    """Largest x in [lo, hi] with f(x) true, f monotone (true then false); lo if none."""
    if f(hi):
        return hi
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if f(mid):
            lo = mid
        else:
            hi = mid
    return lo


def leg_profile(
    length_m: float,
    v_start_m_s: float,
    v_end_m_s: float,
    v_max_m_s: float,
    accel_m_s2: float,
    jerk_m_s3: float = math.inf,
    *,
    braking: Braking = "s-curve",
    stop_m: float = 0.0,
    dt_s: float = 0.02,
) -> LegProfile:
    """The fastest profile over ``length_m`` from ``v_start`` to ``v_end`` within the limits.

    Accelerate (S-curve) to the highest peak speed the length allows (at most
    ``v_max``), cruise, brake (S-curve, or PX4's law ending ``stop_m`` before the end
    when ``v_end`` is 0). End speeds the length cannot reach are lowered.

    >>> p = leg_profile(100.0, 0.0, 0.0, 10.0, 2.0)   # trapezoid: 5 s up, 5 s cruise, 5 s down
    >>> round(p.duration_s, 6), p.v_peak_m_s
    (15.0, 10.0)
    """
    if not (length_m >= 0 and math.isfinite(length_m)):
        raise InputError(f"leg length {length_m!r} m must be a finite non-negative number")
    # Speeds below a few centimetres a second are a stop (PX4's law would crawl for ever).
    v0 = min(v_start_m_s, v_max_m_s) if v_start_m_s >= _CRAWL_M_S else 0.0
    v1 = min(v_end_m_s, v_max_m_s) if v_end_m_s >= _CRAWL_M_S else 0.0
    law = braking == "distance-law" and not math.isinf(jerk_m_s3)
    stop = min(max(stop_m, _MIN_STOP_M if v1 == 0 else 0.0), length_m) if law else 0.0

    def brake(vp: float, vend: float) -> tuple[float, float]:
        return _brake(braking, vp, vend, accel_m_s2, jerk_m_s3, stop)

    # end speeds the leg can reach at all
    if v1 > v0:
        v1 = _bisect_max(lambda v: speed_change(v0, v, accel_m_s2, jerk_m_s3)[1] <= length_m - stop + 1e-9, v0, v1)
    elif v0 > v1:
        v0 = _bisect_max(lambda v: brake(v, v1)[1] <= length_m - stop + 1e-9, v1, v0)

    def fits(vp: float) -> bool:
        return speed_change(v0, vp, accel_m_s2, jerk_m_s3)[1] + brake(vp, v1)[1] <= length_m - stop + 1e-9

    vp = _bisect_max(fits, max(v0, v1), max(v_max_m_s, v0, v1))
    t_up, d_up = speed_change(v0, vp, accel_m_s2, jerk_m_s3)
    t_dn, d_dn = brake(vp, v1)
    cruise_m = max(length_m - stop - d_up - d_dn, 0.0)
    t_cruise = cruise_m / vp if vp > 0 else 0.0
    if vp <= 0 and length_m > 0:
        raise InputError("a leg needs a positive speed limit")
    duration = t_up + t_cruise + t_dn
    n = max(int(math.ceil(duration / dt_s)) + 1, 2)
    t = np.linspace(0.0, duration, n)
    s = np.empty(n)
    v = np.empty(n)
    a = np.empty(n)
    up = t <= t_up
    s[up], v[up], a[up] = _scurve_eval(v0, vp, accel_m_s2, jerk_m_s3, t[up])
    mid = (t > t_up) & (t <= t_up + t_cruise)
    s[mid], v[mid], a[mid] = d_up + vp * (t[mid] - t_up), vp, 0.0
    dn = t > t_up + t_cruise
    tau = t[dn] - t_up - t_cruise
    if law:
        sd, vd, ad = _law_eval(vp, v1, accel_m_s2, jerk_m_s3, stop, tau)
    else:
        sd, vd, ad = _scurve_eval(vp, v1, accel_m_s2, jerk_m_s3, tau)
    s[dn], v[dn], a[dn] = d_up + cruise_m + sd, vd, ad
    s[-1] = length_m - stop
    v_final = _law_brake3(vp, v1, accel_m_s2, jerk_m_s3, stop)[2] if law else v1
    return LegProfile(length_m, v0, v_final, vp, duration, t_up, t_up + t_cruise, t, s, v, a)


# --------------------------------------------------------------------- whole paths
@dataclass(frozen=True)
class FlightPrediction:
    """A predicted flight along a path.

    time_s: until the vehicle stops at the serving point.
    time_to_serving_s: until it is within ``tolerance_m`` of the serving point (what
      ``fly`` measures as reached).
    takeoff_s: the vertical take-off. energy_j: along the predicted profile, to the
      serving point (:func:`rotor_power_w` plus the climb's potential energy).
    leg_s: (k-1,) time on each leg (overlaps at ArduCopter's corners counted once, on the later leg;
      a hold counted on the leg that ends there).
    corner_speed_m_s: (k-2,) the speed at each inner point of the path.
    t_s, position_enu: (n,), (n, 3) the predicted track, sampled.
    """

    autopilot: Autopilot
    distance_m: float
    speed_m_s: float
    time_s: float
    time_to_serving_s: float
    takeoff_s: float
    energy_j: float
    tolerance_m: float
    leg_s: np.ndarray
    corner_speed_m_s: np.ndarray
    t_s: np.ndarray
    position_enu: np.ndarray

    def time_at_altitude_s(self, alt_m: float) -> float:
        """When the predicted track first reaches ``alt_m`` above its start (lift-off detection)."""
        z = self.position_enu[:, 2] - self.position_enu[0, 2]
        hit = np.flatnonzero(z >= alt_m)
        return float(self.t_s[hit[0]]) if hit.size else float("nan")

    def to_dict(self) -> dict:
        return {
            "autopilot": self.autopilot.value,
            "time_s": self.time_s,
            "time_to_serving_s": self.time_to_serving_s,
            "takeoff_s": self.takeoff_s,
            "energy_j": self.energy_j,
            "speed_m_s": self.speed_m_s,
            "tolerance_m": self.tolerance_m,
        }


#: Zeng, Xu and Zhang, "Energy Minimization for Wireless Communication With Rotary-Wing
#: UAV", IEEE Trans. Wireless Commun. 18(4), 2019, eq. (12) and Table I: blade profile
#: power P0 = 79.86 W, induced power Pi = 88.63 W, tip speed 120 m/s, mean rotor induced
#: velocity in hover 4.03 m/s, fuselage drag ratio 0.6, air density 1.225 kg/m^3, rotor
#: solidity 0.05, rotor disc area 0.503 m^2; weight W = 20 N (for the climb).
ROTOR_MODEL = {"p0_w": 79.86, "pi_w": 88.63, "u_tip_m_s": 120.0, "v0_m_s": 4.03, "d0": 0.6, "rho": 1.225, "s": 0.05, "area_m2": 0.503, "weight_n": 20.0}


def rotor_power_w(speed_m_s: np.ndarray) -> np.ndarray:
    """Propulsion power (W) of a rotary-wing UAV in level flight at ``speed_m_s`` (n,).

    Zeng, Xu and Zhang 2019, eq. (12); hovering costs P0 + Pi = 168.49 W:

    >>> round(float(rotor_power_w(np.array([0.0]))[0]), 2)
    168.49
    """
    m = ROTOR_MODEL
    v = np.asarray(speed_m_s, dtype=float)
    blade = m["p0_w"] * (1.0 + 3.0 * v**2 / m["u_tip_m_s"] ** 2)
    induced = m["pi_w"] * np.sqrt(np.sqrt(1.0 + v**4 / (4.0 * m["v0_m_s"] ** 4)) - v**2 / (2.0 * m["v0_m_s"] ** 2))
    parasite = 0.5 * m["d0"] * m["rho"] * m["s"] * m["area_m2"] * v**3
    return blade + induced + parasite


def _overlap_s(this: LegProfile, d_this: np.ndarray, nxt: LegProfile, d_next: np.ndarray, limits: FlightLimits, v_lim: float, dt_s: float) -> float:
    """ArduCopter's corner: how long before this leg's end the next leg starts (see module doc)."""
    t_max = min(nxt.accel_end_s, this.duration_s - this.decel_start_s)
    if t_max <= 0:
        return 0.0
    overlaps = np.arange(t_max, 0.0, -dt_s)
    half = overlaps / 2.0
    t_this = this.duration_s - half
    s1 = np.interp(t_this, this.t_s, this.s_m) - this.length_m
    v1 = np.interp(t_this, this.t_s, this.v_m_s)
    a1 = np.interp(t_this, this.t_s, this.a_m_s2)
    s2 = np.interp(half, nxt.t_s, nxt.s_m)
    v2 = np.interp(half, nxt.t_s, nxt.v_m_s)
    a2 = np.interp(half, nxt.t_s, nxt.a_m_s2)
    pos = s1[:, None] * d_this + s2[:, None] * d_next
    vel = v1[:, None] * d_this + v2[:, None] * d_next
    acc = a1[:, None] * d_this + a2[:, None] * d_next
    ok = (
        (np.linalg.norm(pos, axis=1) < limits.acceptance_radius_m)
        & (np.linalg.norm(vel, axis=1) < v_lim + 1e-6)
        & (np.hypot(acc[:, 0], acc[:, 1]) < limits.corner_accel_m_s2)
        & (np.abs(acc[:, 2]) < max(limits.accel_up_m_s2, limits.accel_down_m_s2) + 1e-9)
    )
    hit = np.flatnonzero(ok)
    return float(overlaps[hit[0]]) if hit.size else 0.0


def corner_speed_m_s(previous_enu: np.ndarray, corner_enu: np.ndarray, next_enu: np.ndarray, limits: FlightLimits) -> float:
    """Speed at a waypoint from the circle tangent to both legs at the acceptance radius.

    PX4's ``computeMaxSpeedInWaypoint``: ``sqrt(a_corner * R * tan(alpha / 2))``, alpha
    the horizontal angle between the legs at the corner (180 deg = straight on: no
    limit, inf); 0 when a leg is vertical or shorter than a millimetre.

    >>> l = autopilot_defaults("px4")   # 3 m/s^2 x 0.5, R = 2 m, 90 deg: sqrt(3)
    >>> round(corner_speed_m_s(np.array([0, 0, 0.]), np.array([10, 0, 0.]), np.array([10, 10, 0.]), l), 4)
    1.7321
    """
    a = np.asarray(previous_enu, dtype=float)[:2] - np.asarray(corner_enu, dtype=float)[:2]
    b = np.asarray(next_enu, dtype=float)[:2] - np.asarray(corner_enu, dtype=float)[:2]
    la, lb = float(np.hypot(*a)), float(np.hypot(*b))
    if la < 1e-3 or lb < 1e-3:
        return 0.0
    alpha = math.acos(float(np.clip(a @ b / (la * lb), -1.0, 1.0)))
    if alpha >= math.pi - 1e-9:
        return math.inf
    return math.sqrt(limits.corner_accel_m_s2 * limits.acceptance_radius_m * math.tan(alpha / 2.0))


def overlap_corner(previous_enu: np.ndarray, corner_enu: np.ndarray, next_enu: np.ndarray, limits: FlightLimits, speed_m_s: float, dt_s: float = 0.02) -> tuple[float, float]:
    """ArduCopter's corner as (speed at the turn's middle, distance before the corner the next leg starts).

    Both legs are rest-to-rest S-curves; the next starts as soon as the blend allows
    (see the module docstring). (0, 0) when they do not overlap: the vehicle stops.
    """
    a = np.asarray(previous_enu, dtype=float)
    b = np.asarray(corner_enu, dtype=float)
    c = np.asarray(next_enu, dtype=float)
    legs, dirs, v_lim = [], [], []
    for start, end in ((a, b), (b, c)):
        vector = end - start
        length = float(np.linalg.norm(vector))
        if length < 1e-6:
            return 0.0, 0.0
        d = vector / length
        v = kinematic_limit(d, min(speed_m_s, limits.max_speed_m_s), limits.climb_speed_m_s, limits.descent_speed_m_s)
        acc = kinematic_limit(d, limits.accel_m_s2, limits.accel_up_m_s2, limits.accel_down_m_s2)
        jerk = limits.vertical_jerk_m_s3 if math.hypot(d[0], d[1]) < 1e-6 else limits.jerk_m_s3
        legs.append(leg_profile(length, 0.0, 0.0, v, acc, jerk, dt_s=dt_s))
        dirs.append(d)
        v_lim.append(v)
    overlap = _overlap_s(legs[0], dirs[0], legs[1], dirs[1], limits, min(v_lim), dt_s)
    if overlap <= 0:
        return 0.0, 0.0
    this, nxt = legs
    t_start = this.duration_s - overlap
    remaining = this.length_m - float(np.interp(t_start, this.t_s, this.s_m))
    half = overlap / 2.0
    v_mid = float(np.interp(this.duration_s - half, this.t_s, this.v_m_s)) * dirs[0] + float(np.interp(half, nxt.t_s, nxt.v_m_s)) * dirs[1]
    return float(np.linalg.norm(v_mid)), remaining


def _corner_speeds(points: np.ndarray, v_legs: np.ndarray, limits: FlightLimits) -> np.ndarray:
    """The corner speed at each inner point, within both legs' limits."""
    n = len(points)
    out = np.zeros(max(n - 2, 0))
    for k in range(1, n - 1):
        v = corner_speed_m_s(points[k - 1], points[k], points[k + 1], limits)
        v = min(v, stop_ahead_speed_m_s(points[k], points[k + 1], limits))
        out[k - 1] = min(v, v_legs[k - 1], v_legs[k])
    return out


def stop_ahead_speed_m_s(corner_enu: np.ndarray, next_enu: np.ndarray, limits: FlightLimits) -> float:
    """PX4 plans each waypoint able to stop at the one after it (``computeXYSpeedFromWaypoints``
    looks at the current, next and next-but-one points only): the speed at a corner is
    at most the braking speed over the horizontal distance to the next point. Seen on PX4
    SITL: a spline with waypoints 8 m apart is flown at 3-4 m/s. ArduCopter: no limit."""
    if limits.corner_rule != "circle":
        return math.inf
    gap = float(np.hypot(*(np.asarray(next_enu, dtype=float)[:2] - np.asarray(corner_enu, dtype=float)[:2])))
    if gap < 1e-3:
        return 0.0
    return braking_speed_m_s(gap, 0.0, limits.accel_m_s2, limits.jerk_m_s3, limits.braking)


_G_M_S2 = 9.80665
#: The vehicle has settled on its last setpoint within this distance.
_SETTLED_M = 0.05


def track_response(
    t_s: np.ndarray, position_enu: np.ndarray, velocity_enu: np.ndarray, tracking: Tracking, *, settle_s: float = 30.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The airframe's flight along a trajectory of setpoints, through PX4's cascade (:class:`Tracking`).

    ``t_s`` (n,) uniform samples of the setpoints' own time; ``position_enu``,
    ``velocity_enu`` (n, 3). Integrated with the same step; the trajectory's time ``tau``
    runs slower while the vehicle is behind. Returns (t_s (m,), position (m, 3),
    velocity (m, 3), tau (m,)): the vehicle's track until ``tau`` reaches the end, then
    ``settle_s`` at most until it is within 5 cm of it.

    With no drag the vehicle starting on its setpoint follows it exactly:

    >>> t = np.arange(0.0, 10.0, 0.02); x = np.where(t < 5, 0.5 * t**2, 12.5 + 5 * (t - 5))
    >>> v = np.where(t < 5, t, 5.0)
    >>> trk = Tracking(0.95, 1.8, 0.4, 0.0, 1.0, 4.0, 2.0, 2.0, 45.0, 0.0, 0.0)
    >>> _, p, _, _ = track_response(t, np.column_stack([x, 0 * t, 0 * t]), np.column_stack([v, 0 * t, 0 * t]), trk)
    >>> bool(abs(p[len(t) - 1, 0] - x[-1]) < 0.05)
    True
    """
    t_ref = np.asarray(t_s, dtype=float)
    ref_p = np.asarray(position_enu, dtype=float)
    ref_v = np.asarray(velocity_enu, dtype=float)
    n = len(t_ref)
    if n < 2:
        return t_ref.copy(), ref_p.copy(), ref_v.copy(), t_ref.copy()
    dt = float(t_ref[1] - t_ref[0])
    ref_a = np.gradient(ref_v, t_ref, axis=0)
    # one flat list per quantity and axis: the loop below runs on Python floats (fast enough, no numpy per step)
    px_r, py_r, pz_r = (ref_p[:, k].tolist() for k in range(3))
    vx_r, vy_r, vz_r = (ref_v[:, k].tolist() for k in range(3))
    ax_r, ay_r, az_r = (ref_a[:, k].tolist() for k in range(3))
    end_tau = float(t_ref[-1])
    tr = t_ref.tolist()
    kp, kpz = tracking.position_p_per_s, tracking.z_position_p_per_s
    kv, kvz = tracking.velocity_p_per_s, tracking.z_velocity_p_per_s
    ki, kiz = tracking.velocity_i_per_s2, tracking.z_velocity_i_per_s2
    kd = tracking.velocity_d
    drag, dragz = tracking.drag_per_s, tracking.vertical_drag_per_s
    tan_tilt = math.tan(math.radians(tracking.tilt_max_deg))
    arw = 2.0 / kv
    err_max = tracking.max_error_m
    x, y, z = px_r[0], py_r[0], pz_r[0]
    vx, vy, vz = vx_r[0], vy_r[0], vz_r[0]
    ix = iy = iz = 0.0
    dvx = dvy = 0.0
    tau = 0.0
    out_t, out_tau = [0.0], [0.0]
    out_p, out_v = [(x, y, z)], [(vx, vy, vz)]
    settle_steps = int(round(settle_s / dt))
    steps = 0
    limit = 4 * n + settle_steps
    while steps < limit:
        i = min(int(tau / dt), n - 2)
        f = min(max((tau - tr[i]) / (tr[i + 1] - tr[i]), 0.0), 1.0)  # (only the last gap may be shorter)
        g = 1.0 - f
        ex = g * px_r[i] + f * px_r[i + 1] - x
        ey = g * py_r[i] + f * py_r[i + 1] - y
        ez = g * pz_r[i] + f * pz_r[i + 1] - z
        if tau >= end_tau:
            if ex * ex + ey * ey + ez * ez < _SETTLED_M**2 or settle_steps <= 0:
                break
            settle_steps -= 1
            Vx = Vy = Vz = Ax = Ay = Az = 0.0
            stretch = 0.0
        else:
            Vx, Vy, Vz = g * vx_r[i] + f * vx_r[i + 1], g * vy_r[i] + f * vy_r[i + 1], g * vz_r[i] + f * vz_r[i + 1]
            Ax, Ay, Az = g * ax_r[i] + f * ax_r[i + 1], g * ay_r[i] + f * ay_r[i + 1], g * az_r[i] + f * az_r[i + 1]
            behind = ex * Vx + ey * Vy >= 0.0
            stretch = 1.0 - min(math.hypot(ex, ey) / err_max, 1.0) if (behind and err_max > 0) else 1.0
        evx = Vx + kp * ex - vx
        evy = Vy + kp * ey - vy
        evz = Vz + kpz * ez - vz
        acx = Ax + kv * evx + ix - kd * dvx
        acy = Ay + kv * evy + iy - kd * dvy
        acz = Az + kvz * evz + iz
        h_max = max(_G_M_S2 + acz, 0.0) * tan_tilt
        h = math.hypot(acx, acy)
        if h > h_max:  # the tilt limit, and the anti-windup of the horizontal integrator
            scale = h_max / h
            evx -= arw * acx * (1.0 - scale)
            evy -= arw * acy * (1.0 - scale)
            acx *= scale
            acy *= scale
        ix += ki * evx * dt
        iy += ki * evy * dt
        iz += kiz * evz * dt
        dvx = acx - drag * vx
        dvy = acy - drag * vy
        vx += dvx * dt
        vy += dvy * dt
        vz += (acz - dragz * vz) * dt
        x += vx * dt
        y += vy * dt
        z += vz * dt
        tau = min(tau + stretch * dt, end_tau)
        steps += 1
        out_t.append(steps * dt)
        out_tau.append(tau)
        out_p.append((x, y, z))
        out_v.append((vx, vy, vz))
    return np.array(out_t), np.array(out_p), np.array(out_v), np.array(out_tau)


def hold_pause_s(leg: LegProfile, direction: np.ndarray, hold_s: float, limits: FlightLimits) -> float:
    """How long after ``leg`` (braking onto a NAV_LOITER_TIME point) ends the next leg starts.

    ArduCopter (``mode_auto.cpp`` ``verify_loiter_time``): the clock starts once
    ``reached_wp_destination()``, i.e. when the leg's S-curve has finished at the point:
    ``hold_s`` after the leg's end. PX4 (``navigator/mission_block.cpp``
    ``is_mission_item_reached``): it starts once the vehicle is within ``NAV_ACC_RAD``
    horizontally and ``NAV_MC_ALT_RAD`` vertically, while still braking: ``hold_s``
    after that moment, or none if the braking outlasts it. ``direction`` (3,) unit vector.
    """
    if limits.corner_rule == "overlap":
        return float(hold_s)
    d = np.asarray(direction, dtype=float)
    left = leg.length_m - leg.s_m  # distance to the point along the leg, (n,)
    inside = (left * math.hypot(d[0], d[1]) <= limits.acceptance_radius_m + 1e-9) & (
        left * abs(d[2]) <= max(limits.vertical_acceptance_m, 1e-9) + 1e-9)
    t_in = float(leg.t_s[np.flatnonzero(inside)[0]]) if inside.any() else leg.duration_s
    return max(t_in + float(hold_s) - leg.duration_s, 0.0)


def predict_flight(
    path_enu: np.ndarray,
    limits: FlightLimits,
    *,
    speed_m_s: float | None = None,
    tolerance_m: float = 2.0,
    vertical_takeoff: bool = True,
    start_speed_m_s: float = 0.0,
    airborne: bool = False,
    holds_s: Mapping[int, float] | None = None,
    dt_s: float = 0.02,
) -> FlightPrediction:
    """Predict the flight along ``path_enu`` (k, 3) local metres with ``limits``.

    ``speed_m_s`` is the mission's horizontal speed (DO_CHANGE_SPEED; default the
    limits' cruise speed), capped at ``max_speed_m_s``. With ``vertical_takeoff`` the
    first leg, if vertical, climbs at the take-off speed (PX4: up to MPC_LAND_ALT1).
    ``tolerance_m``: the serving point counts as reached within this distance.
    ``start_speed_m_s``: the speed along the first leg at the start (default at rest).
    ``airborne``: the vehicle starts in the air (PX4's slow take-off does not apply; seen
    on PX4 SITL: a mission's take-off item started in the air climbs at the climb limit).
    ``holds_s``: path index -> seconds the vehicle holds at that inner point (a
    NAV_LOITER_TIME item: a tour's user). It stops there and holds (:func:`hold_pause_s`),
    then starts the next leg from rest; a hold at the last point comes after the serving.
    """
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(path)):
        raise InputError("the path to predict has non-finite coordinates")
    speed = limits.speed_m_s if speed_m_s is None else float(speed_m_s)
    if not (math.isfinite(speed) and speed > 0):
        raise InputError(f"speed {speed_m_s!r} m/s must be positive")
    speed = min(speed, limits.max_speed_m_s)
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-6
    points = path[keep]
    hold = np.zeros(len(points))
    kept = np.flatnonzero(keep)
    for index, seconds in (holds_s or {}).items():
        if not (math.isfinite(seconds) and seconds >= 0):
            raise InputError(f"hold {seconds!r} s at path point {index} must be zero or positive")
        if not 0 <= int(index) < len(path):
            raise InputError(f"hold at path point {index}: the path has {len(path)} points")
        hold[int(np.searchsorted(kept, int(index), side="right")) - 1] += float(seconds)  # a repeated point: its first copy
    # PX4 climbs slowly below MPC_LAND_ALT1: split the take-off there.
    if airborne:
        limits = replace(limits, takeoff_slow_alt_m=0.0, takeoff_speed_m_s=limits.climb_speed_m_s,
                         takeoff_accel_m_s2=limits.accel_up_m_s2)
    if vertical_takeoff and len(points) > 1 and limits.takeoff_slow_alt_m > 0:
        first = points[1] - points[0]
        top = points[0, 2] + limits.takeoff_slow_alt_m
        if np.hypot(first[0], first[1]) < 1e-6 and first[2] > 0 and points[1, 2] > top + 1e-6:
            points = np.vstack([points[:1], [[points[0, 0], points[0, 1], top]], points[1:]])
            hold = np.insert(hold, 1, 0.0)
    n = len(points)
    holding = np.zeros(n, dtype=bool)
    holding[1:-1] = hold[1:-1] > 0
    if n < 2:
        pos = points[:1] if n else np.zeros((1, 3))
        return FlightPrediction(limits.autopilot, 0.0, speed, 0.0, 0.0, 0.0, 0.0, tolerance_m, np.zeros(0), np.zeros(0), np.zeros(1), pos)
    seg = np.diff(points, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    distance_m = float(lengths.sum())
    dirs = seg / lengths[:, None]
    takeoff_legs = 0
    v_legs = np.empty(n - 1)
    a_legs = np.empty(n - 1)
    j_legs = np.empty(n - 1)
    for i, d in enumerate(dirs):
        vertical = math.hypot(d[0], d[1]) < 1e-6
        is_takeoff = vertical_takeoff and vertical and d[2] > 0 and i == takeoff_legs
        if is_takeoff:
            takeoff_legs += 1
            slow = limits.takeoff_slow_alt_m > 0 and points[i + 1, 2] - points[0, 2] <= limits.takeoff_slow_alt_m + 1e-6
            v_legs[i] = limits.takeoff_speed_m_s if (slow or limits.takeoff_slow_alt_m == 0) else limits.climb_speed_m_s
            a_legs[i] = limits.takeoff_accel_m_s2 if slow or limits.takeoff_slow_alt_m == 0 else limits.accel_up_m_s2
        else:
            v_legs[i] = kinematic_limit(d, speed, limits.climb_speed_m_s, limits.descent_speed_m_s)
            a_legs[i] = kinematic_limit(d, limits.accel_m_s2, limits.accel_up_m_s2, limits.accel_down_m_s2)
        j_legs[i] = limits.vertical_jerk_m_s3 if vertical else limits.jerk_m_s3
    # Where a leg ends at rest, PX4's braking law stops short: at the serving tolerance on
    # the last leg, the vertical acceptance after the take-off, the waypoint radius else.
    stops = np.zeros(n - 1)
    for i in range(n - 1):
        if i == n - 2:
            stops[i] = tolerance_m
        elif i < takeoff_legs:
            stops[i] = limits.vertical_acceptance_m
        elif holding[i + 1]:
            stops[i] = 0.0  # a hold: PX4 brakes onto the point (the hold's clock runs meanwhile)
        else:
            stops[i] = limits.acceptance_radius_m  # PX4 switches this far out (any speed)
    junction = np.zeros(n)
    junction[0] = min(max(start_speed_m_s, 0.0), v_legs[0])
    if limits.corner_rule == "circle":
        junction[1:-1] = _corner_speeds(points, v_legs, limits)
        junction[1 : takeoff_legs + 1] = np.minimum(junction[1 : takeoff_legs + 1], v_legs[:takeoff_legs])
        if takeoff_legs:
            junction[takeoff_legs] = 0.0  # the take-off item ends at rest
        junction[holding] = 0.0  # a hold is at rest
        for i in range(n - 2, -1, -1):  # backward: brake in time
            if junction[i] > junction[i + 1]:
                stop = stops[i] if junction[i + 1] == 0 else 0.0
                cap = _bisect_max(
                    lambda v: _brake(limits.braking, v, junction[i + 1], a_legs[i], j_legs[i], stop)[1] <= lengths[i] - stop,
                    junction[i + 1], junction[i],
                )
                junction[i] = min(junction[i], cap)
        for i in range(n - 1):  # forward: accelerate in time
            if junction[i + 1] > junction[i]:
                cap = _bisect_max(
                    lambda v: speed_change(junction[i], v, a_legs[i], j_legs[i])[1] <= lengths[i],
                    junction[i], junction[i + 1],
                )
                junction[i + 1] = min(junction[i + 1], cap)
    # Legs in order; where PX4 switches to the next item short of a point (its braking law
    # ends ``stop`` before it), the next leg starts from there.
    legs = []
    here = points[0].copy()
    for i in range(n - 1):
        vector = points[i + 1] - here
        length = float(np.linalg.norm(vector))
        if length > 1e-9 and not np.allclose(vector / length, dirs[i]):
            dirs[i] = vector / length
            if i >= takeoff_legs:
                v_legs[i] = kinematic_limit(dirs[i], speed, limits.climb_speed_m_s, limits.descent_speed_m_s)
                a_legs[i] = kinematic_limit(dirs[i], limits.accel_m_s2, limits.accel_up_m_s2, limits.accel_down_m_s2)
        lengths[i] = length
        if i == 0:
            v_start = junction[0]
        elif limits.corner_rule == "overlap" or holding[i]:
            v_start = 0.0  # ArduCopter: each leg is its own S-curve from rest, blended at the corner
        else:
            v_start = min(legs[-1].v_end_m_s, v_legs[i])
        leg = leg_profile(
            length, v_start, junction[i + 1], v_legs[i], a_legs[i], j_legs[i],
            braking=limits.braking, stop_m=stops[i], dt_s=dt_s,
        )
        legs.append(leg)
        here = here + dirs[i] * float(leg.s_m[-1])
    starts = np.zeros(n - 1)
    overlaps = np.zeros(n - 1)
    pauses = np.zeros(n - 1)
    for i in range(n - 2):
        if holding[i + 1]:
            pauses[i] = hold_pause_s(legs[i], dirs[i], hold[i + 1], limits)
        elif limits.corner_rule == "overlap" and i + 1 >= takeoff_legs and i >= takeoff_legs:
            overlaps[i] = _overlap_s(legs[i], dirs[i], legs[i + 1], dirs[i + 1], limits, min(v_legs[i], v_legs[i + 1]), dt_s)
        # the next leg never starts before this one did
        overlaps[i] = min(overlaps[i], legs[i].duration_s)
        starts[i + 1] = starts[i] + legs[i].duration_s - overlaps[i] + pauses[i]
    total = float(starts[-1] + legs[-1].duration_s)
    t = np.arange(0.0, total + dt_s, dt_s)
    t[-1] = min(t[-1], total)
    pos = np.repeat(points[:1], len(t), axis=0)
    vel = np.zeros((len(t), 3))
    for i, leg in enumerate(legs):
        local = t - starts[i]
        s = np.interp(local, leg.t_s, leg.s_m, left=0.0, right=leg.s_m[-1])
        v = np.interp(local, leg.t_s, leg.v_m_s, left=0.0, right=0.0)
        pos += s[:, None] * dirs[i]
        vel += v[:, None] * dirs[i]
    end = points[-1]
    # reached as ``fly`` sees it: on the last leg (the serving item), within the tolerance
    near = np.flatnonzero((np.linalg.norm(pos - end, axis=1) <= tolerance_m) & (t >= starts[-1]))
    served = float(t[near[0]]) if near.size else total
    if limits.tracking is not None:
        # the airframe follows these setpoints through the autopilot's controllers (Tracking)
        t_ref, total_ref = t, total
        t, pos, vel, tau = track_response(t_ref, pos, vel, limits.tracking)
        on_last = tau >= starts[-1]
        # (the setpoints may end right at the tolerance: the vehicle settles within 5 cm of them)
        near = np.flatnonzero((np.linalg.norm(pos - end, axis=1) <= tolerance_m + _SETTLED_M) & on_last)
        served = float(t[near[0]]) if near.size else float(t[-1])
        total = float(t[np.flatnonzero(tau >= total_ref - 1e-9)[0]]) if np.any(tau >= total_ref - 1e-9) else float(t[-1])
    power = rotor_power_w(np.hypot(vel[:, 0], vel[:, 1])) + ROTOR_MODEL["weight_n"] * np.maximum(vel[:, 2], 0.0)
    upto = t <= served
    energy = float(np.trapezoid(power[upto], t[upto])) if upto.sum() > 1 else 0.0
    leg_s = np.array([leg.duration_s for leg in legs]) - np.concatenate([[0.0], overlaps[:-1]]) + pauses
    takeoff_s = float(sum(leg.duration_s for leg in legs[:takeoff_legs]))
    return FlightPrediction(
        limits.autopilot, distance_m, speed, total, served, takeoff_s, energy, tolerance_m,
        leg_s, junction[1:-1].copy(), t, pos,
    )


def with_speed(limits: FlightLimits, speed_m_s: float) -> FlightLimits:
    """The same limits with another cruise speed."""
    return replace(limits, speed_m_s=speed_m_s)


#: The autopilots a report predicts the flight for, with their default parameters.
PREDICTED_AUTOPILOTS = (Autopilot.ARDUPILOT, Autopilot.PX4)


def predicted_figures(path_enu: np.ndarray, speed_m_s: float, vehicle: FlightLimits | None = None) -> dict:
    """The report's predicted flight, flat: ``predicted_<autopilot>_<figure>`` per autopilot.

    Next to the paper's figures (``distance_m``, ``energy_j``, ``time_s = distance /
    speed``), for Table 5 comparisons, these are what the vehicle is predicted to take on
    ArduCopter and on PX4, at the mission's ``speed_m_s`` (capped by the autopilot):
    ``flight_time_s`` until it stops at the serving point, ``time_to_serving_s`` until it
    is within 2 m of it (what ``fly`` calls reached), ``takeoff_s``, and
    ``energy_profile_j`` along the predicted speed profile to the serving point
    (:func:`rotor_power_w`, Zeng, Xu and Zhang 2019). Each autopilot's default
    parameters, but the connected ``vehicle``'s own limits for its autopilot (``plan
    --connect``); ``predicted_<autopilot>_parameters`` says which ("defaults" or where
    they were read). A ``generic`` vehicle is predicted by PX4's rules.
    """
    chosen = {a: autopilot_defaults(a) for a in PREDICTED_AUTOPILOTS}
    if vehicle is not None:
        chosen[Autopilot.PX4 if vehicle.autopilot is Autopilot.GENERIC else vehicle.autopilot] = vehicle
    out: dict = {}
    for autopilot, lim in chosen.items():
        p = predict_flight(path_enu, lim, speed_m_s=speed_m_s)
        name = autopilot.value
        out[f"predicted_{name}_flight_time_s"] = p.time_s
        out[f"predicted_{name}_time_to_serving_s"] = p.time_to_serving_s
        out[f"predicted_{name}_takeoff_s"] = p.takeoff_s
        out[f"predicted_{name}_energy_profile_j"] = p.energy_j
        out[f"predicted_{name}_parameters"] = lim.source
    return out


def predict_from_mission_start(
    path_enu: np.ndarray, limits: FlightLimits, *, speed_m_s: float, start_alt_m: float, tolerance_m: float = 2.0,
    start_climb_m_s: float = 0.0, holds_s: Mapping[int, float] | None = None,
) -> FlightPrediction:
    """The flight from where ``fly`` starts the mission: ``start_alt_m`` above home, climbing at ``start_climb_m_s``.

    ``fly`` first takes off to a couple of metres (the autopilot's own take-off), then
    starts the mission: the rest of the planned ``path_enu`` (k, 3) (its first point on
    the ground at home, its second the top of the vertical take-off) is flown from there.
    Measuring from the mission start leaves out arming and the autopilot's pre-flight
    checks, which no model of the path can predict. ``holds_s``: index into ``path_enu`` ->
    seconds held there (:func:`predict_flight`).
    """
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    if len(path) < 2:
        return predict_flight(path, limits, speed_m_s=speed_m_s, tolerance_m=tolerance_m)
    skipped = 1 if start_alt_m < path[1, 2] else 2
    rest = path[skipped:]
    start = np.array([[path[0, 0], path[0, 1], path[0, 2] + max(start_alt_m, 0.0)]])
    climbing = rest[0, 2] > start[0, 2] and np.allclose(rest[0, :2], start[0, :2])
    # path[skipped + j] is point 1 + j of the flown path
    holds = {int(k) - skipped + 1: h for k, h in (holds_s or {}).items() if int(k) >= skipped}
    return predict_flight(np.vstack([start, rest]), limits, speed_m_s=speed_m_s, tolerance_m=tolerance_m,
                          start_speed_m_s=max(start_climb_m_s, 0.0) if climbing else 0.0,
                          airborne=start_alt_m >= 0.5, holds_s=holds)


# --------------------------------------------------------------------- planner cost
#: What a planner may minimise: the paper's distance-based energy, the predicted flight
#: time, or the energy along the predicted speed profile.
OBJECTIVES = ("energy", "time", "profile-energy")


def _batch_change_s(dv: np.ndarray, accel: np.ndarray, jerk: float) -> np.ndarray:
    dv = np.abs(dv)
    if math.isinf(jerk):
        return dv / accel
    long = dv >= accel**2 / jerk
    return np.where(long, dv / accel + accel / jerk, 2.0 * np.sqrt(dv / jerk))


def _finite(values: np.ndarray, fill: float) -> np.ndarray:
    return np.where(np.isfinite(values), values, fill)


def _batch_legs(paths_enu: np.ndarray, limits: FlightLimits, speed_m_s: float):
    """(lengths, speed limits, per-leg time) of a batch of polylines ``(..., k, 3)``."""
    paths = np.asarray(paths_enu, dtype=float)
    seg = np.diff(paths, axis=-2)
    length = np.linalg.norm(seg, axis=-1)
    safe = np.maximum(length, 1e-9)
    d = seg / safe[..., None]
    xy = np.hypot(d[..., 0], d[..., 1])
    z = d[..., 2]
    speed = min(speed_m_s, limits.max_speed_m_s)
    with np.errstate(divide="ignore", invalid="ignore"):
        v_xy = np.where(xy > 1e-9, speed / xy, np.inf)
        v_z = np.where(np.abs(z) > 1e-9, np.where(z > 0, limits.climb_speed_m_s, limits.descent_speed_m_s) / np.abs(z), np.inf)
        a_xy = np.where(xy > 1e-9, limits.accel_m_s2 / xy, np.inf)
        a_z = np.where(np.abs(z) > 1e-9, np.where(z > 0, limits.accel_up_m_s2, limits.accel_down_m_s2) / np.abs(z), np.inf)
    # a zero-length leg has no direction: any finite limits (its time is 0)
    v = _finite(np.minimum(v_xy, v_z), 1.0)
    a = _finite(np.minimum(a_xy, a_z), 1.0)
    # corner speeds: the tangent circle at each inner point (both autopilots' rule of thumb)
    corner = np.zeros(paths.shape[:-2] + (paths.shape[-2],))
    if paths.shape[-2] > 2:
        u_in = -seg[..., :-1, :2]
        u_out = seg[..., 1:, :2]
        n_in = np.linalg.norm(u_in, axis=-1)
        n_out = np.linalg.norm(u_out, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            cos_alpha = np.clip(np.einsum("...i,...i->...", u_in, u_out) / (n_in * n_out), -1.0, 1.0)
        alpha = np.arccos(np.nan_to_num(cos_alpha, nan=-1.0))
        tan_half = np.tan(np.minimum(alpha, math.pi - 1e-6) / 2.0)
        c = np.sqrt(limits.corner_accel_m_s2 * max(limits.acceptance_radius_m, 0.1) * tan_half)
        c = np.where((n_in > 1e-3) & (n_out > 1e-3), c, 0.0)
        a_in, a_out = a[..., :-1], a[..., 1:]
        if limits.corner_rule == "circle":
            # PX4 keeps the speed at a waypoint low enough to stop at the next one
            b = 0.0 if math.isinf(limits.jerk_m_s3) else 4.0 * a_out**2 / limits.jerk_m_s3
            c = np.minimum(c, 0.5 * (-b + np.sqrt(b * b + 8.0 * a_out * n_out)))
        else:
            # ArduCopter blends two rest-to-rest S-curves: no faster than either short leg's peak
            def peak(acc, length):
                k = 0.0 if math.isinf(limits.jerk_m_s3) else acc**2 / limits.jerk_m_s3
                return 0.5 * (-k + np.sqrt(k * k + 4.0 * acc * length))

            c = np.minimum(c, np.minimum(peak(a_in, length[..., :-1]), peak(a_out, length[..., 1:])))
        corner[..., 1:-1] = np.minimum(c, np.minimum(v[..., :-1], v[..., 1:]))
    jerk = limits.jerk_m_s3
    lost_in = _batch_change_s(v - corner[..., :-1], a, jerk) * (v - corner[..., :-1]) / (2.0 * v)
    lost_out = _batch_change_s(v - corner[..., 1:], a, jerk) * (v - corner[..., 1:]) / (2.0 * v)
    t = np.where(length > 1e-9, length / v + lost_in + lost_out, 0.0)
    return length, v, t


def batch_time_s(paths_enu: np.ndarray, limits: FlightLimits, speed_m_s: float) -> np.ndarray:
    """Predicted flight time of a batch of polylines ``(..., k, 3) -> (...)``, for planners.

    A fast, vectorised form of :func:`predict_flight`: each leg takes its length at its
    speed limit plus the time lost in the S-curves from the corner speed before it and to
    the corner speed after it (corner speeds by the tangent-circle rule, 0 at both ends).
    For a leg too short to reach its limit that over-estimates (``L/V + V/A >= 2
    sqrt(L/A)``), so it is an upper bound there; it is monotone in every leg's length.

    >>> l = autopilot_defaults("px4")
    >>> float(batch_time_s(np.array([[0, 0, 10.], [300, 0, 10.]]), l, 10.0)) > 300 / 10.0
    True
    """
    return _batch_legs(paths_enu, limits, speed_m_s)[2].sum(axis=-1)


def batch_profile_energy_j(paths_enu: np.ndarray, limits: FlightLimits, speed_m_s: float) -> np.ndarray:
    """Energy along the predicted profile of a batch of polylines ``(..., k, 3) -> (...)``, for planners.

    Each leg's time at the power of its cruise speed's horizontal part (:func:`rotor_power_w`),
    plus the climb's potential energy: hovering while slowing for turns costs, as it does
    in flight.
    """
    paths = np.asarray(paths_enu, dtype=float)
    length, v, t = _batch_legs(paths, limits, speed_m_s)
    seg = np.diff(paths, axis=-2)
    with np.errstate(divide="ignore", invalid="ignore"):
        xy_fraction = np.where(length > 1e-9, np.hypot(seg[..., 0], seg[..., 1]) / np.maximum(length, 1e-9), 0.0)
    power = rotor_power_w(np.where(np.isfinite(v), v, 0.0) * xy_fraction)
    climb = ROTOR_MODEL["weight_n"] * np.maximum(seg[..., 2], 0.0)
    return (power * t + climb).sum(axis=-1)
