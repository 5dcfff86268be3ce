"""Planning: the plan contract and what it is built from and into, below the planners
(the planners take its problem and return its result; ``pipeline`` runs the stages).

- :mod:`.contract`: The plan contract: what a plan is, as one typed, versioned,
  serialisable value.
- :mod:`.scenario`: Scenario files: everything one planning problem needs, as JSON.
- :mod:`.trajectory`: From a planned polyline to the path a mission flies: spline,
  waypoints, altitude ramp.
"""
