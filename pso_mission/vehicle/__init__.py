"""The ground side of the vehicle link, one job per module.

- :mod:`.items`: a mission adapted to one autopilot's item list (and its fence).
- :func:`compare_items` (from :mod:`pso_mission.mavlink.autopilot`, the one model of each autopilot): the read-back comparison.
- :mod:`.convert`: our items to and from MAVSDK's ``mission_raw`` items.
- :mod:`.mavsdk_setup`: process-wide MAVSDK settings (message timeout, console log).
- :mod:`.link`: the async link (connect, upload and verify, arm, start, telemetry).
- :mod:`.flight`: the flight supervisor (:func:`fly`).
- :mod:`.blocking`: blocking one-shot wrappers (:func:`upload_mission`, :func:`read_home`, :func:`read_vehicle_home`).
- :mod:`.flightlog`: Flight log and summary: the link quality the user saw along the
  flown track.
- :mod:`.connection`: Connection strings as people type them, mapped to the one MAVSDK
  URL that means it.
- :mod:`.clearance_watch`: The live clearance watch: how far each flown position keeps
  from the obstacles.
- :mod:`.service`: The measured service: the share of the hold at the serving point
  during which the requirement held.
"""

from .blocking import VehicleHome, read_home, read_vehicle_home, upload_mission
from .flight import FlightOutcome, distance_to_go_m, fly
from .items import adapt_items, fence_items, serving_index
from .link import DEFAULT_CONNECT_URL, LinkOptions, TelemetrySample, UploadReport, VehicleLink
from .mavsdk_setup import quiet_mavsdk, set_message_timeout
from pso_mission.mavlink.autopilot import compare_items

__all__ = [
    "DEFAULT_CONNECT_URL",
    "LinkOptions",
    "UploadReport",
    "TelemetrySample",
    "VehicleLink",
    "adapt_items",
    "fence_items",
    "compare_items",
    "serving_index",
    "FlightOutcome",
    "fly",
    "distance_to_go_m",
    "quiet_mavsdk",
    "set_message_timeout",
    "upload_mission",
    "read_home",
    "read_vehicle_home",
    "VehicleHome",
]
