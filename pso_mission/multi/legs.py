"""Collision-free legs between two given points, with the existing planners.

A leg from ``a`` to ``b`` is the straight segment when that is clear of the obstacles
(with the clearance), inside the area and within the climb limit: then it is the
shortest. Otherwise a planner plans it: the target becomes a tiny serving region (a
disc of ``tolerance_m`` around ``b``, made by a P_LoS requirement for a user 1 m below
``b``), the planner's path is checked as always, and the leg ends with the short level
step onto ``b`` itself when that step is clear.
"""

from __future__ import annotations

import math

import numpy as np

from ..model import channel as ch
from ..model.endpoint import Requirement
from ..model.energy import EnergyParams
from ..errors import InfeasibleError
from ..planners import PlanProblem, plan
from ..model.world import World

__all__ = ["straight_leg_ok", "plan_leg", "LEG_PLANNER"]

#: The planner used for legs that the straight segment cannot fly.
LEG_PLANNER = "swarm"
_TARGET_DEPTH_M = 1.0


def straight_leg_ok(world: World, a: np.ndarray, b: np.ndarray, climb_limit_deg: float) -> bool:
    """Whether the segment a -> b (3,) is clear, inside the area and within the climb limit."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if world.segments_blocked(a[None], b[None])[0] or not np.all(world.points_in_area(np.vstack([a, b]))):
        return False
    if climb_limit_deg >= 90:
        return True
    horizontal = math.hypot(*(b[:2] - a[:2]))
    return abs(b[2] - a[2]) <= horizontal * math.tan(math.radians(climb_limit_deg)) + 1e-6


def _target_requirement(channel: ch.ChannelParams, tolerance_m: float) -> Requirement:
    """The P_LoS that makes the serving disc of a user 1 m below the target ``tolerance_m`` wide."""
    theta_deg = math.degrees(math.atan2(_TARGET_DEPTH_M, tolerance_m))
    value = channel.b1 * max(theta_deg - channel.zeta_deg, 1e-6) ** channel.b2
    return Requirement("min_plos", min(value, 1.0))


def plan_leg(
    world: World,
    a_enu: np.ndarray,
    b_enu: np.ndarray,
    *,
    channel: ch.ChannelParams,
    energy: EnergyParams,
    speed_m_s: float,
    climb_limit_deg: float,
    rng: np.random.Generator,
    tolerance_m: float = 0.5,
    planner: str = LEG_PLANNER,
    time_limit_s: float | None = None,
) -> np.ndarray:
    """A clear polyline ``(k, 3)`` from ``a_enu`` to ``b_enu`` (both (3,)), straight when possible."""
    a, b = np.asarray(a_enu, dtype=float), np.asarray(b_enu, dtype=float)
    if np.linalg.norm(b - a) < 1e-9:
        return np.vstack([a, b])
    if straight_leg_ok(world, a, b, climb_limit_deg):
        return np.vstack([a, b])
    problem = PlanProblem(
        world=world,
        start_enu=tuple(float(v) for v in a),
        user_enu=(float(b[0]), float(b[1]), float(b[2] - _TARGET_DEPTH_M)),
        channel=channel,
        requirement=_target_requirement(channel, tolerance_m),
        altitude_m=float(b[2]),
        energy=energy,
        speed_m_s=speed_m_s,
        climb_limit_deg=climb_limit_deg,
        time_limit_s=time_limit_s,
    )
    try:
        result = plan(problem, planner, rng=rng)
    except InfeasibleError as exc:
        raise InfeasibleError(
            f"no safe leg from ({a[0]:.0f}, {a[1]:.0f}, {a[2]:.0f}) to ({b[0]:.0f}, {b[1]:.0f}, {b[2]:.0f}) m: {exc}"
        ) from exc
    path = np.asarray(result.path_enu, dtype=float)
    if np.linalg.norm(path[-1] - b) > 1e-9:
        if straight_leg_ok(world, path[-1], b, climb_limit_deg):
            path = np.vstack([path, b])
        else:  # pragma: no cover - the last half metre is blocked: end where the planner ended
            raise InfeasibleError(f"the last {np.linalg.norm(path[-1] - b):.2f} m onto the serving point are blocked")
    return path
