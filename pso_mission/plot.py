"""Figures: the plan (from a report), the flight (from a telemetry CSV) and sweeps.

Everything here draws on a bare :class:`matplotlib.figure.Figure` (the Agg canvas),
never through ``pyplot``: no GUI backend, no global figure state, so it runs headless
and in worker processes. matplotlib is imported lazily (``pip install
"pso-mission[plot]"``): the rest of the package does not need it.

The figures draw what the plan contract says (a :class:`~pso_mission.report.Report`'s
``plan``) and what a flight log holds; the files are read by their own modules,
beside their writers (:func:`pso_mission.report.read_report`,
:func:`pso_mission.vehicle.flightlog.read_csv`, :func:`pso_mission.sweep.read_rows_csv`).
:func:`path_link_profile` needs only numpy, so it is testable without matplotlib.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .model import channel as ch
from .atomic import atomic_write_bytes
from .planning.contract import PlanProblem
from .model.endpoint import Requirement, RequirementKind, ServingRegion
from .errors import FileFormatError, InputError
from .vehicle.flightlog import FlightLog
from .report import Report
from .model.world import Cylinder, Prism, World

__all__ = [
    "FIGURE_FORMATS",
    "PathProfile",
    "path_link_profile",
    "report_figure",
    "flight_figure",
    "sweep_figure",
    "save_figure",
    "require_matplotlib",
    "densify",
]

#: Output formats by file suffix.
FIGURE_FORMATS = ("png", "svg", "pdf")

# One colour per role, used in every figure.
COLOR_PATH = "#1f5fbf"
COLOR_PLANNER_PATH = "#7f7f7f"
COLOR_REGION = "#2ca02c"
COLOR_REQUIREMENT = "#d62728"
COLOR_B = "#9467bd"
COLOR_BLOCKED = "#ff7f0e"


def require_matplotlib():
    """Import matplotlib (Agg canvas) or raise a clear InputError telling how to install it."""
    try:
        import matplotlib
        from matplotlib.figure import Figure  # noqa: F401
    except ImportError as exc:
        raise InputError('plotting needs matplotlib: pip install "pso-mission[plot]"') from exc
    return matplotlib


# -- what a figure draws, from the plan contract ------------------------------------


def _view(report: Report) -> dict[str, Any]:
    """The points, path and region of a report's plan that the figures draw (all from ``report.plan``)."""
    plan = report.plan
    problem = plan.problem
    region = problem.service_region
    path = plan.path_enu
    metrics = problem.metrics(path)
    link = problem.link(path[-1])
    return {
        "scenario": report.scenario,
        "planner": plan.result.planner,
        "seed": plan.result.seed,
        "origin": problem.origin,
        "start_enu": problem.start,
        "user_enu": problem.user,
        "point_b_enu": region.point_b,
        "endpoint_enu": path[-1],
        "path_enu": path,
        "planner_path_enu": np.asarray(plan.result.path_enu, dtype=float),
        "serving_radius_m": region.radius_at(problem.altitude_m),
        "altitude_m": problem.altitude_m,
        "clearance_m": problem.world.clearance.horizontal_m,
        "area_m": problem.world.area_m,
        "obstacles": problem.world.obstacles,
        "region": region,
        "distance_m": metrics.distance_m,
        "energy_j": metrics.energy_j,
        "time_s": metrics.time_s,
        "plos_endpoint": float(link.plos[0]),
        "rate_mbps_endpoint": float(link.rate_mbps[0]),
    }


# -- computations --------------------------------------------------------------------


@dataclass(frozen=True)
class PathProfile:
    """The link along a path sampled every few metres.

    s_m: (n,) distance flown from the start (3D arc length); points_enu: (n, 3);
    plos, rate_mbps, rate_fraction: (n,); meets: (n,) bool, the requirement is met;
    vertex_s_m: (k,) arc length at each waypoint of the path.
    """

    s_m: np.ndarray
    points_enu: np.ndarray
    plos: np.ndarray
    rate_mbps: np.ndarray
    rate_fraction: np.ndarray
    meets: np.ndarray
    vertex_s_m: np.ndarray


def densify(path_enu: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``spacing_m`` or closer along a polyline ``(k, 3)``, waypoints included.

    Returns (points (n, 3), arc length (n,), arc length at the waypoints (k,)).
    """
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    vertex_s = np.concatenate([[0.0], np.cumsum(seg)])
    if len(path) == 1:
        return path.copy(), vertex_s, vertex_s
    pieces, s_pieces = [], []
    for i, length in enumerate(seg):
        n = max(int(math.ceil(length / spacing_m)), 1)
        t = np.arange(n) / n
        pieces.append(path[i] + t[:, None] * (path[i + 1] - path[i]))
        s_pieces.append(vertex_s[i] + t * length)
    pieces.append(path[-1:])
    s_pieces.append(vertex_s[-1:])
    return np.concatenate(pieces), np.concatenate(s_pieces), vertex_s


def path_link_profile(problem: PlanProblem, path_enu: np.ndarray, spacing_m: float = 5.0) -> PathProfile:
    """P_LoS, rate and the requirement (the problem's service region) along ``path_enu`` (k, 3)."""
    region = problem.service_region
    points, s_m, vertex_s = densify(np.asarray(path_enu, dtype=float), spacing_m)
    link = ch.link_quality(points, region.user, region.channel, region.reference_alt_m)
    return PathProfile(s_m, points, link.plos, link.rate_mbps, link.rate_fraction, region.satisfied(points), vertex_s)


def obstacle_height_under(obstacles: Sequence[Cylinder | Prism], points_enu: np.ndarray) -> np.ndarray:
    """The highest obstacle top (base + height) whose footprint contains each point's (x, y), 0 if none:
    ``(n, 3) -> (n,)``."""
    points = np.asarray(points_enu, dtype=float).reshape(-1, 3)
    # Below every base: inside a footprint is then blocked whatever the obstacle stands on.
    ground = np.column_stack([points[:, :2], np.full(len(points), -1e9)])
    heights = np.zeros(len(points))
    for obstacle in obstacles:
        if obstacle.height_m <= 0:
            continue
        inside = World((obstacle,)).points_blocked(ground)
        heights = np.where(inside, np.maximum(heights, obstacle.base_m + obstacle.height_m), heights)
    return heights


def _requirement_lines(region: ServingRegion) -> tuple[float | None, float | None, str]:
    """(P_LoS line, rate line in Mbit/s, label) for a requirement."""
    req = region.requirement
    label = f"requirement: {req.describe()}"
    if req.kind is RequirementKind.MIN_PLOS:
        return req.value, None, label
    if req.kind is RequirementKind.MIN_RATE_FRACTION:
        return None, req.value * region.rate_b_mbps, label
    return None, req.value, label


# -- drawing helpers -------------------------------------------------------------------


def _new_figure(width_in: float, height_in: float):
    require_matplotlib()
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained")


def _height_colormap():
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    # Greys without the white end, so that a low obstacle still shows on white paper.
    return ListedColormap(colormaps["Greys"](np.linspace(0.25, 0.85, 256)), name="obstacle_heights")


def _extent_m(obstacle: Cylinder | Prism) -> float:
    """The smaller side of an obstacle's bounding box (is there room for a label?)."""
    if isinstance(obstacle, Cylinder):
        return 2 * obstacle.radius_m
    vertices = np.asarray(obstacle.vertices_m, dtype=float)
    return float(np.min(vertices.max(axis=0) - vertices.min(axis=0)))


def _draw_obstacles_top(ax, obstacles, clearance_m: float, *, label_heights: bool = True):
    """Footprints shaded by height (plus dashed clearance outlines); returns the ScalarMappable."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.patches import Circle, Polygon

    cmap = _height_colormap()
    top = max((o.height_m for o in obstacles), default=1.0) or 1.0
    norm = Normalize(0.0, top)
    for obstacle in obstacles:
        color = cmap(norm(obstacle.height_m))
        if isinstance(obstacle, Cylinder):
            patch = Circle(obstacle.center_m, obstacle.radius_m, facecolor=color, edgecolor="black", linewidth=0.6)
            centre = obstacle.center_m
        else:
            patch = Polygon(np.asarray(obstacle.vertices_m), closed=True, facecolor=color, edgecolor="black", linewidth=0.6)
            centre = np.asarray(obstacle.vertices_m).mean(axis=0)
        ax.add_patch(patch)
        if clearance_m > 0:
            from shapely.geometry import Point, Polygon as ShapelyPolygon

            shape = Point(obstacle.center_m).buffer(obstacle.radius_m) if isinstance(obstacle, Cylinder) else ShapelyPolygon(obstacle.vertices_m)
            xs, ys = shape.buffer(clearance_m).exterior.xy
            ax.plot(xs, ys, color="black", linewidth=0.6, linestyle=":")
        if label_heights and len(obstacles) <= 40 and _extent_m(obstacle) >= 80:
            ax.annotate(
                f"{obstacle.height_m:.0f}", centre, ha="center", va="center", fontsize=7,
                color="white" if norm(obstacle.height_m) > 0.55 else "black",
            )
    return ScalarMappable(norm=norm, cmap=cmap)


def _mark(ax, xy, letter: str, marker: str, color: str, label: str, *, size: float = 90, offset=(6, 6)):
    ax.scatter(xy[0], xy[1], s=size, marker=marker, color=color, edgecolor="black", linewidth=0.8, zorder=6, label=label)
    ax.annotate(letter, (xy[0], xy[1]), xytext=offset, textcoords="offset points", fontsize=11, fontweight="bold",
                ha="left" if offset[0] >= 0 else "right", va="bottom" if offset[1] >= 0 else "top", zorder=7)


def _draw_plan_top(ax, report: Mapping[str, Any], obstacles, *, with_path: bool = True, with_colorbar: bool = True):
    """The top view of a plan: obstacles, serving region, S, U, B, D and the path."""
    from matplotlib.patches import Circle

    mappable = _draw_obstacles_top(ax, obstacles, report["clearance_m"])
    b = np.asarray(report["point_b_enu"], dtype=float)
    radius = float(report["serving_radius_m"])
    if radius >= 0:
        ax.add_patch(
            Circle(b[:2], max(radius, 1.0), facecolor=COLOR_REGION, alpha=0.18, edgecolor=COLOR_REGION, linewidth=1.5,
                   label=f"serving region (r = {radius:.0f} m at {float(report['altitude_m']):.0f} m)")
        )
    path = np.asarray(report["path_enu"], dtype=float)
    planner_path = np.asarray(report["planner_path_enu"], dtype=float)
    if with_path:
        if planner_path.shape != path.shape or not np.allclose(planner_path, path):
            ax.plot(planner_path[:, 0], planner_path[:, 1], color=COLOR_PLANNER_PATH, linestyle="--", linewidth=1.0,
                    label="planner's path")
        ax.plot(path[:, 0], path[:, 1], color=COLOR_PATH, linewidth=2.0, marker="o", markersize=3.5,
                label=f"path ({len(path)} waypoints)")
    _mark(ax, report["start_enu"], "S", "^", "#ffdd57", "start S")
    _mark(ax, report["user_enu"], "U", "v", COLOR_REQUIREMENT, "user U (B is above it)", size=70, offset=(-6, -6))
    _mark(ax, b, "B", "*", COLOR_B, "B", size=160)
    if with_path:
        _mark(ax, report["endpoint_enu"], "D", "s", COLOR_REGION, "endpoint D", size=70)
    (x0, x1), (y0, y1) = _plan_extent(report, obstacles)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.grid(True, linewidth=0.3, alpha=0.6)
    if with_colorbar and obstacles:
        ax.figure.colorbar(mappable, ax=ax, shrink=0.6, pad=0.02, label="obstacle height (m)")
    return mappable


def _plan_extent(report: Mapping[str, Any], obstacles) -> tuple[tuple[float, float], tuple[float, float]]:
    """The planning area, or the box around the path, the points and the obstacles (5 % margin)."""
    area = report["area_m"]
    if area:
        return (float(area[0][0]), float(area[0][1])), (float(area[1][0]), float(area[1][1]))
    xy = [np.asarray(report["path_enu"], dtype=float)[:, :2]]
    for key in ("start_enu", "user_enu", "point_b_enu"):
        xy.append(np.asarray(report[key], dtype=float)[None, :2])
    radius = max(float(report["serving_radius_m"]), 0.0)
    b = np.asarray(report["point_b_enu"], dtype=float)[:2]
    xy.append(np.array([b - radius, b + radius]))
    if obstacles:
        bounds = World(tuple(obstacles)).bounds_xy
        xy.append(bounds[:, :2])
        xy.append(bounds[:, 2:])
    points = np.concatenate(xy)
    low, high = points.min(axis=0), points.max(axis=0)
    pad = 0.05 * max(float(np.max(high - low)), 1.0)
    return (low[0] - pad, high[0] + pad), (low[1] - pad, high[1] + pad)


def _prism_faces(vertices: np.ndarray, height_m: float) -> list[np.ndarray]:
    bottom = np.column_stack([vertices, np.zeros(len(vertices))])
    top = np.column_stack([vertices, np.full(len(vertices), height_m)])
    sides = [np.array([bottom[i], bottom[i - 1], top[i - 1], top[i]]) for i in range(len(vertices))]
    return [top] + sides


def _draw_3d(ax, report: Mapping[str, Any], obstacles, max_obstacles: int = 300):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    cmap = _height_colormap()
    top = max((o.height_m for o in obstacles), default=1.0) or 1.0
    path = np.asarray(report["path_enu"], dtype=float)
    # With very many obstacles draw those nearest the path: the rest is clutter.
    if len(obstacles) > max_obstacles:
        centres = np.array([o.center_m if isinstance(o, Cylinder) else np.mean(o.vertices_m, axis=0) for o in obstacles])
        dist = np.min(np.linalg.norm(centres[:, None, :] - path[None, :, :2], axis=2), axis=1)
        obstacles = [obstacles[i] for i in np.argsort(dist)[:max_obstacles]]
    faces, colors = [], []
    for obstacle in obstacles:
        if isinstance(obstacle, Cylinder):
            angle = np.linspace(0, 2 * np.pi, 25)[:-1]
            vertices = np.column_stack([obstacle.center_m[0] + obstacle.radius_m * np.cos(angle),
                                        obstacle.center_m[1] + obstacle.radius_m * np.sin(angle)])
        else:
            vertices = np.asarray(obstacle.vertices_m, dtype=float)
        new = _prism_faces(vertices, obstacle.height_m)
        faces.extend(new)
        colors.extend([cmap(obstacle.height_m / top)] * len(new))
    if faces:
        # autolim=False: matplotlib's 3D autoscaling overflows on collections; limits are set below.
        ax.add_collection3d(
            Poly3DCollection(faces, facecolors=colors, edgecolors=(0, 0, 0, 0.25), linewidths=0.3, alpha=0.45),
            autolim=False,
        )
    b = np.asarray(report["point_b_enu"], dtype=float)
    radius = float(report["serving_radius_m"])
    if radius > 0:
        angle = np.linspace(0, 2 * np.pi, 73)
        ax.plot(b[0] + radius * np.cos(angle), b[1] + radius * np.sin(angle), np.full_like(angle, b[2]),
                color=COLOR_REGION, linewidth=1.5, label="serving region edge")
    ax.plot(path[:, 0], path[:, 1], path[:, 2], color=COLOR_PATH, linewidth=2.0, marker="o", markersize=2.5, label="path")
    user = np.asarray(report["user_enu"], dtype=float)
    ax.plot([user[0], b[0]], [user[1], b[1]], [user[2], b[2]], color=COLOR_B, linestyle=":", linewidth=1.0)
    for point, marker, color, label in (
        (report["start_enu"], "^", "#ffdd57", "S"),
        (user, "v", COLOR_REQUIREMENT, "U"),
        (b, "*", COLOR_B, "B"),
        (report["endpoint_enu"], "s", COLOR_REGION, "D"),
    ):
        ax.scatter(point[0], point[1], point[2], marker=marker, s=60, color=color, edgecolor="black", depthshade=False)
        ax.text(point[0], point[1], point[2] + 40, label, fontsize=10, fontweight="bold")
    (x0, x1), (y0, y1) = _plan_extent(report, obstacles)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    z_top = max(float(np.max(path[:, 2])), float(b[2]), top) * 1.05
    ax.set_zlim(0, z_top)
    ax.set_xlabel("x east (m)", labelpad=6)
    ax.set_ylabel("y north (m)", labelpad=6)
    ax.set_zlabel("z up (m)", labelpad=6)
    ax.view_init(elev=28, azim=-62)
    ax.tick_params(labelsize=7)


def _shade_runs(ax, x: np.ndarray, mask: np.ndarray, color: str, label: str, alpha: float = 0.15) -> None:
    """Shade the x-intervals where ``mask`` holds (one legend entry)."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    first = True
    for start, stop in zip(edges[::2], edges[1::2]):
        x0 = x[start]
        x1 = x[min(stop, len(x) - 1)]
        ax.axvspan(x0, x1, color=color, alpha=alpha, linewidth=0, label=label if first else None)
        first = False


def _profile_panel(ax, profile: PathProfile, values: np.ndarray, label: str, end_text: str,
                   requirement_level: float | None, requirement_label: str) -> None:
    """One quantity against distance flown, with where the requirement is met and its line."""
    _shade_runs(ax, profile.s_m, profile.meets, COLOR_REGION, "requirement met")
    ax.plot(profile.s_m, values, color=COLOR_PATH, linewidth=2, label=label)
    if requirement_level is not None:
        ax.axhline(requirement_level, color=COLOR_REQUIREMENT, linestyle="--", linewidth=1.2, label=requirement_label)
    ax.plot(profile.s_m[-1], values[-1], "s", color=COLOR_REGION, markeredgecolor="black", label=f"endpoint D: {end_text}")
    ax.set_xlabel("distance flown (m)")
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="lower right", fontsize=8)  # the link improves along the path: this corner is free


# -- figures ---------------------------------------------------------------------------


def report_figure(source: Report, *, spacing_m: float = 5.0):
    """The plan: top view, 3D view, altitude profile, and P_LoS and rate along the path."""
    report = _view(source)
    obstacles = report["obstacles"]
    region = report["region"]
    profile = path_link_profile(source.plan.problem, report["path_enu"], spacing_m)
    plos_line, rate_line, req_label = _requirement_lines(region)

    fig = _new_figure(17, 9.5)
    fig.get_layout_engine().set(wspace=0.06)
    grid = fig.add_gridspec(2, 3, width_ratios=[1.3, 1, 1])
    title = report["scenario"] or "plan"
    fig.suptitle(
        f"{title}: planner {report['planner']}, seed {report['seed']} — "
        f"{report['distance_m']:.0f} m, {report['energy_j']:.0f} J, "
        f"{report['time_s']:.1f} s; endpoint P_LoS {report['plos_endpoint']:.3f}, "
        f"{report['rate_mbps_endpoint']:.2f} Mbit/s",
        fontsize=13,
    )

    ax_top = fig.add_subplot(grid[:, 0])
    _draw_plan_top(ax_top, report, obstacles)
    ax_top.set_title("top view")
    ax_top.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize=8, framealpha=0.9)

    ax3d = fig.add_subplot(grid[0, 1], projection="3d")
    _draw_3d(ax3d, report, obstacles)
    ax3d.set_title("3D view")

    ax_alt = fig.add_subplot(grid[0, 2])
    world = source.plan.problem.world
    ground = world.ground_m(profile.points_enu)  # 0 without a DEM (flat at home's altitude)
    tops = obstacle_height_under(obstacles, profile.points_enu)
    inside = tops > 0
    under = np.where(inside, np.maximum(tops, ground), ground)
    floor = min(float(np.min(ground, initial=0.0)), 0.0)
    if world.terrain is not None:
        floor -= 0.05 * max(float(np.ptp(ground)), 1.0)
        ax_alt.fill_between(profile.s_m, floor, ground, color="#b5a27a", alpha=0.8,
                            label=f"terrain ({world.terrain.source})")
    ax_alt.fill_between(profile.s_m, ground, under, where=inside, color="0.55", alpha=0.7, step="mid",
                        label="obstacles under the path")
    ax_alt.plot(profile.s_m, profile.points_enu[:, 2], color=COLOR_PATH, linewidth=2, label="path altitude")
    ax_alt.plot(profile.vertex_s_m, np.asarray(report["path_enu"])[:, 2], "o", color=COLOR_PATH, markersize=3)
    ax_alt.axhline(float(report["altitude_m"]), color=COLOR_B, linestyle="--", linewidth=1,
                   label=f"serving altitude {float(report['altitude_m']):.0f} m")
    ax_alt.set_xlabel("distance flown (m)")
    ax_alt.set_ylabel("altitude z (m)")
    ax_alt.set_title("altitude profile")
    top = max(float(np.max(profile.points_enu[:, 2])), float(np.max(under, initial=0)))
    ax_alt.set_ylim(floor, top + 0.15 * (top - floor) + 1)
    ax_alt.grid(True, linewidth=0.3)
    ax_alt.legend(loc="lower right", fontsize=8)

    ax_plos = fig.add_subplot(grid[1, 1])
    _profile_panel(ax_plos, profile, profile.plos, "P_LoS", f"{profile.plos[-1]:.3f}", plos_line, req_label)
    ax_plos.set_ylabel("LoS probability P_LoS")
    ax_plos.set_ylim(0, 1.0)
    ax_plos.set_title("P_LoS along the path")

    ax_rate = fig.add_subplot(grid[1, 2])
    ax_rate.axhline(region.rate_b_mbps, color=COLOR_B, linestyle=":", linewidth=1.2, label=f"rate at B {region.rate_b_mbps:.2f} Mbit/s")
    _profile_panel(ax_rate, profile, profile.rate_mbps, "rate", f"{profile.rate_mbps[-1]:.2f} Mbit/s", rate_line, req_label)
    ax_rate.set_ylabel("downlink rate (Mbit/s)")
    ax_rate.set_title("rate along the path")
    return fig


def _flight_enu(log: FlightLog, report: Mapping[str, Any] | None) -> tuple[np.ndarray, str]:
    """Local east/north/up of the track: in the report's frame, else around the first fix."""
    from .model.geodesy import geodetic_to_enu
    from .model.geodesy import GeoPoint

    lat, lon, alt = log["lat_deg"], log["lon_deg"], log["alt_rel_m"]
    if report is not None and report["origin"] is not None:
        geo_origin = report["origin"]
        frame = "the plan's local frame"
    else:
        finite = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon))
        if not len(finite):
            raise FileFormatError(f"flight log {log.source} has no valid lat/lon fix")
        geo_origin = GeoPoint(float(lat[finite[0]]), float(lon[finite[0]]), 0.0)
        frame = "metres from the first fix"
    enu = geodetic_to_enu(np.column_stack([lat, lon, geo_origin.alt_m + np.nan_to_num(alt)]), geo_origin)
    enu[:, 2] = alt  # relative altitude is what the vehicle flew
    return enu, frame


def flight_figure(log: FlightLog, *, report: Report | None = None, requirement: Requirement | None = None):
    """The flight: the track on the map, position vs time, rate and P_LoS vs time with the requirement.

    The requirement is ``requirement``, else the log's header, else the report's plan's.
    """
    from matplotlib.collections import LineCollection

    view = None if report is None else _view(report)
    requirement = requirement or log.requirement
    if requirement is None and view is not None:
        requirement = view["region"].requirement
    rate_b = log.rate_b_mbps if log.rate_b_mbps is not None else (None if view is None else view["region"].rate_b_mbps)
    report = view
    t = log["time_s"]
    enu, frame = _flight_enu(log, report)
    blocked = log.columns.get("ray_blocked")
    blocked = np.nan_to_num(blocked) > 0.5 if blocked is not None else np.zeros(len(t), dtype=bool)

    fig = _new_figure(15, 9)
    grid = fig.add_gridspec(3, 2, width_ratios=[1.15, 1])
    met_text = ""
    share = log.requirement_share()  # the figure fly's summary reports (vehicle/service.py)
    if share is not None:
        met_text = f", requirement held {100 * share[0]:.1f} % of {share[1]} (time-weighted)"
    fig.suptitle(f"flight {Path(log.source).name}: {t[-1] - t[0]:.0f} s, {len(t)} samples{met_text}", fontsize=13)

    ax_map = fig.add_subplot(grid[:, 0])
    if report is not None:
        # heights are written on the obstacles: one colour bar (the rate) is enough
        _draw_plan_top(ax_map, report, report["obstacles"], with_path=False, with_colorbar=False)
        plan_path = np.asarray(report["path_enu"], dtype=float)
        ax_map.plot(plan_path[:, 0], plan_path[:, 1], color=COLOR_PLANNER_PATH, linestyle="--", linewidth=1.2, label="planned path")
    segments = np.stack([enu[:-1, :2], enu[1:, :2]], axis=1)
    rate = log["rate_mbps"]
    lines = LineCollection(segments, cmap="viridis", linewidths=3)
    lines.set_array(0.5 * (rate[:-1] + rate[1:]))
    ax_map.add_collection(lines)
    fig.colorbar(lines, ax=ax_map, shrink=0.6, pad=0.02, label="rate along the track (Mbit/s)")
    ax_map.plot([], [], color="#21918c", linewidth=3, label="flown track (colour: rate)")
    ax_map.scatter(enu[0, 0], enu[0, 1], marker="o", s=50, color="white", edgecolor="black", zorder=6, label="track start")
    ax_map.scatter(enu[-1, 0], enu[-1, 1], marker="X", s=70, color="black", zorder=6, label="track end")
    if report is None:
        ax_map.set_aspect("equal", adjustable="datalim")
        ax_map.autoscale_view()
        ax_map.set_xlabel(f"east (m, {frame})")
        ax_map.set_ylabel("north (m)")
        ax_map.grid(True, linewidth=0.3)
    ax_map.set_title("track on the map")
    ax_map.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize=8, framealpha=0.9)

    ax_pos = fig.add_subplot(grid[0, 1])
    ax_pos.plot(t, enu[:, 0], label="x east (m)", color="#1f77b4")
    ax_pos.plot(t, enu[:, 1], label="y north (m)", color="#ff7f0e")
    ax_pos.plot(t, enu[:, 2], label="altitude above home (m)", color="#2ca02c")
    ax_pos.set_ylabel("position (m)")
    ax_pos.tick_params(labelbottom=False)
    ax_pos.set_title("position against time")
    ax_pos.grid(True, linewidth=0.3)
    ax_pos.legend(loc="best", fontsize=8)

    ax_rate = fig.add_subplot(grid[1, 1], sharex=ax_pos)
    ax_plos = fig.add_subplot(grid[2, 1], sharex=ax_pos)
    label = f"requirement: {requirement.describe()}" if requirement else ""
    for ax in (ax_rate, ax_plos):
        _shade_runs(ax, t, blocked, COLOR_BLOCKED, "ray to the user blocked", alpha=0.25)
        if log.hold_s is not None:  # the hold the title's share is measured over
            ax.axvspan(*log.hold_s, facecolor="none", edgecolor="#aaaaaa", hatch="//", linewidth=0.0,
                       label="measured hold")
    ax_rate.plot(t, rate, color=COLOR_PATH, linewidth=1.8, label="rate")
    if requirement is not None and requirement.kind is RequirementKind.MIN_RATE_MBPS:
        ax_rate.axhline(requirement.value, color=COLOR_REQUIREMENT, linestyle="--", label=label)
    elif requirement is not None and requirement.kind is RequirementKind.MIN_RATE_FRACTION and rate_b:
        ax_rate.axhline(requirement.value * float(rate_b), color=COLOR_REQUIREMENT, linestyle="--", label=label)
    ax_rate.set_ylabel("rate (Mbit/s)")
    ax_rate.grid(True, linewidth=0.3)
    ax_rate.legend(loc="lower right", fontsize=8)
    ax_rate.tick_params(labelbottom=False)
    ax_plos.plot(t, log["plos"], color="#8c564b", linewidth=1.8, label="P_LoS")
    if requirement is not None and requirement.kind is RequirementKind.MIN_PLOS:
        ax_plos.axhline(requirement.value, color=COLOR_REQUIREMENT, linestyle="--", label=label)
    ax_plos.set_ylim(0, 1.0)
    ax_plos.set_xlabel("time (s)")
    ax_plos.set_ylabel("P_LoS")
    ax_plos.grid(True, linewidth=0.3)
    ax_plos.legend(loc="lower right", fontsize=8)
    return fig


SWEEP_METRICS = (
    ("rate_mbps", "rate at the endpoint (Mbit/s)"),
    ("energy_j", "energy (J)"),
    ("distance_m", "distance (m)"),
    ("time_s", "time (s)"),
)


def sweep_figure(rows: Sequence[Mapping[str, Any]], *, title: str = "sweep"):
    """Energy, distance, time and rate against user location, one colour per planner (cf. Figs 7–8).

    ``rows`` are :func:`pso_mission.sweep.run_sweep` rows (or the CSV read back). With
    several seeds per point, bars show the mean and whiskers the min-max.
    """
    planners = list(dict.fromkeys(str(r["planner"]) for r in rows))
    users = list(dict.fromkeys((float(r["user_x_m"]), float(r["user_y_m"])) for r in rows))
    n_inside = sum(1 for r in rows if r["status"] == "user_inside_obstacle")
    n_bad = sum(1 for r in rows if r["status"] != "ok") - n_inside
    fig = _new_figure(max(10, 0.55 * len(users) * max(len(planners), 1) + 4), 8)
    axes = fig.subplots(2, 2, sharex=True).ravel()
    notes = []
    if n_bad:
        notes.append(f"{n_bad} of {len(rows)} runs without a path (×)")
    if n_inside:
        notes.append(f"{n_inside} of {len(rows)} with the user inside an obstacle (■), not planned")
    note = f" ({'; '.join(notes)})" if notes else ""
    runs: dict[tuple, int] = {}
    for r in rows:
        key = (str(r["planner"]), float(r["user_x_m"]), float(r["user_y_m"]))
        runs[key] = runs.get(key, 0) + 1
    if max(runs.values(), default=1) > 1:
        note += f"\nbars: mean of {max(runs.values())} seeds, whiskers: min to max"
    fig.suptitle(f"{title}: {len(users)} user locations × {len(planners)} planners{note}", fontsize=13)
    x = np.arange(len(users))
    width = 0.8 / max(len(planners), 1)
    colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
    use_bars = len(users) <= 16
    for ax, (key, label) in zip(axes, SWEEP_METRICS):
        for k, name in enumerate(planners):
            mean = np.full(len(users), np.nan)
            low, high = mean.copy(), mean.copy()
            for i, user in enumerate(users):
                values = [float(r[key]) for r in rows
                          if r["planner"] == name and (float(r["user_x_m"]), float(r["user_y_m"])) == user and r["status"] == "ok"]
                if values:
                    mean[i], low[i], high[i] = np.mean(values), np.min(values), np.max(values)
            # mean - min can be -1e-13 when all seeds agree: rounding, not a negative spread
            err = np.maximum(np.nan_to_num(np.vstack([mean - low, high - mean])), 0.0)
            spread = err if np.any(err > 0) else None  # one seed per point: no whiskers
            color = colors[k % len(colors)]
            if use_bars:
                offset = (k - (len(planners) - 1) / 2) * width
                ax.bar(x + offset, np.nan_to_num(mean), width * 0.95, yerr=spread, color=color,
                       label=name, capsize=2, error_kw={"linewidth": 0.8})
                inside_here = np.array([any(r["planner"] == name and r["status"] == "user_inside_obstacle"
                                            and (float(r["user_x_m"]), float(r["user_y_m"])) == user for r in rows)
                                        for user in users], dtype=bool)
                missing = np.flatnonzero(np.isnan(mean) & ~inside_here)
                if len(missing):  # at the foot of the axes whatever its limits
                    ax.plot(x[missing] + offset, np.full(len(missing), 0.03), "x", color=color, markersize=8,
                            markeredgewidth=2, transform=ax.get_xaxis_transform(), clip_on=False)
                blocked = np.flatnonzero(np.isnan(mean) & inside_here)
                if len(blocked):
                    ax.plot(x[blocked] + offset, np.full(len(blocked), 0.03), "s", color=color, markersize=7,
                            transform=ax.get_xaxis_transform(), clip_on=False)
            else:
                ax.errorbar(x, mean, yerr=spread, color=color, marker="o", markersize=3, linewidth=1, capsize=2, label=name)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", linewidth=0.3)
        if key == "rate_mbps":
            finite = [float(r[key]) for r in rows if r["status"] == "ok"]
            if finite:  # the rates differ by a few per cent: do not start at 0
                lo, hi = min(finite), max(finite)
                pad = max(0.15 * (hi - lo), 0.02 * hi)
                ax.set_ylim(lo - pad, hi + pad)
    for ax in axes[2:]:
        ax.set_xticks(x)
        ax.set_xticklabels([f"({ux:.0f}, {uy:.0f})" for ux, uy in users], rotation=45 if len(users) > 4 else 0,
                           ha="right" if len(users) > 4 else "center", fontsize=8)
        ax.set_xlabel("user location (x, y) (m)")
    axes[0].legend(title="planner (× = no path, ■ = user inside obstacle)", fontsize=9)
    return fig


def save_figure(fig, path: str | Path, *, dpi: int = 110) -> Path:
    """Render a figure to PNG, SVG or PDF (from the suffix) and write it atomically."""
    target = Path(path)
    fmt = target.suffix.lower().lstrip(".")
    if fmt not in FIGURE_FORMATS:
        raise InputError(f"figure file {target} must end in {', '.join('.' + f for f in FIGURE_FORMATS)}")
    buffer = io.BytesIO()
    metadata = {"Software": None} if fmt == "png" else {"Date": None} if fmt == "svg" else {"CreationDate": None}
    fig.savefig(buffer, format=fmt, dpi=dpi, metadata=metadata)
    return atomic_write_bytes(target, buffer.getvalue())
