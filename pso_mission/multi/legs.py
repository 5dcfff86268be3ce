"""Collision-free legs between two given points, with the existing planners.

A leg from ``a`` to ``b`` is the straight segment when that is clear of the obstacles
(with the clearance), inside the area and within the climb limit: then it is the
shortest. Otherwise a planner plans it, first with ``room_m`` more horizontal clearance
(the room the smoothing of :func:`~pso_mission.planning.trajectory.smooth_leg` and the
autopilot's corner cuts need: a planner's path hugs the clearance, so any smoothing of
it cuts in), then, when that fails (a narrow passage), with the clearance itself. The target becomes a tiny serving region (a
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
from ..errors import InfeasibleError, InputError
from ..planners import PlanProblem, plan
from ..model.world import Clearance, World

__all__ = ["straight_leg_ok", "plan_leg", "give_room", "LEG_PLANNER"]

#: The planner used for legs that the straight segment cannot fly.
LEG_PLANNER = "swarm"
_TARGET_DEPTH_M = 1.0


def straight_leg_ok(world: World, a: np.ndarray, b: np.ndarray, climb_limit_deg: float) -> bool:
    """Whether the segment a -> b (3,) is clear, inside the area and within the climb limit."""
    return bool(segments_ok(world, np.vstack([np.asarray(a, dtype=float), np.asarray(b, dtype=float)]),
                            climb_limit_deg)[0])


def segments_ok(world: World, path_enu: np.ndarray, climb_limit_deg: float) -> np.ndarray:
    """Whether each segment of ``path_enu`` (k, 3) is clear, inside the area and within the
    climb limit: (k - 1,) bool."""
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    ok = ~world.segments_blocked(path[:-1], path[1:])
    inside = world.points_in_area(path)
    ok &= inside[:-1] & inside[1:]
    if climb_limit_deg < 90:
        seg = np.diff(path, axis=0)
        ok &= np.abs(seg[:, 2]) <= np.hypot(seg[:, 0], seg[:, 1]) * math.tan(math.radians(climb_limit_deg)) + 1e-6
    return ok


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
    room_m: float = 0.0,
) -> np.ndarray:
    """A clear polyline ``(k, 3)`` from ``a_enu`` to ``b_enu`` (both (3,)), straight when possible;
    a planned one kept ``room_m`` further from the obstacles where the city leaves that room."""
    a, b = np.asarray(a_enu, dtype=float), np.asarray(b_enu, dtype=float)
    if np.linalg.norm(b - a) < 1e-9:
        return np.vstack([a, b])
    if straight_leg_ok(world, a, b, climb_limit_deg):
        return np.vstack([a, b])
    common = dict(channel=channel, energy=energy, speed_m_s=speed_m_s, climb_limit_deg=climb_limit_deg,
                  tolerance_m=tolerance_m, planner=planner, time_limit_s=time_limit_s)
    if room_m > 0:
        roomy = world.with_clearance(Clearance(world.clearance.horizontal_m + room_m, world.clearance.vertical_m))
        if np.any(roomy.points_blocked(np.vstack([a, b]))):  # an end within that room: make room round the corners
            return give_room(world, _planned_leg(world, a, b, rng=rng, **common), room_m, climb_limit_deg)
        try:
            path = _planned_leg(roomy, a, b, rng=rng, **common)
        except (InfeasibleError, InputError):
            path = None  # no such room (or an end within it): the clearance itself
        if path is not None and not world.path_blocked(path) and np.all(world.points_in_area(path)):
            return path
        return give_room(world, _planned_leg(world, a, b, rng=rng, **common), room_m, climb_limit_deg)
    return _planned_leg(world, a, b, rng=rng, **common)


def give_room(world: World, path_enu: np.ndarray, room_m: float, climb_limit_deg: float = 90.0) -> np.ndarray:
    """``path_enu`` (k, 3) with its corners moved up to ``room_m`` outwards, (k, 3).

    A planner's path round an obstacle turns on the clearance's edge, the obstacle on the
    inside of each turn; smoothing and the autopilot's corner cut both move inwards. Every
    interior point moves horizontally along the outer bisector of its turn in the given
    path by ``room_m``; where a leg is then blocked, out of the area or steeper than the
    climb limit, its ends move half as far (three times, then not at all). The ends of the
    path do not move; altitudes do not change.
    """
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    k = len(path)
    if k < 3 or room_m <= 0:
        return path.copy()
    d_in = path[1:-1, :2] - path[:-2, :2]
    d_out = path[2:, :2] - path[1:-1, :2]
    n_in = np.hypot(*d_in.T)[:, None]
    n_out = np.hypot(*d_out.T)[:, None]
    inward = d_out / np.maximum(n_out, 1e-12) - d_in / np.maximum(n_in, 1e-12)
    size = np.hypot(*inward.T)[:, None]
    outward = np.zeros((k, 2))
    turning = (size[:, 0] > 1e-6) & (n_in[:, 0] > 1e-9) & (n_out[:, 0] > 1e-9)
    outward[1:-1][turning] = -(inward[turning] / size[turning])
    step = np.where(np.hypot(*outward.T) > 0, room_m, 0.0)
    for attempt in range(5):
        moved = path.copy()
        moved[:, :2] += outward * step[:, None]
        bad = ~segments_ok(world, moved, climb_limit_deg)
        if not np.any(bad):
            return moved
        ends = np.zeros(k, dtype=bool)
        ends[:-1] |= bad
        ends[1:] |= bad
        step[ends] = 0.0 if attempt >= 3 else step[ends] / 2
    return path.copy()


def _planned_leg(world: World, a: np.ndarray, b: np.ndarray, *, channel, energy, speed_m_s, climb_limit_deg, rng,
                 tolerance_m, planner, time_limit_s) -> np.ndarray:
    """The planner's leg a -> b (3,) in ``world``, ending exactly on ``b``: (k, 3)."""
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
