"""Figures of a several-users plan (``pso-mission plot REPORT.json`` of a multi report).

Left: the top view, obstacles grey by height, each user's serving disc at the altitude
of the UAV that serves it, each UAV's path and stops in its own colour (numbered in
visiting order), the home(s). Right: the planned link rate of each user against time
(from the UAV that serves it; the holds shaded), one colour per user (:func:`user_colour`,
the same in the flight figure), one line style per UAV, with a legend, and the
requirement where it is a rate.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..model import channel as ch
from ..model.endpoint import Requirement, ServingRegion
from ..model.world import Cylinder

__all__ = ["tour_figure", "flight_users_figure", "UAV_COLOURS", "user_colour"]

UAV_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2")
#: Line style of each UAV's curves in the rate panel (the colour is the user's).
UAV_LINESTYLES = ("-", "--", ":", "-.")


def user_colour(index: int) -> tuple[float, float, float, float]:
    """A colour per user: matplotlib's tab20, its ten dark hues first, then the light ones, then
    spread hues (distinct for the first 20 users)."""
    from matplotlib import colormaps

    if index < 20:
        return colormaps["tab20"](2 * index if index < 10 else 2 * (index - 10) + 1)
    return colormaps["hsv"]((index * 0.618034) % 1.0)


def _obstacles(report: Mapping[str, Any]):
    from ..planning.contract import obstacle_from_dict

    return [obstacle_from_dict(o, f"obstacles[{i}]") for i, o in enumerate(report.get("obstacles") or [])]


def _region(report: Mapping[str, Any], user: Mapping[str, Any]) -> ServingRegion:
    channel = ch.ChannelParams(**report["channel"])
    requirement = Requirement.from_dict(user.get("requirement") or report["requirement"])
    return ServingRegion(tuple(user["position_enu"]), channel, requirement, float(report["altitude_m"]),
                         float(report.get("serving_margin_m", 0.0)))


def _timeline(uav: Mapping[str, Any], speed_m_s: float, samples_per_s: float = 2.0):
    """Planned positions (n, 3) against time (n,) s along one UAV's path, stops held."""
    path = np.asarray(uav["path_enu"], dtype=float)
    holds = {tuple(np.round(s["point_enu"], 6)): s["hold_s"] for s in uav["services"]}
    times, points = [float(uav.get("launch_delay_s", 0.0))], [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        times.append(times[-1] + float(np.linalg.norm(b - a)) / speed_m_s)
        points.append(b)
        hold = holds.pop(tuple(np.round(b, 6)), None)
        if hold:
            times.append(times[-1] + hold)
            points.append(b)
    t = np.arange(times[0], times[-1], 1.0 / samples_per_s)
    p = np.column_stack([np.interp(t, times, np.asarray(points)[:, k]) for k in range(3)])
    return t, p


def tour_figure(report: Mapping[str, Any]):
    """The figure of a multi report (see the module docstring); returns a matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Polygon

    fig = Figure(figsize=(13, 6.2), layout="constrained")
    top, rate_ax = fig.subplots(1, 2, width_ratios=(1.15, 1))
    obstacles = _obstacles(report)
    tallest = max((o.height_m for o in obstacles), default=1.0) or 1.0
    for o in obstacles:
        shade = str(0.85 - 0.55 * o.height_m / tallest)
        patch = (Circle(o.center_m, o.radius_m, facecolor=shade, edgecolor="black", linewidth=0.4) if isinstance(o, Cylinder)
                 else Polygon(np.asarray(o.vertices_m), closed=True, facecolor=shade, edgecolor="black", linewidth=0.4))
        top.add_patch(patch)
    users = {u["name"]: u for u in report["users"]}
    speed = float(report["speed_m_s"])
    fleet = len(report["uavs"]) > 1
    for index, uav in enumerate(report["uavs"]):
        colour = UAV_COLOURS[index % len(UAV_COLOURS)]
        label = f"UAV {index + 1} ({uav['altitude_m']:g} m)" if fleet else f"path ({uav['altitude_m']:g} m)"
        path = np.asarray(uav["path_enu"], dtype=float)
        if len(path) == 0:
            continue
        for name in uav["order"]:
            radius = _region(report, users[name]).radius_at(float(uav["altitude_m"]))
            if radius > 0:
                top.add_patch(Circle(users[name]["position_enu"][:2], radius, facecolor=colour, alpha=0.12,
                                     edgecolor=colour, linewidth=1.0))
        top.plot(path[:, 0], path[:, 1], color=colour, linewidth=1.8, label=label)
        for stop, service in enumerate(uav["services"], start=1):
            x, y, _ = service["point_enu"]
            top.scatter([x], [y], s=40, color=colour, edgecolor="black", zorder=5)
            top.annotate(str(stop), (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8, color=colour)
        t, p = _timeline(uav, speed)
        style = UAV_LINESTYLES[index % len(UAV_LINESTYLES)]
        for service in uav["services"]:
            user = users[service["name"]]
            tint = user_colour(list(users).index(service["name"]))
            rate = ch.rate_mbps(p, np.asarray(user["position_enu"], dtype=float), ch.ChannelParams(**report["channel"]))
            who = f"{service['name']} (UAV {index + 1})" if fleet else service["name"]
            rate_ax.plot(t, rate, linewidth=1.3, color=tint, linestyle=style, alpha=0.95, label=who)
            start = service["arrival_s"] + float(uav.get("launch_delay_s", 0.0))
            rate_ax.axvspan(start, start + service["hold_s"], color=tint, alpha=0.15)
    xy = np.array([u["position_enu"][:2] for u in report["users"]])
    top.scatter(xy[:, 0], xy[:, 1], marker="v", s=45, color="#ffdd57", edgecolor="black", zorder=6, label="users")
    for name, u in users.items():
        top.annotate(name, u["position_enu"][:2], xytext=(-4, -10), textcoords="offset points", fontsize=7)
    homes = np.asarray(report.get("homes_enu") or [report["start_enu"]], dtype=float)
    top.scatter(homes[:, 0], homes[:, 1], marker="^", s=90, color="white", edgecolor="black", zorder=6, label="home")
    if report.get("hover"):
        hx, hy, _ = report["hover"]["point_enu"]
        top.scatter([hx], [hy], marker="*", s=180, color="#d62728", edgecolor="black", zorder=7, label="hover point")
    top.set_aspect("equal")
    top.autoscale_view()
    top.set_xlabel("x east (m)")
    top.set_ylabel("y north (m)")
    top.grid(True, linewidth=0.3, alpha=0.6)
    top.legend(loc="best", fontsize=8)
    mode = report["mode"]
    title = {"together": "one hover point for every user", "sequential": "users served in turn",
             "fleet": f"fleet of {len(report['uavs'])}"}[mode]
    top.set_title(f"{title}: serving regions of every user")
    req = Requirement.from_dict(report["requirement"])
    if req.kind.value == "min_rate_mbps":
        rate_ax.axhline(req.value, color="black", linestyle="--", linewidth=1.0, label="requirement")
    rate_ax.set_xlabel("time since the first launch (s)")
    rate_ax.set_ylabel("planned rate of each user from its UAV (Mbit/s)")
    rate_ax.set_title("planned rate per user (holds shaded)" + (", line style per UAV" if fleet else ""))
    rate_ax.grid(True, linewidth=0.3, alpha=0.6)
    rate_ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                   ncols=1 if len(users) <= 18 else 2, title="user", title_fontsize=8)
    return fig


def flight_users_figure(log_columns: Mapping[str, np.ndarray], report: Mapping[str, Any], *, uav: int = 0):
    """Each user's rate and P_LoS over a flight of UAV ``uav`` (from the logged positions), the
    holds as flown shaded (:func:`pso_mission.multi.flightservice.flown_service`), the
    requirement of each user marked. Returns a matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    from ..model.geodesy import geodetic_to_enu
    from ..model.geodesy import GeoPoint
    from .flightservice import flown_service

    origin = GeoPoint(**report["origin"])
    t = np.asarray(log_columns["time_s"], dtype=float)
    geo = np.column_stack([log_columns["lat_deg"], log_columns["lon_deg"],
                           origin.alt_m + np.asarray(log_columns["alt_rel_m"], dtype=float)])
    enu = geodetic_to_enu(geo, origin)
    channel = ch.ChannelParams(**report["channel"])
    users = {u["name"]: u for u in report["users"]}
    served = {s.name: s for s in flown_service(log_columns, report, uav=uav)}
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    rate_ax, plos_ax = fig.subplots(2, 1, sharex=True)
    stops = report["uavs"][uav]["services"]
    for index, service in enumerate(stops):
        user = users[service["name"]]
        colour = user_colour(list(users).index(service["name"]))
        link = ch.link_quality(enu, np.asarray(user["position_enu"], dtype=float), channel, float(report["altitude_m"]))
        flown = served[service["name"]]
        label = f"{service['name']} ({flown.requirement}; held {flown.held_s:.0f} s of {flown.planned_hold_s:.0f} s" \
                f"{', served' if flown.served else ', NOT served'})"
        rate_ax.plot(t, link.rate_mbps, color=colour, linewidth=1.3, label=label)
        plos_ax.plot(t, link.plos, color=colour, linewidth=1.3)
        near = np.linalg.norm(enu - np.asarray(service["point_enu"], dtype=float), axis=1) <= 3.0
        if np.any(near):
            for ax in (rate_ax, plos_ax):
                ax.fill_between(t, 0, 1, where=near, color=colour, alpha=0.12, transform=ax.get_xaxis_transform())
        requirement = Requirement.from_dict(user.get("requirement") or report["requirement"])
        if requirement.kind.value == "min_rate_mbps":
            rate_ax.axhline(requirement.value, color=colour, linestyle="--", linewidth=0.9)
        elif requirement.kind.value == "min_plos":
            plos_ax.axhline(requirement.value, color=colour, linestyle="--", linewidth=0.9)
    rate_ax.set_ylabel("rate (Mbit/s)")
    plos_ax.set_ylabel("P_LoS")
    # A fleet's logs count from its release: one clock for every UAV's panel.
    plos_ax.set_xlabel("time since the fleet's release (s)" if len(report["uavs"]) > 1 else "flight time (s)")
    rate_ax.set_title(f"UAV {uav + 1}: each user's link over the flight (holds as flown shaded, requirements dashed)")
    # Below the axes, in the figure's own (constrained) layout: long labels are never cut off.
    fig.legend(*rate_ax.get_legend_handles_labels(), loc="outside lower center", fontsize=8,
               ncols=max(1, min(len(stops), 2)))
    for ax in (rate_ax, plos_ax):
        ax.grid(True, linewidth=0.3, alpha=0.6)
    return fig
