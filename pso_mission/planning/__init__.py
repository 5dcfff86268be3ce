"""Planning: the plan contract and the stages around the planners (scenario -> problem ->
plan -> trajectory), the pipeline that runs them in order, the report and sweeps.

- :mod:`.contract`: The plan contract: what a plan is, as one typed, versioned,
  serialisable value.
- :mod:`.scenario`: Scenario files: everything one planning problem needs, as JSON.
- :mod:`.pipeline`: The whole pipeline as one function: problem -> plan -> trajectory ->
  mission items -> files.
- :mod:`.trajectory`: From a planned polyline to the path a mission flies: spline,
  waypoints, altitude ramp.
- :mod:`.report`: The plan report: the plan contract and the figures a planning run
  ended with.
- :mod:`.sweep`: Sweeps: plan for a grid of user locations with several planners (the
  paper's Figs 7–8).
"""
