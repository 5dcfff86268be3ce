"""The plan report: one JSON object with everything a planning run decided.

Keys (issue #2): ``origin`` {lat_deg, lon_deg, alt_m}, ``start_enu``, ``user_enu``,
``endpoint_enu``, ``path_enu`` (the polyline flown, [[x, y, z], ...] metres),
``distance_m``, ``energy_j``, ``time_s``, ``plos_endpoint``, ``rate_mbps_endpoint``,
``rate_fraction_endpoint``, ``planner``, ``seed``, ``planning_time_s``, plus the
problem's parameters so that the run can be repeated, and the world it was planned in
(``obstacles`` in the scenario JSON obstacle format, ``area_m`` or None) so that a
report can be drawn on its own (``pso-mission plot``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from typing import Any

import numpy as np

from . import channel as ch
from .atomic import atomic_write_text
from .energy import path_metrics
from .mission import GeoPoint
from .planners.base import PlanProblem, PlanResult
from .scenario import _obstacle_to_dict

__all__ = ["build_report", "write_report", "endpoint_link"]

REPORT_VERSION = 1


def endpoint_link(problem: PlanProblem, point_enu: np.ndarray) -> ch.LinkQuality:
    return ch.link_quality(np.asarray(point_enu, dtype=float), problem.user, problem.channel, problem.altitude_m)


def _floats(values: np.ndarray) -> list:
    return np.asarray(values, dtype=float).tolist()


def build_report(
    problem: PlanProblem,
    result: PlanResult,
    origin: GeoPoint,
    *,
    scenario: str | None = None,
    path_enu: np.ndarray | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The report dict; ``path_enu`` overrides the planner's path (e.g. the smoothed one)."""
    path = np.asarray(result.path_enu if path_enu is None else path_enu, dtype=float)
    metrics = path_metrics(path, problem.energy, problem.speed_m_s)
    link = endpoint_link(problem, path[-1])
    region = problem.region
    report: dict[str, Any] = {
        "format": "pso-mission-report",
        "version": REPORT_VERSION,
        "scenario": scenario,
        "origin": {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m},
        "start_enu": _floats(problem.start),
        "user_enu": _floats(problem.user),
        "point_b_enu": _floats(region.point_b),
        "endpoint_enu": _floats(path[-1]),
        "path_enu": _floats(path),
        "planner_path_enu": _floats(result.path_enu),
        "distance_m": metrics.distance_m,
        "energy_j": metrics.energy_j,
        "energy_path_j": metrics.energy_path_j,
        "energy_curve_j": metrics.energy_curve_j,
        "time_s": metrics.time_s,
        "plos_endpoint": float(link.plos[0]),
        "rate_mbps_endpoint": float(link.rate_mbps[0]),
        "rate_fraction_endpoint": float(link.rate_fraction[0]),
        "rate_mbps_b": region.rate_b_mbps,
        "serving_radius_m": replace(region, margin_m=0.0).radius_at(problem.altitude_m),
        "requirement": problem.requirement.to_dict(),
        "serving_margin_m": problem.serving_margin_m,
        "altitude_m": problem.altitude_m,
        "altitude_limits_m": list(problem.altitude_limits_m) if problem.altitude_limits_m else None,
        "clearance_m": {
            "horizontal": problem.world.clearance.horizontal_m,
            "vertical": problem.world.clearance.vertical_m,
        },
        "area_m": [list(axis) for axis in problem.world.area_m] if problem.world.area_m is not None else None,
        "obstacles": [_obstacle_to_dict(o) for o in problem.world.obstacles],
        "speed_m_s": problem.speed_m_s,
        "climb_limit_deg": problem.climb_limit_deg,
        "channel": asdict(problem.channel),
        "energy_params": asdict(problem.energy),
        "planner": result.planner,
        "seed": result.seed,
        "success": result.success,
        "message": result.message,
        "nit": result.nit,
        "nfev": result.nfev,
        "planning_time_s": result.planning_time_s,
    }
    if extra:
        report.update(extra)
    return report


def write_report(path, report: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(report, indent=2, allow_nan=False) + "\n")
