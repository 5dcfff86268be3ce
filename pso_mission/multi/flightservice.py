"""Each user's service measured in a flight log of a several-users mission.

For every stop of the plan (a multi report's ``uavs[*].services``), the samples of the
log within ``radius_m`` of the stop's serving point form the hold as flown (the
longest run of consecutive samples there); the user's P_LoS and rate are computed at
each of those samples from the logged position (the channel of the report), and the
user counts as served when the requirement held at every sample of a run at least as
long as the planned hold (less one sample period: the log samples at a finite rate).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..model import channel as ch
from ..model.endpoint import Requirement, ServingRegion
from ..model.geodesy import GeoPoint, geodetic_to_enu

__all__ = ["FlownService", "flown_service"]


@dataclass(frozen=True)
class FlownService:
    """One user's hold as flown: duration and the worst link during it."""

    name: str
    planned_hold_s: float
    held_s: float
    min_plos: float
    min_rate_mbps: float
    requirement: str
    served: bool


def flown_service(log_columns: Mapping[str, np.ndarray], report: Mapping[str, Any], *, uav: int = 0,
                  radius_m: float = 3.0) -> list[FlownService]:
    """Per stop of UAV ``uav`` of ``report``: the service its user got in the flight log.

    log_columns: ``time_s``, ``lat_deg``, ``lon_deg``, ``alt_rel_m`` arrays (n,) of a
    ``fly`` log (altitudes relative to the home = the report's origin).
    """
    origin = GeoPoint(**report["origin"])
    t = np.asarray(log_columns["time_s"], dtype=float)
    geo = np.column_stack([log_columns["lat_deg"], log_columns["lon_deg"],
                           origin.alt_m + np.asarray(log_columns["alt_rel_m"], dtype=float)])
    enu = geodetic_to_enu(geo, origin)
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    channel = ch.ChannelParams(**report["channel"])
    users = {u["name"]: u for u in report["users"]}
    out = []
    for service in report["uavs"][uav]["services"]:
        user = users[service["name"]]
        requirement = Requirement.from_dict(user.get("requirement") or report["requirement"])
        region = ServingRegion(tuple(user["position_enu"]), channel, requirement, float(report["altitude_m"]))
        point = np.asarray(service["point_enu"], dtype=float)
        near = np.linalg.norm(enu - point, axis=1) <= radius_m
        best, run, best_span = None, [], -1.0
        for i in np.nonzero(near)[0].tolist() + [None]:
            if i is not None and (not run or i == run[-1] + 1):
                run.append(i)
                continue
            if run and t[run[-1]] - t[run[0]] > best_span:
                best, best_span = list(run), t[run[-1]] - t[run[0]]
            run = [i] if i is not None else []
        if best is None:
            out.append(FlownService(service["name"], service["hold_s"], 0.0, 0.0, 0.0, requirement.describe(), False))
            continue
        link = ch.link_quality(enu[best], np.asarray(user["position_enu"], dtype=float), channel, float(report["altitude_m"]))
        held = best_span + period
        met = bool(np.all(region.satisfied(enu[best])))
        out.append(FlownService(service["name"], float(service["hold_s"]), float(held), float(link.plos.min()),
                                float(link.rate_mbps.min()), requirement.describe(),
                                met and held >= service["hold_s"] - period))
    return out
