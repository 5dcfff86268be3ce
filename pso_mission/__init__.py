"""pso-mission: plan a UAV path that serves a ground user's downlink, write it as a
MAVLink mission, and fly it.

Data flow, one module per concept: ``world`` (obstacles) -> ``channel`` (link model)
-> ``endpoint`` (serving region) -> ``planners`` -> ``trajectory`` -> ``mission``
-> files / vehicle.
"""

__version__ = "0.1.0"
