"""The whole pipeline as one function: problem -> plan -> trajectory -> mission items -> files.

>>> from pso_mission.pipeline import plan_mission          # doctest: +SKIP
>>> outcome = plan_mission(problem, seed=0, mission=MissionOptions(autopilot="px4"),
...                        mission_path="serve.plan", report_path="serve.json")  # doctest: +SKIP

Each stage hands the next one typed values of the plan contract
(:mod:`pso_mission.contract`): the :class:`~pso_mission.contract.PlanProblem`, the
planner's :class:`~pso_mission.contract.PlanResult`, the
:class:`~pso_mission.trajectory.Trajectory`; together a
:class:`~pso_mission.contract.Plan`, embedded unchanged in the mission's metadata
and the report. Errors are the package's (:mod:`pso_mission.errors`) and name the
fields of these values, never a command-line flag.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

from .atomic import check_writable
from .contract import Plan, PlanProblem
from .errors import InputError
from .files import write_mission
from .mission import Mission
from .missionbuild import MissionOptions, build_mission, mission_metadata
from .planners import plan
from .report import Report, build_report, write_report
from .trajectory import TrajectoryOptions, build_trajectory

__all__ = ["PlannedMission", "plan_mission"]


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
        options = replace(trajectory or TrajectoryOptions(), climb_limit_deg=problem.climb_limit_deg)
        flown = build_trajectory(result.path_enu, problem.world, options)
    planned = Plan(problem, result, flown)
    items = None
    extra: dict[str, Any] = {}
    if mission is not None:
        mission = replace(mission, speed_m_s=problem.speed_m_s)
        items = build_mission(flown.path_enu, problem.origin, mission, world=problem.world,
                              metadata=mission_metadata(planned))
        extra = {"autopilot": items.autopilot.value, "mission_items": len(items.items)}
        if mission_path is not None:
            extra["mission_file"] = str(mission_path)
    report = build_report(planned, scenario=name, extra=extra)
    if mission_path is not None:
        write_mission(mission_path, items)
    if report_path is not None:
        write_report(report_path, report)
    return PlannedMission(planned, items, report)
