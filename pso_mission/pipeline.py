"""The whole pipeline as one function: problem -> plan -> trajectory -> mission items -> files.

>>> from pso_mission.pipeline import plan_mission          # doctest: +SKIP
>>> outcome = plan_mission(problem, seed=0, mission=MissionOptions(autopilot="px4"),
...                        mission_path="serve.plan", report_path="serve.json")  # doctest: +SKIP

Each stage hands the next one typed values of the plan contract
(:mod:`pso_mission.planning.contract`): the :class:`~pso_mission.planning.contract.PlanProblem`, the
planner's :class:`~pso_mission.planning.contract.PlanResult`, the
:class:`~pso_mission.planning.trajectory.Trajectory`; together a
:class:`~pso_mission.planning.contract.Plan`, embedded unchanged in the mission's metadata
and the report. Errors are the package's (:mod:`pso_mission.errors`) and name the
fields of these values, never a command-line flag.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .atomic import check_writable
from .planning.carry import carried_plan
from .planning.contract import Plan, PlanProblem
from .errors import InputError
from .mavlink.files import write_mission
from .mavlink.flighttime import FlightLimits
from .mavlink.mission import Mission
from .mavlink.missionbuild import MissionOptions, build_mission, mission_metadata
from .planners import plan
from .report import Report, build_report, write_report
from .model.terrain import Dem, terrain_grid
from .planning.trajectory import TrajectoryOptions, build_trajectory
from .model.world import Prism, World

__all__ = ["PlannedMission", "plan_mission", "problem_over_terrain", "terrain_area_m"]


def terrain_area_m(problem: PlanProblem) -> tuple[tuple[float, float], tuple[float, float]]:
    """The planning area over a DEM: home and the user(s) plus a margin, within the problem's own area.

    The margin is half the farthest user's distance, at least 150 m: room to go round a hill, and a
    DEM that must cover it (the obstacle area of ``plan`` reaches 1 km around).
    """
    start = problem.start[:2]
    users = np.array([u.position_enu[:2] for u in problem.users] or [problem.user[:2]], dtype=float)
    margin = max(150.0, 0.5 * float(np.max(np.hypot(*(users - start).T))))
    lo = np.minimum(start, users.min(axis=0)) - margin
    hi = np.maximum(start, users.max(axis=0)) + margin
    if problem.world.area_m is not None:
        (x0, x1), (y0, y1) = problem.world.area_m
        lo, hi = np.maximum(lo, [x0, y0]), np.minimum(hi, [x1, y1])
    return ((float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])))


def problem_over_terrain(problem: PlanProblem, dem: Dem, *, cell_m: float | None = None) -> PlanProblem:
    """``problem`` posed on flat ground at the origin, put on the DEM's ground (docs/model.md §6a).

    In: ``origin`` = home (its altitude is replaced by the DEM's ground there), the start
    ``start_enu[2]`` above home's ground, the user on the ground (``user_enu[2]`` = 0),
    ``altitude_m`` above the user, obstacle heights above their ground. Out: the user on
    its own ground, the serving altitude above it (several ``users``: each on its own
    ground, the serving altitude and its limits above the highest user's ground), each obstacle standing on the highest
    ground under its footprint (``base_m``), and the terrain grid in the world (the
    floor at the lowest altitude a planner flies). Raises InputError when the DEM does
    not cover the area, has no data there, or the start's take-off is within the
    clearance of the terrain.
    """
    if problem.origin is None:
        raise InputError("origin is missing: terrain needs the geodetic position of home", field="origin")
    area = terrain_area_m(problem)
    home_ground = float(dem.ground_amsl_m(np.zeros((1, 2)), problem.origin, "home")[0])
    origin = replace(problem.origin, alt_m=home_ground)
    user_ground = float(dem.ground_amsl_m(problem.user[None, :2], origin, "the user")[0]) - home_ground
    user = (problem.user_enu[0], problem.user_enu[1], problem.user_enu[2] + user_ground)
    lift = user_ground
    users = problem.users
    if users:
        # Several users, each on its own ground; one serving altitude for all of them:
        # ``altitude_m`` above the highest user's ground.
        grounds = dem.ground_amsl_m(np.array([u.position_enu[:2] for u in users]), origin, "a user") - home_ground
        users = tuple(replace(u, position_enu=(u.position_enu[0], u.position_enu[1], u.position_enu[2] + float(g)))
                      for u, g in zip(users, grounds))
        user, lift = users[0].position_enu, float(np.max(grounds))
    altitude_m = problem.altitude_m + lift
    limits = None if problem.altitude_limits_m is None else tuple(v + lift for v in problem.altitude_limits_m)
    low = (limits or (altitude_m, altitude_m))[0]
    floor = min(problem.start_enu[2], low)
    grid = terrain_grid(dem, origin, area, cell_m=cell_m, floor_m=floor, takeoff_xy_m=tuple(problem.start_enu[:2]))
    obstacles = _on_ground(problem.world, grid)
    world = World(obstacles, problem.world.clearance, area, grid)
    return replace(problem, world=world, user_enu=user, altitude_m=altitude_m, altitude_limits_m=limits, origin=origin,
                   users=users)


def _on_ground(world: World, grid) -> tuple:
    """Each obstacle with ``base_m`` = the highest ground of the cells its footprint touches."""
    if not world.obstacles:
        return ()
    bounds = world.with_clearance(type(world.clearance)()).bounds_xy
    nx, ny = grid.top_m.shape
    x0, y0 = grid.corner_m
    i0 = np.clip(np.floor((bounds[:, 0] - x0) / grid.cell_m).astype(int), 0, nx - 1)
    i1 = np.clip(np.floor((bounds[:, 2] - x0) / grid.cell_m).astype(int), 0, nx - 1)
    j0 = np.clip(np.floor((bounds[:, 1] - y0) / grid.cell_m).astype(int), 0, ny - 1)
    j1 = np.clip(np.floor((bounds[:, 3] - y0) / grid.cell_m).astype(int), 0, ny - 1)
    top = grid.top_m
    out = []
    for obstacle, a, b, c, d in zip(world.obstacles, i0, i1, j0, j1):
        base = float(top[a : b + 1, c : d + 1].max())
        if isinstance(obstacle, Prism):  # its footprint was checked when it was made
            out.append(Prism.prechecked(obstacle.vertices_m, obstacle.height_m, obstacle.name, base))
        else:
            out.append(replace(obstacle, base_m=base))
    return tuple(out)


@dataclass(frozen=True)
class PlannedMission:
    """What :func:`plan_mission` made: the plan, its mission (None without one) and the report."""

    plan: Plan
    mission: Mission | None
    report: Report


def plan_mission(
    problem: PlanProblem,
    *,
    planner: str | None = None,
    seed: int = 0,
    planner_options: Mapping[str, Any] | None = None,
    mission: MissionOptions | None = None,
    trajectory: TrajectoryOptions | None = None,
    name: str | None = None,
    mission_path: str | Path | None = None,
    report_path: str | Path | None = None,
    flight_limits: FlightLimits | None = None,
    obstacle_source: tuple[str, str | None] = ("", None),
) -> PlannedMission:
    """Plan ``problem`` and, with ``mission`` options, build the trajectory and the mission.

    planner: a registered planner's name (None: the planners' default); ``seed``
      reproduces the plan exactly.
    mission: how to turn the trajectory into items; ``trajectory``: how to smooth the
      planner's path into it (its climb limit is the problem's). With ``mission_path``
      and no ``mission``, the items follow ``MissionOptions()`` defaults.
    name: the scenario's name, recorded in the report.
    mission_path, report_path: where to write the mission (``.plan`` or ``.waypoints``)
      and the report JSON; both are checked before planning and written atomically.
    flight_limits: the connected vehicle's navigation limits (``plan --connect``): the
      report predicts its flight with them (issue #17).
    obstacle_source: (file name, SHA-256) of the obstacles' file. The mission's metadata
      and the report carry only the obstacles within reach of the flight
      (:func:`~pso_mission.planning.carry.carried_plan`, which records how many were left
      out and this source); the returned ``plan`` keeps them all.
    """
    for path in (mission_path, report_path):
        if path is not None:
            check_writable(path)
    if mission_path is not None and mission is None:
        mission = MissionOptions()
    if mission is not None and problem.origin is None:
        raise InputError("origin is missing: a mission needs the geodetic position of the local frame", field="origin")
    kwargs: dict[str, Any] = {"rng": seed, "options": planner_options}
    result = plan(problem, planner, **kwargs) if planner is not None else plan(problem, **kwargs)
    flown = None
    if mission is not None:
        # Corners are checked with the radius the items carry (the autopilot switches within it).
        options = replace(trajectory or TrajectoryOptions(), climb_limit_deg=problem.climb_limit_deg,
                          corner_radius_m=mission.acceptance_radius_m)
        flown = build_trajectory(result.path_enu, problem.world, options)
    planned = Plan(problem, result, flown)
    # What the files carry (issue #16): the obstacles within reach of this flight.
    carried = carried_plan(planned, source=obstacle_source[0], source_sha256=obstacle_source[1]) if (
        mission is not None or report_path is not None) else planned
    items = None
    extra: dict[str, Any] = {}
    if mission is not None:
        mission = replace(mission, speed_m_s=problem.speed_m_s)
        items = build_mission(flown.path_enu, problem.origin, mission, world=problem.world,
                              metadata=mission_metadata(carried), corner_radius_m=flown.corner_radius_m)
        extra = {"autopilot": items.autopilot.value, "mission_items": len(items.items)}
        if mission_path is not None:
            extra["mission_file"] = str(mission_path)
    report = build_report(carried, scenario=name, extra=extra, flight_limits=flight_limits)
    if mission_path is not None:
        write_mission(mission_path, items)
    if report_path is not None:
        write_report(report_path, report)
    return PlannedMission(planned, items, report)
