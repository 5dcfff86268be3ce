"""The flight log: the link quality the user saw along the flown track, summed up and kept as CSV.

Every telemetry sample becomes one :class:`LogRow`: position, distance and elevation to
the user, P_LoS and expected rate (docs/model.md §2, through :mod:`pso_mission.model.channel`),
whether the requirement held there and whether the straight UAV–user ray crosses a
known obstacle. :func:`summarize` reduces the rows to time flown, distance, energy
(E = λ·d, docs/model.md §4), mean and minimum rate, the fraction of time the
requirement held and the time to serve.

What the user needs comes from the plan contract (:class:`~pso_mission.planning.contract.PlanProblem`):
the requirement held at a sample when :meth:`ServingRegion.satisfied
<pso_mission.model.endpoint.ServingRegion.satisfied>` of the problem's
:attr:`~pso_mission.planning.contract.PlanProblem.service_region` says so, the same test the
planner uses, without the serving margin (the margin is the planner's buffer so that a
vehicle holding near the endpoint still meets the requirement; docs/model.md §3).
Positions are converted to the problem's local ENU frame (x east, y north, z up,
metres around its ``origin``), the frame of its user, channel and obstacles.

:func:`write_csv` and :func:`read_csv` are the log's writer and reader, side by side.
The file starts with ``# key: value`` header lines (``requirement``, ``rate_b_mbps``,
``serving_margin_m``, ``hold_start_s``/``hold_end_s``: the hold ``fly`` measured; ``clock``:
``vehicle`` when ``time_s`` is the vehicle's own time of each report, ``arrival`` when the vehicle
gave none and it is the ground's arrival clock;
:meth:`FlightLogger.write_csv` fills them), then one row per sample with the :class:`LogRow` columns.
The share of time the requirement held is :func:`pso_mission.vehicle.service.held_share` over
those rows, for the summary and the plot alike.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
import pymap3d

from ..model import channel as ch
from ..atomic import atomic_write_text
from ..planning.contract import PlanProblem
from ..model.endpoint import Requirement
from ..errors import FileFormatError, InputError
from ..model.geodesy import GeoPoint, geodetic_to_enu
from ..model.world import Clearance, World
from .service import held_share

__all__ = [
    "LogRow",
    "FlightSummary",
    "FlightLog",
    "FlightLogger",
    "FLIGHT_COLUMNS",
    "problem_for_user",
    "summarize",
    "write_csv",
    "read_csv",
    "world_ray_check",
    "DEFAULT_ENERGY_J_PER_M",
]

#: λ = E0 of the paper (J per metre flown), docs/model.md §4.
DEFAULT_ENERGY_J_PER_M = 0.7
#: Columns a flight CSV must have (others, e.g. ``ray_blocked``, are used when present).
FLIGHT_COLUMNS = ("time_s", "lat_deg", "lon_deg", "alt_rel_m", "plos", "rate_mbps")

#: ``(uav_enu (n, 3), user_enu (3,)) -> blocked (n,) bool``: the straight ray hits an obstacle.
RayCheck = Callable[[np.ndarray, np.ndarray], np.ndarray]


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
    #: The ground under the UAV (AMSL) and the UAV's height above it: from the plan's
    #: terrain, else flat ground at home's altitude (docs/model.md §6a).
    ground_amsl_m: float = math.nan
    height_above_ground_m: float = math.nan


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


def problem_for_user(problem: PlanProblem, user: GeoPoint) -> PlanProblem:
    """``problem`` with its user moved to ``user``'s latitude and longitude (on the terrain's ground there,
    else at the same ground height)."""
    if problem.origin is None:
        raise InputError("the plan's problem has no origin: cannot place a user given in degrees", field="origin")
    xy = geodetic_to_enu(np.array([[user.lat_deg, user.lon_deg, problem.origin.alt_m]]), problem.origin)[0, :2]
    z = float(problem.world.ground_m(xy[None, :])[0]) if problem.world.terrain is not None else float(problem.user_enu[2])
    return replace(problem, user_enu=(float(xy[0]), float(xy[1]), z))


class FlightLogger:
    """Turns samples into rows as they come; the rows are kept for the summary.

    With ``problem`` (the plan's; it needs an ``origin``), the link is computed with its
    channel, the requirement judged by its service region, and the ray checked against
    its obstacles (unless ``ray_blocked`` is given). Without one (a mission planned
    elsewhere), ``user`` (AMSL) is needed: distance and elevation are logged, P_LoS and
    rate with the default channel, and the requirement is never met (unknown).
    ``home`` gives AMSL = home altitude + relative altitude.
    """

    def __init__(
        self,
        home: GeoPoint,
        *,
        problem: PlanProblem | None = None,
        user: GeoPoint | None = None,
        ray_blocked: RayCheck | None = None,
    ) -> None:
        self.home = home
        self.problem = problem
        if problem is not None:
            if problem.origin is None:
                raise InputError("a flight log needs the plan's origin (problem.origin)", field="origin")
            self.origin = problem.origin
            self._user_enu = problem.user
            self.channel = problem.channel
            self.region = problem.service_region
            if ray_blocked is None and problem.world.obstacles:
                ray_blocked = world_ray_check(problem.world)
        elif user is not None:
            self.origin = user
            self._user_enu = np.zeros(3)
            self.channel = ch.preset("default")
            self.region = None
        else:
            raise InputError("a flight log needs the plan's problem or the user's position")
        self.ray_blocked = ray_blocked
        self.rows: list[LogRow] = []
        lat, lon, alt = pymap3d.enu2geodetic(*self._user_enu, self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m)
        self.user = GeoPoint(float(lat), float(lon), float(alt))

    @property
    def requirement(self) -> Requirement | None:
        return None if self.region is None else self.region.requirement

    @property
    def rate_b_mbps(self) -> float | None:
        """The rate at B, the point the rate-fraction requirement is relative to (None without a plan)."""
        return None if self.region is None else self.region.rate_b_mbps

    def to_enu(self, lat_deg: float, lon_deg: float, alt_rel_m: float) -> np.ndarray:
        """A vehicle position as ENU metres around ``origin``, shape (3,)."""
        o = self.origin
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, self.home.alt_m + alt_rel_m, o.lat_deg, o.lon_deg, o.alt_m)
        return np.array([float(e), float(n), float(u)])

    def add(self, time_s: float, lat_deg: float, lon_deg: float, alt_rel_m: float, mission_item: int = -1) -> LogRow:
        uav = self.to_enu(lat_deg, lon_deg, alt_rel_m).reshape(1, 3)
        # Distance and elevation in the user's own local frame (its vertical), whatever the origin.
        u = self.user
        rel = np.array(pymap3d.geodetic2enu(lat_deg, lon_deg, self.home.alt_m + alt_rel_m, u.lat_deg, u.lon_deg, u.alt_m), dtype=float)
        distance_m = float(np.linalg.norm(rel))
        elevation_deg = math.degrees(math.asin(max(-1.0, min(1.0, rel[2] / distance_m)))) if distance_m > 0 else 90.0
        plos = float(ch.plos(uav, self._user_enu, self.channel)[0])
        rate = float(ch.rate_mbps(uav, self._user_enu, self.channel)[0])
        if self.problem is not None:
            ground_amsl = self.origin.alt_m + float(self.problem.world.ground_m(uav)[0])
        else:
            ground_amsl = self.home.alt_m  # flat ground at home's altitude
        blocked = None
        if self.ray_blocked is not None:
            blocked = bool(np.asarray(self.ray_blocked(uav, self._user_enu)).reshape(-1)[0])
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
            requirement_met=bool(self.region is not None and self.region.satisfied(uav)[0]),
            mission_item=int(mission_item),
            ground_amsl_m=ground_amsl,
            height_above_ground_m=self.home.alt_m + float(alt_rel_m) - ground_amsl,
        )
        self.rows.append(row)
        return row

    def write_csv(self, path, *, hold_s: tuple[float, float] | None = None,
                  extra_columns: Mapping[str, Sequence[float]] | None = None, clock: str | None = None) -> None:
        """Write the rows with the headers of this logger's plan and the measured hold ``hold_s``
        (start, end on the rows' clock; see :func:`write_csv`)."""
        terrain = None if self.problem is None else self.problem.world.terrain
        write_csv(path, self.rows, requirement=self.requirement, rate_b_mbps=self.rate_b_mbps,
                  serving_margin_m=None if self.problem is None else self.problem.serving_margin_m,
                  ground_model="flat at home's altitude" if terrain is None else f"dem {terrain.source} ({terrain.crs})",
                  hold_s=hold_s, extra_columns=extra_columns, clock=clock)


def world_ray_check(world: World) -> RayCheck:
    """A :data:`RayCheck` from a :class:`~pso_mission.model.world.World` (its ``segments_blocked``).

    The obstacles as they are, without the planning clearance: this is about the radio
    path, not about flying safely.
    """
    # Buildings only: the terrain's floor and cells are flight-safety bounds, not radio obstacles.
    bare = world.without_terrain().with_clearance(Clearance())

    def check(uav_enu: np.ndarray, user_enu: np.ndarray) -> np.ndarray:
        starts = np.broadcast_to(np.asarray(user_enu, dtype=float), np.shape(uav_enu))
        return np.asarray(bare.segments_blocked(starts, np.asarray(uav_enu, dtype=float)), dtype=bool)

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
    held is :func:`~pso_mission.vehicle.service.held_share` over the whole flight (each
    sample holds until the next one). Time to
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
    total_s = float(t[-1] - t[0])
    fraction = held_share(t, met, float(t[0]), float(t[-1])) if total_s > 0 else float(met[-1])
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


# -- the CSV file: writer and reader ---------------------------------------------


def write_csv(path, rows: Iterable[LogRow], *, requirement: Requirement | None = None,
              rate_b_mbps: float | None = None, serving_margin_m: float | None = None,
              ground_model: str | None = None, hold_s: tuple[float, float] | None = None,
              extra_columns: Mapping[str, Sequence[float]] | None = None, clock: str | None = None) -> None:
    """Write rows as CSV, atomically (``-``: stdout): ``# key: value`` headers, then the :class:`LogRow` columns
    (then ``extra_columns``, one value per row each: e.g. every user's rate on a tour, :mod:`pso_mission.multi`).

    The headers are what :func:`read_csv` needs to judge and draw the rows again:
    ``requirement`` (``min_plos=0.75``), ``rate_b_mbps`` (for a rate-fraction
    requirement), ``serving_margin_m``, and the hold ``fly`` measured (``hold_start_s``,
    ``hold_end_s``, on the rows' clock), and which clock that is (``clock``: ``vehicle`` or ``arrival``).
    """
    buffer = io.StringIO()
    hold_start_s, hold_end_s = (None, None) if hold_s is None else (float(hold_s[0]), float(hold_s[1]))
    headers = {"requirement": requirement, "rate_b_mbps": rate_b_mbps, "serving_margin_m": serving_margin_m,
               "ground_model": ground_model, "hold_start_s": hold_start_s, "hold_end_s": hold_end_s,
               "clock": clock}
    for key, value in headers.items():
        if value is not None:
            buffer.write(f"# {key}: {value!r}\n" if isinstance(value, float) else f"# {key}: {value}\n")
    names = [f.name for f in fields(LogRow)]
    extra = dict(extra_columns or {})
    clash = sorted(set(extra) & set(names))
    if clash:
        raise InputError(f"extra log column {clash[0]!r} is a standard column: rename it")
    writer = csv.DictWriter(buffer, fieldnames=names + list(extra), lineterminator="\n")
    writer.writeheader()
    for index, row in enumerate(rows):
        values = asdict(row)
        values["ray_blocked"] = "" if values["ray_blocked"] is None else int(values["ray_blocked"])
        values["requirement_met"] = int(values["requirement_met"])
        values.update({name: float(column[index]) for name, column in extra.items()})
        writer.writerow(values)
    atomic_write_text(path, buffer.getvalue())


@dataclass(frozen=True)
class FlightLog:
    """A telemetry log read back: one array ``(n,)`` per CSV column, in time order.

    requirement, rate_b_mbps, serving_margin_m: from the file's headers (None when absent);
    hold_s: (start, end) of the hold ``fly`` measured (None: no hold, or an older log).
    """

    columns: Mapping[str, np.ndarray]
    requirement: Requirement | None = None
    rate_b_mbps: float | None = None
    serving_margin_m: float | None = None
    source: str = ""
    hold_s: tuple[float, float] | None = None

    def requirement_share(self) -> tuple[float, str] | None:
        """The share of time the requirement held, and over what: ``"the hold"`` when the log
        records one, else ``"the flight"``; time-weighted (:func:`~pso_mission.vehicle.service.held_share`,
        the figure ``fly`` reports). None without a ``requirement_met`` column."""
        if "requirement_met" not in self.columns or len(self) == 0 or self.requirement is None:
            return None  # without the requirement's header the column says nothing (never met)
        t = self.columns["time_s"]
        met = np.nan_to_num(self.columns["requirement_met"]) > 0.5
        if self.hold_s is not None:
            return held_share(t, met, *self.hold_s), "the hold"
        if t[-1] > t[0]:
            return held_share(t, met, float(t[0]), float(t[-1])), "the flight"
        return float(met[-1]), "the flight"

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(self.columns["time_s"])


def _header_number(path, headers: Mapping[str, str], key: str) -> float | None:
    if key not in headers:
        return None
    try:
        value = float(headers[key])
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise FileFormatError(f"flight log {path}: '# {key}:' header {headers[key]!r} is not a number")
    return value


def read_csv(path: str | Path) -> FlightLog:
    """Read a flight log written by :func:`write_csv`; extra columns are kept.

    Lines starting with ``#`` are comments; ``# key: value`` ones are headers. Missing
    required columns (see :data:`FLIGHT_COLUMNS`) raise a FileFormatError naming them.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"flight log {path} does not exist: check the path") from None
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"flight log {path} is not UTF-8 text: {exc.reason}") from exc
    except OSError as exc:
        raise InputError(f"cannot read flight log {path}: {exc.strerror}") from exc
    headers: dict[str, str] = {}
    body: list[str] = []
    body_line_nos: list[int] = []  # the file's line number of each body line
    for line_no, line in enumerate(text.splitlines(), start=1):
        if line.lstrip().startswith("#"):
            key, sep, value = line.lstrip()[1:].partition(":")
            if sep:
                headers[key.strip().lower()] = value.strip()
        elif line.strip():
            body.append(line)
            body_line_nos.append(line_no)
    try:
        rows = list(csv.reader(body))
    except csv.Error as exc:
        raise FileFormatError(f"flight log {path} is not valid CSV: {exc}") from exc
    if not rows:
        raise FileFormatError(f"flight log {path} has no header row: expected columns {', '.join(FLIGHT_COLUMNS)}")
    names = [name.strip() for name in rows[0]]
    missing = [name for name in FLIGHT_COLUMNS if name not in names]
    if missing:
        raise FileFormatError(f"flight log {path} lacks column(s) {', '.join(missing)}")
    if len(rows) < 2:
        raise FileFormatError(f"flight log {path} has no data rows")
    if len(rows) != len(body_line_nos):
        raise FileFormatError(f"flight log {path} has a quoted field across lines: each row is one line")
    for line_no, row in zip(body_line_nos[1:], rows[1:]):
        if len(row) != len(names):
            # A log cut short (a crash, a full disk, a copy stopped early) ends in a partial row.
            raise FileFormatError(f"flight log {path}: line {line_no} has {len(row)} of the header's {len(names)} "
                                  "columns: the file is cut short or damaged; use the whole log")
    columns: dict[str, np.ndarray] = {}
    for index, name in enumerate(names):
        values = []
        for line_no, row in enumerate(rows[1:], start=2):
            cell = row[index].strip() if index < len(row) else ""
            try:
                values.append(float(cell) if cell else math.nan)
            except ValueError:
                if name in FLIGHT_COLUMNS:
                    raise FileFormatError(f"flight log {path}: data row {line_no - 1}, column {name}: {cell!r} is not a number") from None
                values = None  # a text column we do not use
                break
        if values is not None:
            columns[name] = np.asarray(values, dtype=float)
    order = np.argsort(columns["time_s"], kind="stable")
    columns = {name: values[order] for name, values in columns.items()}
    requirement = None
    if "requirement" in headers:
        try:
            requirement = Requirement.parse(headers["requirement"])
        except InputError as exc:
            raise FileFormatError(f"flight log {path}: '# requirement:' header: {exc}") from None
    hold_start_s, hold_end_s = _header_number(path, headers, "hold_start_s"), _header_number(path, headers, "hold_end_s")
    hold_s = None
    if hold_start_s is not None and hold_end_s is not None:
        if not hold_end_s > hold_start_s:
            raise FileFormatError(f"flight log {path}: the hold ends ({hold_end_s:g} s) before it starts ({hold_start_s:g} s)")
        hold_s = (hold_start_s, hold_end_s)
    return FlightLog(
        columns, requirement, _header_number(path, headers, "rate_b_mbps"),
        _header_number(path, headers, "serving_margin_m"), str(path), hold_s,
    )
