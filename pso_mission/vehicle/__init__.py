"""The ground side of the vehicle link, one job per module.

- :mod:`.items`: a mission adapted to one autopilot's item list (and its fence).
- :func:`compare_items` (from :mod:`pso_mission.autopilot`, the one model of each autopilot): the read-back comparison.
- :mod:`.convert`: our items to and from MAVSDK's ``mission_raw`` items.
- :mod:`.mavsdk_setup`: process-wide MAVSDK settings (message timeout, console log).
- :mod:`.link`: the async link (connect, upload and verify, arm, start, telemetry).
- :mod:`.flight`: the flight supervisor (:func:`fly`).
- :mod:`.blocking`: blocking one-shot wrappers (:func:`upload_mission`, :func:`read_home`).
"""

from .blocking import read_home, upload_mission
from .flight import FlightOutcome, distance_to_go_m, fly
from .items import adapt_items, fence_items, serving_index
from .link import DEFAULT_CONNECT_URL, LinkOptions, TelemetrySample, UploadReport, VehicleLink
from .mavsdk_setup import quiet_mavsdk, set_message_timeout
from pso_mission.autopilot import compare_items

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
]
