"""The built-in simulated multicopter, one job per module.

- :mod:`.config`: what a simulated vehicle is configured with (:class:`SimConfig`).
- :mod:`.udp`: the loopback UDP socket to the ground station.
- :mod:`.rewrite`: MAVLink rewriting, so MAVSDK's server plugins look like PX4 or ArduPilot.
- :mod:`.modes`: flight modes as each autopilot numbers them.
- :mod:`.commands`: the answers to takeoff, mode, mission start, land and RTL commands.
- :mod:`.physics`: the state and kinematics.
- :mod:`.telemetry`: position, home, landed state and battery reports.
- :mod:`.simulator`: :class:`SimVehicle`, which wires them to MAVSDK, and :func:`run_sim`.
"""

from .config import DEFAULT_HOME, DEFAULT_SIM_URL, SimConfig
from .simulator import SimVehicle, run_sim
from .udp import parse_udp_url

__all__ = [
    "SimConfig",
    "SimVehicle",
    "DEFAULT_SIM_URL",
    "DEFAULT_HOME",
    "parse_udp_url",
    "run_sim",
]
