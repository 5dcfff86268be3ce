"""pso-mission: plan a UAV path that serves a ground user's downlink, write it as a
MAVLink mission, and fly it.

Layout along the data flow (each subpackage's docstring gives every module's job):

- ``model/``: the frame, obstacles, link and serving region a plan is made in and judged
  by (``geodesy``, ``world``, ``spatial``, ``citygen``, ``channel``, ``endpoint``,
  ``energy``, ``geojson``, ``terrain``).
- ``planners/``: the path planners, one entry point ``planners.plan(problem, planner,
  rng=...)``.
- ``planning/``: the plan contract and the stages around the planners (``contract``,
  ``scenario``, ``pipeline``, ``trajectory``, ``report``, ``sweep``).
- ``mavlink/``: the plan as a MAVLink mission and the autopilots that store and fly it
  (``mission``, ``missionbuild``, ``files``, ``autopilot``, ``flighttime``).
- ``vehicle/``: the ground side of the vehicle link (upload, verify, fly, ``flightlog``,
  ``connection``, ``clearance_watch``, ``service``); ``sim/``: the built-in simulated
  vehicle.
- ``multi/``: several users and UAVs; ``cli/``: the only code that prints and exits;
  ``scenarios/``: the built-in scenarios (package data).
- top level: ``plot`` (figures), ``errors`` (the one exception hierarchy), ``atomic``
  (atomic writes), ``jsonfile`` (JSON files read with one-line errors), ``progress`` (a
  progress bar).
"""

__version__ = "0.1.0"
