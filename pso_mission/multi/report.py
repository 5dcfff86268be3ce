"""The report of a several-users plan: one JSON object (``format: pso-mission-multi-report``).

Keys: ``mode`` (together | sequential | fleet), ``origin``, ``users`` (name,
position_enu, requirement, weight, hold_s), ``requirement`` (the default one),
``channel``, ``altitude_m``, ``clearance_m``, ``obstacles`` (scenario format),
``area_m``, ``speed_m_s``, and per UAV under ``uavs``: ``path_enu``, ``altitude_m``,
``launch_delay_s``, ``order`` (user names in visiting order), ``services`` (per stop:
name, point_enu, plos, rate_mbps, arrival_s, hold_s), ``distance_m``, ``energy_j``,
``time_s``. ``together`` adds ``hover`` (point_enu, alt_m, reason); ``fleet`` adds
``makespan_s``, ``lower_bound_s``, ``min_separation_m``, ``separation_m``.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from ..planning.contract import obstacle_to_dict
from ..model.energy import path_metrics
from ..model.geodesy import GeoPoint
from .fleet import FleetPlan
from .serve import HoverChoice, ServeProblem, TourPlan

__all__ = ["REPORT_FORMAT", "hover_report", "tour_report", "fleet_report", "is_multi_report"]

REPORT_FORMAT = "pso-mission-multi-report"
REPORT_VERSION = 1


def is_multi_report(data: Any) -> bool:
    return isinstance(data, dict) and data.get("format") == REPORT_FORMAT


def _base(problem: ServeProblem, origin: GeoPoint, mode: str) -> dict[str, Any]:
    world = problem.world
    return {
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "mode": mode,
        "origin": {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m},
        "start_enu": [float(v) for v in problem.start_enu],
        "users": [u.to_dict() for u in problem.users],
        "requirement": problem.requirement.to_dict(),
        "channel": asdict(problem.channel),
        "altitude_m": problem.altitude_m,
        "serving_margin_m": problem.serving_margin_m,
        "clearance_m": {"horizontal": world.clearance.horizontal_m, "vertical": world.clearance.vertical_m},
        "obstacles": [obstacle_to_dict(o) for o in world.obstacles],
        "area_m": None if world.area_m is None else [list(a) for a in world.area_m],
        "speed_m_s": problem.speed_m_s,
        "then": problem.then,
    }


def _uav(problem: ServeProblem, plan: TourPlan, alt_m: float, delay_s: float = 0.0) -> dict[str, Any]:
    return {
        "path_enu": np.asarray(plan.path_enu, dtype=float).tolist(),
        "altitude_m": float(alt_m),
        "launch_delay_s": float(delay_s),
        "order": [problem.users[i].name for i in plan.order],
        "services": [s.to_dict() for s in plan.services],
        "distance_m": plan.metrics.distance_m,
        "energy_j": plan.metrics.energy_j,
        "time_s": plan.total_time_s,
        "method": None if plan.tour is None else plan.tour.method,
    }


def hover_report(problem: ServeProblem, choice: HoverChoice, path_enu: np.ndarray, origin: GeoPoint) -> dict[str, Any]:
    """Report of ``together``: one path to one hover point serving every user."""
    metrics = path_metrics(path_enu, problem.energy, problem.speed_m_s)
    services = []
    for i, user in enumerate(problem.users):
        link = problem.link(i, choice.point_enu)
        services.append({"name": user.name, "point_enu": [float(v) for v in choice.point_enu], "plos": float(link.plos[0]),
                         "rate_mbps": float(link.rate_mbps[0]), "arrival_s": metrics.time_s,
                         "hold_s": float(problem.hold_s or 0.0)})
    data = _base(problem, origin, "together")
    data["hover"] = {"point_enu": [float(v) for v in choice.point_enu], "alt_m": choice.alt_m, "reason": choice.reason}
    data["uavs"] = [{"path_enu": np.asarray(path_enu, dtype=float).tolist(), "altitude_m": choice.alt_m,
                     "launch_delay_s": 0.0, "order": [u.name for u in problem.users], "services": services,
                     "distance_m": metrics.distance_m, "energy_j": metrics.energy_j, "time_s": metrics.time_s}]
    data.update(services=services, distance_m=metrics.distance_m, energy_j=metrics.energy_j, time_s=metrics.time_s)
    return data


def tour_report(problem: ServeProblem, plan: TourPlan, origin: GeoPoint) -> dict[str, Any]:
    """Report of ``sequential``: one UAV's tour."""
    data = _base(problem, origin, "sequential")
    data["uavs"] = [_uav(problem, plan, problem.altitude_m)]
    data.update(distance_m=plan.metrics.distance_m, energy_j=plan.metrics.energy_j, time_s=plan.total_time_s)
    return data


def fleet_report(problem: ServeProblem, fleet: FleetPlan, origin: GeoPoint) -> dict[str, Any]:
    """Report of ``fleet``: one entry per UAV (idle UAVs have an empty path)."""
    data = _base(problem, origin, "fleet")
    data["uavs"] = [
        _uav(problem, plan, fleet.altitudes_m[u], fleet.launch_delay_s[u]) if plan is not None else
        {"path_enu": [], "altitude_m": float(fleet.altitudes_m[u]), "launch_delay_s": 0.0, "order": [], "services": [],
         "distance_m": 0.0, "energy_j": 0.0, "time_s": 0.0}
        for u, plan in enumerate(fleet.plans)
    ]
    data.update(makespan_s=fleet.makespan_s, lower_bound_s=fleet.lower_bound_s, min_separation_m=fleet.min_separation_m,
                separation_m=fleet.separation_m, separation=fleet.separation, objective=fleet.objective,
                energy_j=fleet.energy_j, homes_enu=np.asarray(fleet.homes_enu).tolist())
    return data
