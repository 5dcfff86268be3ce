"""Flight log and summary: the link quality the user saw along the flown track.

Every telemetry sample becomes one :class:`LogRow`: position, distance and elevation to
the user, P_LoS and expected rate (SPEC §2, through :mod:`pso_mission.channel`), and
whether the straight UAV–user ray crosses a known obstacle. :func:`summarize` reduces the
rows to time flown, distance, energy (E = λ·d, SPEC §4 eq. 14), mean and minimum rate, the
fraction of time the requirement held and the time to serve.

Positions are converted to a local ENU frame centred on the user's ground position
(x east, y north, z up, metres), the frame the channel model and the world use.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, dataclass, fields
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
import pymap3d

from pso_mission.atomic import atomic_write_text
from pso_mission.errors import InputError
from pso_mission.mission import GeoPoint

__all__ = [
    "Requirement",
    "LogRow",
    "FlightSummary",
    "LinkModel",
    "link_model_from_metadata",
    "requirement_from_metadata",
    "user_from_metadata",
    "FlightLogger",
    "summarize",
    "write_csv",
    "world_ray_check",
    "DEFAULT_ENERGY_J_PER_M",
]

#: λ = E0 of the paper (J per metre flown), SPEC §4.
DEFAULT_ENERGY_J_PER_M = 0.7

#: ``(uav_enu (n, 3), user_enu (3,)) -> (plos (n,), rate_mbps (n,))``, metres.
LinkModel = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
#: ``(uav_enu (n, 3), user_enu (3,)) -> blocked (n,) bool``: the straight ray hits an obstacle.
RayCheck = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Requirement:
    """The link the user needs; any of the thresholds that is set must hold.

    ``min_rate_fraction`` is relative to the rate straight above the user at
    ``reference_alt_m`` (point B of SPEC §1).
    """

    min_plos: float | None = None
    min_rate_mbps: float | None = None
    min_rate_fraction: float | None = None
    reference_alt_m: float | None = None

    def is_set(self) -> bool:
        return any(v is not None for v in (self.min_plos, self.min_rate_mbps, self.min_rate_fraction))


@dataclass(frozen=True)
class LogRow:
    """One logged telemetry sample; the CSV columns, in order."""

    time_s: float
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    distance_to_user_m: float
    elevation_deg: float
    plos: float
    rate_mbps: float
    ray_blocked: bool | None
    requirement_met: bool
    mission_item: int


@dataclass(frozen=True)
class FlightSummary:
    """The figures ``fly`` ends with. Times in seconds of the samples' clock."""

    time_flown_s: float
    distance_m: float
    energy_j: float
    mean_rate_mbps: float
    min_rate_mbps: float
    fraction_requirement_met: float
    time_to_serve_s: float | None
    samples: int


def user_from_metadata(metadata: Mapping[str, object]) -> GeoPoint | None:
    """The user position from a mission's metadata (``user``: lat_deg, lon_deg, alt_m)."""
    user = metadata.get("user") if metadata else None
    if not user:
        return None
    try:
        return GeoPoint(float(user["lat_deg"]), float(user["lon_deg"]), float(user.get("alt_m", 0.0)))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"mission metadata 'user' is malformed ({user!r}): need lat_deg and lon_deg") from exc


def requirement_from_metadata(metadata: Mapping[str, object]) -> Requirement:
    """The requirement from a mission's metadata (``requirement``: min_plos / min_rate_mbps ...)."""
    req = (metadata or {}).get("requirement") or {}
    if not isinstance(req, Mapping):
        raise InputError(f"mission metadata 'requirement' must be an object, got {req!r}")
    known = {f.name for f in fields(Requirement)}
    unknown = sorted(set(req) - known)
    if unknown:
        raise InputError(f"unknown requirement key(s) {', '.join(unknown)}: use {', '.join(sorted(known))}")
    return Requirement(**{k: (None if v is None else float(v)) for k, v in req.items()})


def link_model_from_metadata(metadata: Mapping[str, object]) -> LinkModel | None:
    """A link model from the mission's ``channel`` metadata via :mod:`pso_mission.channel`.

    ``channel`` may be ``{"preset": NAME, ...overrides}`` or plain ChannelParams fields.
    Returns None when the channel module is not available.
    """
    try:
        from pso_mission import channel
    except ImportError:
        return None
    spec = dict((metadata or {}).get("channel") or {})
    name = spec.pop("preset", "default")
    params = channel.preset(str(name))
    if spec:
        try:
            params = params.with_(**{k: float(v) for k, v in spec.items()})
        except TypeError as exc:
            raise InputError(f"unknown channel parameter in mission metadata: {exc}") from exc

    def model(uav_enu: np.ndarray, user_enu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return channel.plos(uav_enu, user_enu, params), channel.rate_mbps(uav_enu, user_enu, params)

    return model


def _requirement_met(req: Requirement, plos: float, rate_mbps: float, rate_b_mbps: float | None) -> bool:
    if not req.is_set():
        return False
    checks = []
    if req.min_plos is not None:
        checks.append(plos >= req.min_plos)
    if req.min_rate_mbps is not None:
        checks.append(rate_mbps >= req.min_rate_mbps)
    if req.min_rate_fraction is not None and rate_b_mbps:
        checks.append(rate_mbps >= req.min_rate_fraction * rate_b_mbps)
    return any(checks)


class FlightLogger:
    """Turns samples into rows as they come; the rows are kept for the summary.

    ``home`` gives AMSL = home altitude + relative altitude; ``user`` is AMSL. The link
    model and the ray check get ENU metres around ``origin`` (default: the user), e.g.
    a scenario's origin so that its obstacles line up.
    """

    def __init__(
        self,
        user: GeoPoint,
        home: GeoPoint,
        *,
        link: LinkModel | None = None,
        ray_blocked: RayCheck | None = None,
        requirement: Requirement = Requirement(),
        origin: GeoPoint | None = None,
    ) -> None:
        self.user = user
        self.home = home
        self.origin = origin or user
        self.link = link
        self.ray_blocked = ray_blocked
        self.requirement = requirement
        self.rows: list[LogRow] = []
        self._user_enu = self._enu(user.lat_deg, user.lon_deg, user.alt_m)
        self._rate_b: float | None = None
        if link is not None and requirement.min_rate_fraction is not None:
            if requirement.reference_alt_m is None:
                raise InputError("a rate-fraction requirement needs reference_alt_m (the altitude of B)")
            b = (self._user_enu + np.array([0.0, 0.0, requirement.reference_alt_m])).reshape(1, 3)
            self._rate_b = float(np.asarray(link(b, self._user_enu)[1]).reshape(-1)[0])

    def _enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        o = self.origin
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, o.lat_deg, o.lon_deg, o.alt_m)
        return np.array([float(e), float(n), float(u)])

    def to_enu(self, lat_deg: float, lon_deg: float, alt_rel_m: float) -> np.ndarray:
        """A vehicle position as ENU metres around ``origin``, shape (3,)."""
        return self._enu(lat_deg, lon_deg, self.home.alt_m + alt_rel_m)

    def add(self, time_s: float, lat_deg: float, lon_deg: float, alt_rel_m: float, mission_item: int = -1) -> LogRow:
        uav = self.to_enu(lat_deg, lon_deg, alt_rel_m)
        # Distance and elevation in the user's own local frame (its vertical), whatever the origin.
        u = self.user
        rel = np.array(pymap3d.geodetic2enu(lat_deg, lon_deg, self.home.alt_m + alt_rel_m, u.lat_deg, u.lon_deg, u.alt_m), dtype=float)
        distance_m = float(np.linalg.norm(rel))
        elevation_deg = math.degrees(math.asin(max(-1.0, min(1.0, rel[2] / distance_m)))) if distance_m > 0 else 90.0
        plos = rate = float("nan")
        if self.link is not None:
            p, r = self.link(uav.reshape(1, 3), self._user_enu)
            plos, rate = float(np.asarray(p).reshape(-1)[0]), float(np.asarray(r).reshape(-1)[0])
        blocked = None
        if self.ray_blocked is not None:
            blocked = bool(np.asarray(self.ray_blocked(uav.reshape(1, 3), self._user_enu)).reshape(-1)[0])
        row = LogRow(
            time_s=float(time_s),
            lat_deg=float(lat_deg),
            lon_deg=float(lon_deg),
            alt_rel_m=float(alt_rel_m),
            distance_to_user_m=distance_m,
            elevation_deg=elevation_deg,
            plos=plos,
            rate_mbps=rate,
            ray_blocked=blocked,
            requirement_met=_requirement_met(self.requirement, plos, rate, self._rate_b),
            mission_item=int(mission_item),
        )
        self.rows.append(row)
        return row


def world_ray_check(world) -> RayCheck:
    """A :data:`RayCheck` from a :class:`pso_mission.world.World` (its ``segments_blocked``).

    The obstacles as they are, without the planning clearance: this is about the radio
    path, not about flying safely.
    """
    try:
        from pso_mission.world import Clearance

        world = world.with_clearance(Clearance())
    except (ImportError, AttributeError, TypeError):
        pass

    def check(uav_enu: np.ndarray, user_enu: np.ndarray) -> np.ndarray:
        starts = np.broadcast_to(np.asarray(user_enu, dtype=float), np.shape(uav_enu))
        return np.asarray(world.segments_blocked(starts, np.asarray(uav_enu, dtype=float)), dtype=bool)

    return check


def summarize(
    rows: Sequence[LogRow],
    *,
    energy_j_per_m: float = DEFAULT_ENERGY_J_PER_M,
    home: GeoPoint | None = None,
    served_time_s: float | None = None,
) -> FlightSummary:
    """Reduce logged rows to the flight's figures.

    Distance is the 3D length of the sampled track; the fraction of time the requirement
    held weights each sample by the time to the next one (zero-order hold). Time to
    serve is ``served_time_s`` (when the vehicle reached the serving point) if given,
    else the first time the requirement held, relative to the first sample.

    >>> summarize([]).samples
    0
    """
    if not rows:
        return FlightSummary(0.0, 0.0, 0.0, float("nan"), float("nan"), 0.0, None, 0)
    t = np.array([r.time_s for r in rows])
    origin = home or GeoPoint(rows[0].lat_deg, rows[0].lon_deg, 0.0)
    e, n, u = pymap3d.geodetic2enu(
        np.array([r.lat_deg for r in rows]),
        np.array([r.lon_deg for r in rows]),
        np.array([origin.alt_m + r.alt_rel_m for r in rows]),
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_m,
    )
    track = np.column_stack([np.atleast_1d(e), np.atleast_1d(n), np.atleast_1d(u)])
    distance_m = float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum()) if len(rows) > 1 else 0.0
    rates = np.array([r.rate_mbps for r in rows])
    met = np.array([r.requirement_met for r in rows])
    dt = np.diff(t)
    total_s = float(t[-1] - t[0])
    fraction = float((dt * met[:-1]).sum() / total_s) if total_s > 0 else float(met[-1])
    finite = rates[np.isfinite(rates)]
    if served_time_s is not None:
        serve = float(served_time_s - t[0])
    else:
        first = np.flatnonzero(met)
        serve = float(t[first[0]] - t[0]) if first.size else None
    return FlightSummary(
        time_flown_s=total_s,
        distance_m=distance_m,
        energy_j=energy_j_per_m * distance_m,
        mean_rate_mbps=float(finite.mean()) if finite.size else float("nan"),
        min_rate_mbps=float(finite.min()) if finite.size else float("nan"),
        fraction_requirement_met=fraction,
        time_to_serve_s=serve,
        samples=len(rows),
    )


def write_csv(path, rows: Iterable[LogRow]) -> None:
    """Write rows as CSV with a header of the :class:`LogRow` field names (atomically; ``-``: stdout)."""
    names = [f.name for f in fields(LogRow)]
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=names)
    writer.writeheader()
    for row in rows:
        values = asdict(row)
        values["ray_blocked"] = "" if values["ray_blocked"] is None else int(values["ray_blocked"])
        values["requirement_met"] = int(values["requirement_met"])
        writer.writerow(values)
    atomic_write_text(path, buffer.getvalue(), newline="\n")
