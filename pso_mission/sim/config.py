"""How the simulated vehicle is configured: addresses, home, autopilot conventions, speeds."""

from __future__ import annotations

from dataclasses import dataclass

from pso_mission.mission import Autopilot, GeoPoint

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
    """

    connect_url: str = DEFAULT_SIM_URL
    home: GeoPoint = DEFAULT_HOME
    autopilot: Autopilot = Autopilot.PX4
    speedup: float = 1.0
    cruise_speed_m_s: float = 5.0
    climb_speed_m_s: float = 3.0
    descent_speed_m_s: float = 1.5
    takeoff_alt_m: float = 2.5
    acceptance_radius_m: float = 1.0
    step_hz: float = 25.0
    position_hz: float = 10.0
    system_id: int = 1
    reject_seq: int | None = None
    battery_capacity_s: float = 1800.0
    message_timeout_s: float | None = None
    mission_timeout_s: float | None = None
    mission_retry_s: float | None = None

