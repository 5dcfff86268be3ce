"""The planning problem, the result type every planner returns, and the path check.

Planners import this module; the registry and :func:`pso_mission.planners.plan` live
in the package (``planners/__init__.py``), which imports the planners: one direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .. import channel as ch
from ..endpoint import Requirement, ServingRegion
from ..energy import EnergyParams, PathMetrics, path_metrics
from ..errors import InfeasibleError, InputError
from ..world import Clearance, World

__all__ = ["PlanProblem", "PlanResult", "check_path", "problem_from_scenario", "merge_options"]


@dataclass(frozen=True)
class PlanProblem:
    """What to plan: from ``start_enu`` into the serving region of ``user_enu``.

    ``altitude_m`` is the serving altitude (B is this high above the user);
    ``altitude_limits_m`` bounds the endpoint altitude (None: exactly ``altitude_m``).
    ``climb_limit_deg`` bounds every segment's climb or descent angle.
    ``serving_margin_m``: the endpoint lies at least this far inside the serving
    region, so that holding within that distance of it still meets the requirement.
    """

    world: World
    start_enu: tuple[float, float, float]
    user_enu: tuple[float, float, float]
    channel: ch.ChannelParams
    requirement: Requirement
    altitude_m: float
    altitude_limits_m: tuple[float, float] | None = None
    energy: EnergyParams = EnergyParams()
    speed_m_s: float = 10.0
    climb_limit_deg: float = 90.0
    time_limit_s: float | None = None
    serving_margin_m: float = 0.0

    @property
    def region(self) -> ServingRegion:
        return ServingRegion(self.user_enu, self.channel, self.requirement, self.altitude_m, self.serving_margin_m)

    @property
    def start(self) -> np.ndarray:
        return np.asarray(self.start_enu, dtype=float)

    @property
    def user(self) -> np.ndarray:
        return np.asarray(self.user_enu, dtype=float)

    @property
    def altitude_range_m(self) -> tuple[float, float]:
        return self.altitude_limits_m or (self.altitude_m, self.altitude_m)

    def validate(self) -> None:
        """Raise a clear error for problems no planner can solve."""
        start = self.start
        if self.world.points_blocked(start)[0]:
            raise InputError("the start point is inside an obstacle (with clearance): move it or lower the clearance")
        if not self.world.points_in_area(start)[0]:
            raise InputError("the start point lies outside the planning area")
        # The clearance is the UAV's margin: a user on the pavement beside a wall is fine.
        user_hits = self.world.with_clearance(Clearance()).blocking_obstacles(self.user)
        if user_hits:
            raise InputError(
                f"the user position is inside obstacle {user_hits[0]}: move the user outside its footprint"
            )
        low, high = self.altitude_range_m
        if not low <= high:
            raise InputError(f"altitude limits {low:g}..{high:g} m are reversed: give LOW,HIGH")
        if low <= self.user[2]:
            raise InputError(f"the serving altitude {low:g} m must be above the user's ({self.user[2]:g} m)")
        altitudes = np.linspace(low, high, 5)
        radii = np.array([self.region.radius_at(z) for z in altitudes])
        if np.all(radii < 0):
            raise InfeasibleError(
                f"no point at {low:g}-{high:g} m meets {self.requirement.describe()}: "
                "raise the altitude or relax the requirement"
            )
        if not np.any(self._free_region_samples(altitudes[radii >= 0], radii[radii >= 0])):
            raise InfeasibleError(
                f"every point that meets {self.requirement.describe()} lies inside an obstacle or outside "
                "the planning area: raise the altitude, relax the requirement or lower the clearance"
            )

    def _free_region_samples(self, altitudes_m: np.ndarray, radii_m: np.ndarray, n: int = 4096) -> np.ndarray:
        """Whether sample points of the serving discs are free and in the area, ``(len * n,)``."""
        golden = np.pi * (3.0 - np.sqrt(5.0))  # deterministic sunflower pattern, no RNG needed
        k = np.arange(n)
        rho = np.sqrt((k + 0.5) / n)
        phi = k * golden
        points = []
        for z, r in zip(altitudes_m, radii_m):
            xy = self.user[:2] + r * np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])
            points.append(np.column_stack([xy, np.full(n, z)]))
        pts = np.concatenate(points)
        return ~self.world.points_blocked(pts) & self.world.points_in_area(pts)


@dataclass(frozen=True)
class PlanResult:
    """What a planner returns (cf. scipy's OptimizeResult).

    path_enu: (k, 3) polyline from the start to the endpoint, metres.
    """

    path_enu: np.ndarray
    planner: str
    success: bool
    message: str
    nit: int = 0
    nfev: int = 0
    seed: int | None = None
    planning_time_s: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def endpoint_enu(self) -> np.ndarray:
        return self.path_enu[-1]

    def metrics(self, problem: PlanProblem) -> PathMetrics:
        return path_metrics(self.path_enu, problem.energy, problem.speed_m_s)


def merge_options(planner: str, options: Mapping[str, Any], defaults: Mapping[str, Any]) -> dict[str, Any]:
    """``defaults`` updated by ``options``; an unknown option name is an InputError listing the valid ones."""
    unknown = set(options) - set(defaults)
    if unknown:
        raise InputError(f"unknown {planner}-planner option(s) {sorted(unknown)}: valid are {sorted(defaults)}")
    return {**defaults, **options}


def check_path(problem: PlanProblem, path_enu: np.ndarray) -> None:
    """Refuse a path that collides, leaves the area, or climbs too steeply."""
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(path)):
        raise InfeasibleError("the planner returned a path with non-finite coordinates")
    if problem.world.path_blocked(path):
        hits = problem.world.blocking_obstacles(path)
        raise InfeasibleError(f"the planned path runs into obstacle(s) {hits}: no safe path was found")
    if not np.all(problem.world.points_in_area(path)):
        raise InfeasibleError("the planned path leaves the planning area")
    if problem.climb_limit_deg < 90 and len(path) > 1:
        seg = np.diff(path, axis=0)
        horizontal = np.hypot(seg[:, 0], seg[:, 1])
        limit = math.tan(math.radians(problem.climb_limit_deg))
        if np.any(np.abs(seg[:, 2]) > horizontal * limit + 1e-6):
            raise InfeasibleError(f"the planned path climbs steeper than {problem.climb_limit_deg:g} degrees")


def problem_from_scenario(scenario, **overrides: Any) -> PlanProblem:
    """The PlanProblem a Scenario describes, with optional field overrides."""
    fields = dict(
        world=scenario.world,
        start_enu=tuple(scenario.start_enu),
        user_enu=tuple(scenario.user_enu),
        channel=scenario.channel,
        requirement=scenario.requirement,
        altitude_m=scenario.altitude_m,
        altitude_limits_m=scenario.altitude_limits_m,
        energy=scenario.energy,
        speed_m_s=scenario.speed_m_s,
        climb_limit_deg=scenario.climb_limit_deg,
        serving_margin_m=scenario.serving_margin_m,
    )
    fields.update(overrides)
    return PlanProblem(**fields)
