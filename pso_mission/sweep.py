"""Sweeps: plan for a grid of user locations with several planners (the paper's Figs 7–8).

A sweep is a list of :class:`SweepJob` (user location × seed × planner), run in a
process pool across the machine's cores (or on a Dask cluster), giving one row per
job. Determinism: each (user location, seed index) gets its own seed, spawned from
the root seed with :meth:`numpy.random.SeedSequence.spawn`, so the rows are identical
whatever the number of workers or the order in which jobs finish. All planners at one
(location, seed index) share that seed: a paired comparison.

A user location inside an obstacle (or outside the area) is not planned and says so
(status ``user_inside_obstacle``, ``user_outside_area``: distinct from ``infeasible``,
no path), and a location
where planning fails is recorded with the error message, without stopping the sweep.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import math
import multiprocessing
import os
from dataclasses import dataclass, replace
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from .atomic import atomic_write_text
from .errors import FileFormatError, InfeasibleError, InputError, PsoMissionError
from .planners import DEFAULT_PLANNER, plan, planner_names
from .planning.scenario import Scenario
from .model.world import Clearance

__all__ = [
    "STATUS_TEXT",
    "SweepJob",
    "CSV_COLUMNS",
    "MAX_JOBS",
    "parse_grid",
    "default_grid",
    "default_planners",
    "make_jobs",
    "run_job",
    "run_sweep",
    "rows_to_csv",
    "read_rows_csv",
    "available_workers",
]

#: A sweep larger than this is almost certainly a typo in ``--grid``.
MAX_JOBS = 100_000

#: What each ``status`` of a row means, in the words the summary, the CSV reader and the figure use.
STATUS_TEXT = {
    "ok": "ok",
    "infeasible": "no path",
    "user_inside_obstacle": "user inside obstacle",
    "user_outside_area": "user outside the area",
    "invalid": "invalid problem",
}

#: Row keys, in CSV column order. ``status`` is one of :data:`STATUS_TEXT`.
CSV_COLUMNS = (
    "scenario",
    "planner",
    "user_x_m",
    "user_y_m",
    "user_z_m",
    "seed_index",
    "seed",
    "status",
    "message",
    "distance_m",
    "energy_j",
    "time_s",
    "rate_mbps",
    "rate_fraction",
    "plos",
    "endpoint_x_m",
    "endpoint_y_m",
    "endpoint_z_m",
    "n_waypoints",
    "planning_time_s",
)
_NUMERIC = {c for c in CSV_COLUMNS if c not in ("scenario", "planner", "status", "message")}


@dataclass(frozen=True)
class SweepJob:
    """One planning run of a sweep.

    index: position in the sweep (rows come back in this order);
    user_enu: where the user stands, local metres; seed: the planner's seed.
    """

    index: int
    user_enu: tuple[float, float, float]
    planner: str
    seed_index: int
    seed: int


def _axis(text: str, what: str) -> np.ndarray:
    parts = text.split(":")
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        numbers = []
    if len(parts) == 1 and numbers and math.isfinite(numbers[0]):
        return np.array(numbers)
    if len(numbers) != 3 or not all(math.isfinite(v) for v in numbers) or numbers[2] != int(numbers[2]) or numbers[2] < 1:
        raise InputError(f"--grid {what} range {text!r} is not MIN:MAX:N (N >= 1 points) or a single number")
    low, high, n = numbers[0], numbers[1], int(numbers[2])
    if n > 1 and not low < high:
        raise InputError(f"--grid {what} range {text!r} needs MIN < MAX")
    return np.linspace(low, high, n)


def parse_grid(text: str) -> np.ndarray:
    """``"XMIN:XMAX:NX,YMIN:YMAX:NY"`` (local metres) to user positions ``(NX*NY, 2)``.

    Either axis may be a single number. Points run x-fastest within each row of y.

    >>> parse_grid("1500:1900:3,1950").tolist()
    [[1500.0, 1950.0], [1700.0, 1950.0], [1900.0, 1950.0]]
    """
    axes = str(text).split(",")
    if len(axes) != 2:
        raise InputError(f"--grid {text!r} is not XMIN:XMAX:NX,YMIN:YMAX:NY, e.g. 1500:1950:4,1500:1950:4")
    xs, ys = _axis(axes[0].strip(), "x"), _axis(axes[1].strip(), "y")
    if len(xs) * len(ys) > MAX_JOBS:
        raise InputError(f"--grid {text!r} has {len(xs) * len(ys)} points, more than {MAX_JOBS}: use fewer")
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def default_grid(scenario: Scenario, n: int = 3) -> np.ndarray:
    """A small ``n × n`` grid in the north-east quadrant of the area, where the paper's users stand.

    For the paper's 2 km map: x, y in {1500, 1725, 1950}; without an area, a 900 m
    square ending 50 m beyond the scenario's own user.
    """
    if scenario.problem.world.area_m is not None:
        (x0, x1), (y0, y1) = scenario.problem.world.area_m
        xs = np.linspace(x0 + 0.75 * (x1 - x0), x1 - 0.025 * (x1 - x0), n)
        ys = np.linspace(y0 + 0.75 * (y1 - y0), y1 - 0.025 * (y1 - y0), n)
    else:
        ux, uy = scenario.problem.user_enu[0], scenario.problem.user_enu[1]
        xs, ys = np.linspace(ux - 450, ux + 50, n), np.linspace(uy - 450, uy + 50, n)
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def default_planners() -> list[str]:
    """The paper's planner and the default one."""
    return ["paper", DEFAULT_PLANNER]


def make_jobs(
    scenario: Scenario,
    users_xy: np.ndarray,
    planners: Sequence[str],
    *,
    n_seeds: int = 1,
    root_seed: int = 0,
) -> list[SweepJob]:
    """Jobs for every user location × seed index × planner, with spawned seeds.

    users_xy: ``(n, 2)`` local metres; the user keeps the scenario's z.
    """
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    if n_seeds < 1:
        raise InputError(f"--seeds {n_seeds} must be at least 1")
    known = planner_names()
    unknown = [p for p in planners if p not in known]
    if unknown or not planners:
        raise InputError(f"unknown planner(s) {', '.join(unknown) or '(none)'}: use a comma list of {', '.join(known)}")
    total = len(users) * n_seeds * len(planners)
    if total > MAX_JOBS:
        raise InputError(f"the sweep has {total} runs, more than {MAX_JOBS}: use a smaller grid or fewer seeds")
    children = np.random.SeedSequence(root_seed).spawn(len(users) * n_seeds)
    jobs = []
    z = float(scenario.problem.user_enu[2])
    for i, (x, y) in enumerate(users):
        for k in range(n_seeds):
            seed = int(children[i * n_seeds + k].generate_state(1, dtype=np.uint32)[0])
            for name in planners:
                jobs.append(SweepJob(len(jobs), (float(x), float(y), z), name, k, seed))
    return jobs


def _row(scenario: Scenario, job: SweepJob, status: str, message: str, **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = {c: math.nan for c in CSV_COLUMNS}
    row.update(
        scenario=scenario.name,
        planner=job.planner,
        user_x_m=job.user_enu[0],
        user_y_m=job.user_enu[1],
        user_z_m=job.user_enu[2],
        seed_index=job.seed_index,
        seed=job.seed,
        status=status,
        message=message,
    )
    row.update(values)
    return row


def run_job(scenario: Scenario, job: SweepJob) -> dict[str, Any]:
    """Plan one job; failures become a row with ``status`` and ``message``, not an exception."""
    user = np.asarray(job.user_enu, dtype=float)
    # The clearance is the UAV's margin: a user may stand right next to a building.
    world = scenario.problem.world.with_clearance(Clearance())
    if world.points_blocked(user)[0]:
        hits = world.blocking_obstacles(user)
        return _row(scenario, job, "user_inside_obstacle", f"the user stands inside obstacle(s) {hits}: not planned")
    if not world.points_in_area(user)[0]:
        return _row(scenario, job, "user_outside_area", "the user stands outside the planning area: not planned")
    problem = replace(scenario.problem, user_enu=tuple(job.user_enu))
    try:
        result = plan(problem, job.planner, rng=job.seed)
    except InfeasibleError as exc:
        return _row(scenario, job, "infeasible", str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    except PsoMissionError as exc:
        return _row(scenario, job, "invalid", str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    metrics = result.metrics(problem)
    end = result.path_enu[-1]
    link = problem.link(end)
    return _row(
        scenario,
        job,
        "ok",
        result.message,
        distance_m=metrics.distance_m,
        energy_j=metrics.energy_j,
        time_s=metrics.time_s,
        rate_mbps=float(link.rate_mbps[0]),
        rate_fraction=float(link.rate_fraction[0]),
        plos=float(link.plos[0]),
        endpoint_x_m=float(end[0]),
        endpoint_y_m=float(end[1]),
        endpoint_z_m=float(end[2]),
        n_waypoints=len(result.path_enu),
        planning_time_s=result.planning_time_s,
    )


# -- executors -------------------------------------------------------------------------

_WORKER_SCENARIO: Scenario | None = None


def _init_worker(scenario: Scenario) -> None:
    global _WORKER_SCENARIO
    _WORKER_SCENARIO = scenario


def _worker_job(job: SweepJob) -> dict[str, Any]:
    assert _WORKER_SCENARIO is not None
    return run_job(_WORKER_SCENARIO, job)


def available_workers() -> int:
    """The cores this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not on Linux
        return max(os.cpu_count() or 1, 1)


def run_sweep(
    scenario: Scenario,
    jobs: Sequence[SweepJob],
    *,
    workers: int | None = None,
    dask_address: str | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every job; rows come back in job order whatever the executor.

    workers: processes (None: every core; 1: in this process). dask_address: a Dask
    scheduler (``tcp://host:8786``) instead of the local pool. ``on_done`` is called
    with each row as it finishes (for a progress bar).
    """
    if dask_address:
        rows = _run_dask(scenario, jobs, dask_address, on_done)
    else:
        n_workers = available_workers() if workers is None else int(workers)
        if n_workers < 1:
            raise InputError(f"--jobs {workers} must be at least 1")
        n_workers = min(n_workers, max(len(jobs), 1))
        rows = _run_local(scenario, jobs, n_workers, on_done)
    return [_strip(r) for r in sorted(rows, key=lambda r: r["_index"])]


def _strip(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if k != "_index"}


def _tagged(job: SweepJob, row: dict[str, Any]) -> dict[str, Any]:
    return {**row, "_index": job.index}


def _run_local(scenario, jobs, n_workers, on_done) -> list[dict[str, Any]]:
    rows = []
    if n_workers == 1:
        for job in jobs:
            row = _tagged(job, run_job(scenario, job))
            rows.append(row)
            if on_done:
                on_done(row)
        return rows
    # "spawn": a clean interpreter per worker, safe in threaded parents and the same on every OS.
    context = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(n_workers, mp_context=context, initializer=_init_worker, initargs=(scenario,)) as pool:
        futures = {pool.submit(_worker_job, job): job for job in jobs}
        try:
            for future in cf.as_completed(futures):
                row = _tagged(futures[future], future.result())
                rows.append(row)
                if on_done:
                    on_done(row)
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return rows


def _run_dask(scenario, jobs, address, on_done) -> list[dict[str, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise InputError('--dask needs the Dask extra: pip install "pso-mission[dask]"') from exc
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address}: {exc}; check the address (tcp://HOST:PORT)") from exc
    rows = []
    try:
        remote_scenario = client.scatter(scenario, broadcast=True)
        futures = client.map(run_job, [remote_scenario] * len(jobs), list(jobs), pure=False)
        by_key = {f.key: job for f, job in zip(futures, jobs)}
        for future in as_completed(futures):
            row = _tagged(by_key[future.key], future.result())
            rows.append(row)
            if on_done:
                on_done(row)
    finally:
        client.close()
    return rows


# -- CSV -------------------------------------------------------------------------------


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def rows_to_csv(path, rows: Iterable[dict[str, Any]]) -> None:
    """Write sweep rows as CSV (empty cells for missing numbers), atomically."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for row in rows:
        writer.writerow([_cell(row.get(c, "")) for c in CSV_COLUMNS])
    atomic_write_text(path, buffer.getvalue())


def read_rows_csv(path) -> list[dict[str, Any]]:
    """Read a sweep CSV back (numbers as floats, empty cells as NaN)."""
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(line for line in handle if not line.startswith("#"))
            missing = [c for c in ("planner", "user_x_m", "user_y_m", "status") if c not in (reader.fieldnames or [])]
            if missing:
                raise FileFormatError(f"sweep CSV {path} lacks column(s) {', '.join(missing)}")
            rows = []
            for line_no, raw in enumerate(reader, start=2):
                row: dict[str, Any] = dict(raw)
                for key in _NUMERIC & set(raw):
                    cell = (raw[key] or "").strip()
                    try:
                        row[key] = float(cell) if cell else math.nan
                    except ValueError:
                        raise FileFormatError(f"sweep CSV {path} line {line_no}: {key} {cell!r} is not a number") from None
                rows.append(row)
    except OSError as exc:
        raise InputError(f"cannot read sweep CSV {path}: {exc.strerror}") from exc
    if not rows:
        raise FileFormatError(f"sweep CSV {path} has no rows")
    return rows
