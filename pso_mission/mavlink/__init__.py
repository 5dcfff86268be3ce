"""The plan as a MAVLink mission: items as named enums, the builder, the mission files,
the model of each autopilot's mission storage and of how long it takes to fly.

- :mod:`.mission`: MAVLink mission items: the one place raw MAVLink numbers appear, as
  named enums.
- :mod:`.missionbuild`: Trajectory -> :class:`~pso_mission.mavlink.mission.Mission`: the
  MAVLink items and the fence.
- :mod:`.files`: Mission files: QGroundControl ``.plan`` and Mission Planner
  ``.waypoints``.
- :mod:`.autopilot`: One model of each autopilot's mission storage: what it accepts,
  keeps, and echoes back.
- :mod:`.flighttime`: How long a multicopter really takes to fly a path, per autopilot
  (issue #17).
"""
