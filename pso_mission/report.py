"""The plan report: the plan contract and the figures a planning run ended with.

Layout (version 2)::

    {"format": "pso-mission-report", "version": 2, "scenario": NAME | null,
     "plan": {...},                      # the plan contract, pso_mission.planning.contract.Plan.to_dict()
     "point_b_enu", "endpoint_enu",      # [x, y, z] metres
     "distance_m", "energy_j", "energy_path_j", "energy_curve_j", "time_s",
                                         # the paper's figures: E from distance, time = d / v
     "predicted_<ardupilot|px4>_flight_time_s", "..._time_to_serving_s", "..._takeoff_s",
     "..._energy_profile_j",             # what the vehicle will take (pso_mission.mavlink.flighttime)
     "..._parameters",                   # "defaults", or "vehicle" (plan --connect: its own parameters)
     "plos_endpoint", "rate_mbps_endpoint", "rate_fraction_endpoint", "rate_mbps_b",
     "serving_radius_m",                 # of the region without margin, at the serving altitude
     "planning_time_s",                  # how long the planner ran (not part of the plan)
     "ground_model",                     # "dem FILE (CRS)" or "flat at home's altitude"
     "home_ground_amsl_m", "user_ground_amsl_m", "endpoint_ground_amsl_m",
     "endpoint_height_above_ground_m",   # above the ground under the serving point
     "min_height_above_ground_m",        # along the path after the vertical take-off
     ...}                                # mission facts when a mission was written

The figures are of the path flown (the trajectory's, else the planner's polyline) and
are derived from ``plan``: a reader that needs the problem, the result or the path
reads ``plan``, never the figures. :func:`write_report` and :func:`read_report` are
the writer and reader, side by side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .atomic import atomic_write_text
from .planning.contract import Plan
from .errors import FileFormatError
from .mavlink.flighttime import FlightLimits, predicted_figures
from .jsonfile import dumps_readable, read_json_file

__all__ = ["Report", "build_report", "report_figures", "write_report", "read_report", "FORMAT", "VERSION"]

FORMAT = "pso-mission-report"
VERSION = 2


@dataclass(frozen=True)
class Report:
    """A plan, the name of its scenario (or None) and the figures of the path flown."""

    plan: Plan
    scenario: str | None = None
    figures: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, "scenario": self.scenario, "plan": self.plan.to_dict(),
                **self.figures}

    @staticmethod
    def from_dict(data: Any, where: str = "report") -> "Report":
        if not isinstance(data, Mapping) or data.get("format") != FORMAT:
            raise FileFormatError(f"{where} is not a pso-mission report: write one with 'pso-mission plan --report FILE.json'")
        if data.get("version") != VERSION:
            raise FileFormatError(
                f"{where} has report version {data.get('version')!r}: this tool reads version {VERSION} "
                "(re-run 'pso-mission plan --report')"
            )
        try:
            plan = Plan.from_dict(data.get("plan"))
        except FileFormatError as exc:
            raise FileFormatError(f"{where}: {exc}") from None
        scenario = data.get("scenario")
        figures = {k: v for k, v in data.items() if k not in ("format", "version", "scenario", "plan")}
        return Report(plan, None if scenario is None else str(scenario), figures)


def _floats(values: np.ndarray) -> list:
    return np.asarray(values, dtype=float).tolist()


def report_figures(plan: Plan, flight_limits: FlightLimits | None = None) -> dict[str, Any]:
    """The figures of the path ``plan`` flies: distance, energy, time, link at the endpoint.

    ``distance_m``, ``energy_j`` and ``time_s`` are the paper's (distance-based energy,
    ``time = distance / speed``, as in its Table 5); ``predicted_*`` are the flight time, time
    to the serving point and energy along the predicted speed profile on each autopilot
    with its default parameters, or for the connected vehicle's autopilot its own
    ``flight_limits`` (:func:`pso_mission.mavlink.flighttime.predicted_figures`).
    """
    problem = plan.problem
    path = plan.path_enu
    metrics = problem.metrics(path)
    link = problem.link(path[-1])
    region = problem.service_region
    return {
        "point_b_enu": _floats(region.point_b),
        "endpoint_enu": _floats(path[-1]),
        "distance_m": metrics.distance_m,
        "energy_j": metrics.energy_j,
        "energy_path_j": metrics.energy_path_j,
        "energy_curve_j": metrics.energy_curve_j,
        "time_s": metrics.time_s,
        "plos_endpoint": float(link.plos[0]),
        "rate_mbps_endpoint": float(link.rate_mbps[0]),
        "rate_fraction_endpoint": float(link.rate_fraction[0]),
        "rate_mbps_b": region.rate_b_mbps,
        "serving_radius_m": region.radius_at(problem.altitude_m),
        **predicted_figures(path, problem.speed_m_s, flight_limits),
        **ground_figures(plan),
    }


def ground_figures(plan: Plan, spacing_m: float = 1.0) -> dict[str, Any]:
    """Ground elevations (AMSL) and heights above ground of the path ``plan`` flies (docs/model.md §6a).

    Without a DEM the ground is flat at the origin's altitude. The height above ground
    along the path is sampled every ``spacing_m`` after the vertical take-off.
    """
    problem = plan.problem
    world, path = problem.world, plan.path_enu
    home_alt = 0.0 if problem.origin is None else float(problem.origin.alt_m)
    terrain = world.terrain
    model = "flat at home's altitude" if terrain is None else f"dem {terrain.source} ({terrain.crs})"
    flown = path[1:] if len(path) > 2 and np.allclose(path[0, :2], path[1, :2]) else path
    if len(flown) > 1:
        steps = np.maximum(np.ceil(np.linalg.norm(np.diff(flown, axis=0), axis=1) / spacing_m).astype(int), 1)
        samples = np.concatenate(
            [a + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (b - a) for a, b, n in zip(flown[:-1], flown[1:], steps)]
            + [flown[-1:]]
        )
    else:
        samples = flown
    above = samples[:, 2] - world.ground_m(samples)
    ground = world.ground_m(np.vstack([problem.user[None, :], path[-1:]]))
    return {
        "ground_model": model,
        "home_ground_amsl_m": home_alt,
        "user_ground_amsl_m": home_alt + float(ground[0]),
        "endpoint_ground_amsl_m": home_alt + float(ground[1]),
        "endpoint_height_above_ground_m": float(path[-1, 2] - ground[1]),
        "min_height_above_ground_m": float(above.min()),
    }


def build_report(
    plan: Plan, *, scenario: str | None = None, extra: Mapping[str, Any] | None = None,
    flight_limits: FlightLimits | None = None,
) -> Report:
    """The report of ``plan`` and its planning time; ``extra`` adds facts such as the mission file written.

    ``flight_limits``: the connected vehicle's (its predicted figures use them)."""
    figures = {**report_figures(plan, flight_limits), "planning_time_s": float(plan.result.planning_time_s)}
    return Report(plan, scenario, {**figures, **dict(extra or {})})


def write_report(path, report: Report) -> None:
    """Write ``report`` as JSON, atomically."""
    # Indented for people, the bulk geometry (obstacles, paths, DEM) on one line each.
    atomic_write_text(path, dumps_readable(report.to_dict()) + "\n")


def read_report(path: str | Path) -> Report:
    """Read a report written by :func:`write_report`; a FileFormatError names what is wrong."""
    return Report.from_dict(read_json_file(path, "report file"), f"report {path}")
