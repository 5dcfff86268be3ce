"""pso-mission: plan a UAV path that serves a ground user's downlink, write it as a
MAVLink mission, and fly it.

Layout along the data flow; each group imports only the groups above it in this list
(``tests/test_layers.py``; each subpackage's docstring gives every module's job):

- top level, the foundation: ``errors`` (the one exception hierarchy), ``atomic``
  (atomic writes), ``jsonfile`` (JSON files read with one-line errors), ``progress`` (a
  progress bar).
- ``model/``: the frame (``geodesy.GeoPoint``), obstacles, link and serving region a
  plan is made in and judged by (``geodesy``, ``world``, ``spatial``, ``citygen``,
  ``channel``, ``endpoint``, ``energy``, ``geojson``, ``terrain``).
- ``planning/``: the plan contract (``contract``), scenario files (``scenario``), the
  flown path (``trajectory``); ``scenarios/``: the built-in scenarios (package data).
- ``mavlink/``: the plan as a MAVLink mission and the autopilots that store and fly it
  (``mission``, ``missionbuild``, ``files``, ``autopilot``, ``flighttime``).
- ``planners/``: the path planners, one entry point ``planners.plan(problem, planner,
  rng=...)``.
- top level: ``pipeline`` (the stages in order, ``plan_mission``), ``report`` (the plan
  report), ``sweep`` (plans over a grid of users); ``vehicle/``: the ground side of the
  vehicle link (upload, verify, fly, ``flightlog``, ``connection``, ``clearance_watch``,
  ``service``).
- ``sim/``: the built-in simulated vehicle; ``multi/``: several users and UAVs.
- top level: ``plot`` (figures); ``cli/``: the only code that prints and exits.
"""

__version__ = "0.1.0"
