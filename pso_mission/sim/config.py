"""How the simulated vehicle is configured: addresses, home, autopilot conventions, speeds."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from pso_mission.mavlink.flighttime import FlightLimits, autopilot_defaults, limits_from_params
from pso_mission.mavlink.mission import Autopilot
from pso_mission.model.geodesy import GeoPoint

__all__ = ["SimConfig", "DEFAULT_SIM_URL", "DEFAULT_HOME"]

#: Where PX4 SITL sends its API link; MAVSDK apps connect with ``udpin://127.0.0.1:14540``.
DEFAULT_SIM_URL = "udpout://127.0.0.1:14540"
#: PX4 SITL's default home (Zurich, Irchel park), AMSL metres.
DEFAULT_HOME = GeoPoint(47.397742, 8.545594, 488.0)


@dataclass(frozen=True)
class SimConfig:
    """How the simulated vehicle behaves.

    ``connect_url`` is ``udpout://HOST:PORT`` (send to a listening ground station, as
    PX4 SITL does) or ``udpin://HOST:PORT`` (listen; reply to whoever spoke last).
    Speeds in m/s of simulated time; ``speedup`` scales simulated time to wall time.
    ``reject_seq``: answer the upload of that item with MISSION_ACK ``MAV_MISSION_INVALID``.
    ``system_id``: the MAVLink system id (several simulators on one ground link need different ones).
    ``mission_timeout_s``/``mission_retry_s``: how long an upload may stall before the
    vehicle gives it up, and how soon it re-requests an item (default: the autopilot
    model's, PX4 5 s / 0.25 s, ArduPilot 8 s / 1 s; tests shorten them).

    The vehicle flies within the navigation limits of the autopilot it imitates
    (:func:`pso_mission.mavlink.flighttime.autopilot_defaults`, or ``limits``): climb and descent
    speeds, acceleration, jerk while speeding up, braking, slowing at waypoints to turn
    within the acceptance radius. A field left None takes the autopilot's value;
    ``accel_m_s2 = jerk_m_s3 = inf`` gives the old instantaneous speed changes.
    """

    connect_url: str = DEFAULT_SIM_URL
    home: GeoPoint = DEFAULT_HOME
    autopilot: Autopilot = Autopilot.PX4
    speedup: float = 1.0
    cruise_speed_m_s: float = 5.0
    climb_speed_m_s: float | None = None
    descent_speed_m_s: float | None = None
    takeoff_alt_m: float = 2.5
    acceptance_radius_m: float | None = None
    accel_m_s2: float | None = None
    jerk_m_s3: float | None = None
    limits: FlightLimits | None = None
    step_hz: float = 25.0
    position_hz: float = 10.0
    system_id: int = 1
    reject_seq: int | None = None
    battery_capacity_s: float = 1800.0
    message_timeout_s: float | None = None
    mission_timeout_s: float | None = None
    mission_retry_s: float | None = None
    #: Extra heartbeats per wall second on top of MAVSDK's own 1 Hz (0: none). Mode
    #: changes reach the ground station with the heartbeat: tests of a sped-up vehicle
    #: use a few per second so that a command is confirmed in a fraction of a second.
    heartbeat_hz: float = 0.0
    #: Vehicle seconds after start before the vehicle has a GPS fix, a position and a home
    #: (0: from the start). ArduCopter SITL reports NO_GPS and no home for its first seconds.
    fix_after_s: float = 0.0
    #: Vehicle seconds the vehicle refuses to arm after the first arm request (its pre-arm
    #: checks still running, "PreArm: ..." as ArduCopter says): its arming runs that late (0: none).
    arm_delay_s: float = 0.0
    #: The ground under the vehicle (a :class:`pso_mission.model.terrain.Dem`; ``sim
    #: --terrain FILE``): frame-10 items are flown above it. None: no terrain data.
    terrain: Any = None

    def flight_limits(self) -> FlightLimits:
        """The navigation limits the simulated vehicle flies with (see the class docstring).

        The overrides are written into the autopilot's own parameters (which the vehicle
        serves over MAVLink), so that a ground station reading them predicts this vehicle.
        """
        base = self.limits or autopilot_defaults(self.autopilot)
        params = dict(base.params)
        if self.limits is None and self.autopilot is not Autopilot.ARDUPILOT:
            # a point mass on its setpoints: no airframe drag for PX4's cascade to fight (flighttime.Tracking)
            params["EKF2_MCOEF"] = 0.0
        ardupilot = self.autopilot is Autopilot.ARDUPILOT
        names = _ARDUPILOT_NAMES if ardupilot else _PX4_NAMES
        scale = 100.0 if ardupilot else 1.0  # ArduPilot stores centimetres
        infinite: dict[str, float] = {}
        for field_name, value in (
            ("climb", self.climb_speed_m_s), ("descent", self.descent_speed_m_s),
            ("radius", self.acceptance_radius_m), ("accel", self.accel_m_s2), ("jerk", self.jerk_m_s3),
        ):
            if value is None:
                continue
            if math.isinf(value):
                infinite[field_name] = value
                continue
            for name in names[field_name]:
                params[name] = value * (1.0 if name in _UNSCALED else scale)
        limits = limits_from_params(self.autopilot, params, source="simulated vehicle")
        if "accel" in infinite:
            a = math.inf
            limits = replace(limits, accel_m_s2=a, accel_up_m_s2=a, accel_down_m_s2=a, takeoff_accel_m_s2=a,
                             corner_accel_m_s2=a, takeoff_speed_m_s=limits.climb_speed_m_s)
        if "jerk" in infinite:
            limits = replace(limits, jerk_m_s3=math.inf, vertical_jerk_m_s3=math.inf)
        return limits


_ARDUPILOT_NAMES = {
    "climb": ("WPNAV_SPEED_UP",), "descent": ("WPNAV_SPEED_DN",), "radius": ("WPNAV_RADIUS",),
    "accel": ("WPNAV_ACCEL", "WPNAV_ACCEL_Z"), "jerk": ("WPNAV_JERK", "PSC_JERK_Z"),
}
_PX4_NAMES = {
    "climb": ("MPC_Z_V_AUTO_UP",), "descent": ("MPC_Z_V_AUTO_DN",), "radius": ("NAV_ACC_RAD",),
    "accel": ("MPC_ACC_HOR", "MPC_ACC_UP_MAX", "MPC_ACC_DOWN_MAX"), "jerk": ("MPC_JERK_AUTO",),
}
_UNSCALED = {"WPNAV_JERK", "PSC_JERK_Z"}
