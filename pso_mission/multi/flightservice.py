"""Each user's service measured in a flight log of a several-users mission.

A stop of the plan (name, serving point, planned hold) is what one user was promised:
the stops travel in the mission file's metadata (``stops``, written by ``plan`` for a
tour or a fleet; :func:`stops_from_metadata`) and in a multi report
(``uavs[*].services``). For every stop, the samples of the log within ``radius_m`` of
its serving point form the hold as flown (the longest run of consecutive samples
there); the user's P_LoS and rate are computed at each of those samples from the logged
position (the channel of the plan), and:

- ``met_s``: how long the requirement held during that run (each sample counts until
  the next one, the last for one sample period), ``share`` = ``met_s`` / planned hold
  (at most 1);
- ``served``: the requirement held at every sample of a run at least as long as the
  planned hold (less one sample period: the log samples at a finite rate).

:func:`user_columns` gives the per-user columns a tour's flight log carries
(``rate_mbps_<name>``, ``plos_<name>``): each user's link from the UAV at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import FileFormatError
from ..model import channel as ch
from ..model.endpoint import Requirement, ServingRegion
from ..model.geodesy import GeoPoint, geodetic_to_enu
from ..planning.contract import GroundUser

__all__ = ["Stop", "FlownService", "measure_service", "flown_service", "stops_from_metadata", "stops_to_metadata",
           "service_from_mission", "user_columns", "service_table", "log_enu"]

#: A logged sample within this distance of a stop's serving point counts as holding there (m).
HOLD_RADIUS_M = 3.0


@dataclass(frozen=True)
class Stop:
    """One planned stop: the user it serves, the serving point (3,) in local ENU, the hold (s)."""

    name: str
    point_enu: tuple[float, float, float]
    hold_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "point_enu": [float(v) for v in self.point_enu], "hold_s": float(self.hold_s)}


@dataclass(frozen=True)
class FlownService:
    """One user's hold as flown (from UAV ``uav``, 0-based): durations in vehicle seconds,
    the link during the hold (worst and mean), and whether it was served."""

    name: str
    uav: int
    planned_hold_s: float
    held_s: float
    met_s: float
    share: float
    min_plos: float
    min_rate_mbps: float
    mean_rate_mbps: float
    requirement: str
    served: bool


def stops_to_metadata(services: Sequence[Any]) -> list[dict[str, Any]]:
    """The ``stops`` a mission file keeps: one per user, in visiting order (from a plan's services)."""
    return [Stop(s.name, tuple(float(v) for v in s.point_enu), float(s.hold_s)).to_dict() for s in services]


def stops_from_metadata(metadata: Mapping[str, Any] | None) -> list[Stop] | None:
    """The stops of a several-users mission (None: a one-user mission)."""
    raw = (metadata or {}).get("stops")
    if raw is None:
        return None
    try:
        return [Stop(str(s["name"]), tuple(float(v) for v in s["point_enu"]), float(s["hold_s"])) for s in raw]
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"the mission's metadata 'stops' is malformed ({exc}): plan the mission again") from None


def log_enu(log_columns: Mapping[str, np.ndarray], origin: GeoPoint) -> np.ndarray:
    """Logged positions (n, 3) in the local ENU frame of ``origin`` (altitudes relative to it)."""
    geo = np.column_stack([log_columns["lat_deg"], log_columns["lon_deg"],
                           origin.alt_m + np.asarray(log_columns["alt_rel_m"], dtype=float)])
    return geodetic_to_enu(geo, origin)


def _longest_run(near: np.ndarray, t: np.ndarray) -> list[int] | None:
    best, run, best_span = None, [], -1.0
    for i in np.nonzero(near)[0].tolist() + [None]:
        if i is not None and (not run or i == run[-1] + 1):
            run.append(i)
            continue
        if run and t[run[-1]] - t[run[0]] > best_span:
            best, best_span = list(run), t[run[-1]] - t[run[0]]
        run = [i] if i is not None else []
    return best


def measure_service(times_s: np.ndarray, enu: np.ndarray, stops: Sequence[Stop], users: Sequence[GroundUser],
                    channel: ch.ChannelParams, requirement: Requirement, altitude_m: float, *, uav: int = 0,
                    radius_m: float = HOLD_RADIUS_M) -> list[FlownService]:
    """Per stop: the service its user got; see the module docstring.

    times_s (n,) vehicle seconds, enu (n, 3) logged positions in the plan's frame;
    ``users`` by name (a user's own requirement, else ``requirement``); ``altitude_m``
    the plan's serving altitude (B of a rate-fraction requirement).
    """
    t = np.asarray(times_s, dtype=float)
    enu = np.asarray(enu, dtype=float).reshape(-1, 3)
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    by_name = {u.name: u for u in users}
    out = []
    for stop in stops:
        user = by_name[stop.name]
        need = user.requirement or requirement
        region = ServingRegion(tuple(user.position_enu), channel, need, float(altitude_m))
        run = _longest_run(np.linalg.norm(enu - np.asarray(stop.point_enu), axis=1) <= radius_m, t)
        if run is None:
            out.append(FlownService(stop.name, uav, stop.hold_s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, need.describe(), False))
            continue
        link = ch.link_quality(enu[run], np.asarray(user.position_enu, dtype=float), channel, float(altitude_m))
        met = np.asarray(region.satisfied(enu[run]), dtype=bool)
        dt = np.append(np.diff(t[run]), period)
        held = float(t[run[-1]] - t[run[0]] + period)
        met_s = float(dt[met].sum())
        share = min(1.0, met_s / stop.hold_s) if stop.hold_s > 0 else float(bool(met.all()))
        out.append(FlownService(stop.name, uav, float(stop.hold_s), held, met_s, share, float(link.plos.min()),
                                float(link.rate_mbps.min()), float(link.rate_mbps.mean()), need.describe(),
                                bool(met.all()) and held >= stop.hold_s - period))
    return out


def flown_service(log_columns: Mapping[str, np.ndarray], report: Mapping[str, Any], *, uav: int = 0,
                  radius_m: float = HOLD_RADIUS_M) -> list[FlownService]:
    """Per stop of UAV ``uav`` of a multi ``report``: the service its user got in the flight log.

    log_columns: ``time_s``, ``lat_deg``, ``lon_deg``, ``alt_rel_m`` arrays (n,) of a
    ``fly`` log (altitudes relative to the home = the report's origin).
    """
    origin = GeoPoint(**report["origin"])
    stops = [Stop(s["name"], tuple(s["point_enu"]), float(s["hold_s"])) for s in report["uavs"][uav]["services"]]
    users = [GroundUser.from_dict(u) for u in report["users"]]
    return measure_service(np.asarray(log_columns["time_s"], dtype=float), log_enu(log_columns, origin), stops, users,
                           ch.ChannelParams(**report["channel"]), Requirement.from_dict(report["requirement"]),
                           float(report["altitude_m"]), uav=uav, radius_m=radius_m)


def service_from_mission(metadata: Mapping[str, Any] | None, times_s: np.ndarray, enu: np.ndarray, *,
                         uav: int = 0) -> list[FlownService] | None:
    """The per-user service of a flight of a several-users mission (None: not one)."""
    from ..planning.contract import plan_from_metadata

    stops = stops_from_metadata(metadata)
    plan = plan_from_metadata(metadata) if stops else None
    if plan is None:
        return None
    p = plan.problem
    return measure_service(times_s, enu, stops, p.users, p.channel, p.requirement, p.altitude_m, uav=uav)


def user_columns(users: Sequence[GroundUser], channel: ch.ChannelParams, altitude_m: float,
                 enu: np.ndarray) -> dict[str, np.ndarray]:
    """Each user's link at every logged position ``enu`` (n, 3): ``rate_mbps_<name>`` and
    ``plos_<name>`` columns (n,)."""
    enu = np.asarray(enu, dtype=float).reshape(-1, 3)
    columns: dict[str, np.ndarray] = {}
    for user in users:
        link = ch.link_quality(enu, np.asarray(user.position_enu, dtype=float), channel, float(altitude_m))
        columns[f"rate_mbps_{user.name}"] = np.asarray(link.rate_mbps, dtype=float)
        columns[f"plos_{user.name}"] = np.asarray(link.plos, dtype=float)
    return columns


def service_table(services: Sequence[FlownService], *, fleet: bool = False) -> str:
    """One line per user: served or not, share of its hold, held, rate min/mean, P_LoS min."""
    head = f"{'user':10}{'UAV':>4}" if fleet else f"{'user':10}"
    lines = [head + f"{'served':>8}{'share %':>9}{'held s':>8}{'hold s':>8}{'min Mbit/s':>12}{'mean Mbit/s':>13}"
                    f"{'min P_LoS':>11}  requirement"]
    for s in services:
        first = f"{s.name:10}{s.uav + 1:>4}" if fleet else f"{s.name:10}"
        lines.append(first + f"{'yes' if s.served else 'NO':>8}{100 * s.share:>9.1f}{s.held_s:>8.1f}{s.planned_hold_s:>8.1f}"
                     f"{s.min_rate_mbps:>12.2f}{s.mean_rate_mbps:>13.2f}{s.min_plos:>11.3f}  {s.requirement}")
    return "\n".join(lines)
