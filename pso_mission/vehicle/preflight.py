"""Preflight: may ``fly`` arm this vehicle for this mission? Pure checks on a status snapshot.

Before arming, the vehicle must be connected (a status was read), disarmed and on the
ground, have a position fix and a home, and that home must lie within a tolerance of
the mission's planned home: the mission's altitudes are relative to the vehicle's home
and its path was checked against the obstacles from the planned one. A vehicle already
in the air is refused unless the caller accepts it explicitly; then the way from where
it is must be checked (:func:`route_from_here`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pso_mission.mavlink.mission import MavCmd, MavFrame, Mission, MissionItem
from pso_mission.model.geodesy import GeoPoint

from .status import VehicleStatus

__all__ = [
    "PreflightOptions", "preflight_problems", "home_offset_m", "route_from_here", "awaited",
    "DEFAULT_HOME_TOLERANCE_M", "DEFAULT_FIX_TIMEOUT_S",
]

#: Largest horizontal distance (m) between the vehicle's home and the mission's planned home.
DEFAULT_HOME_TOLERANCE_M = 5.0
#: How long (wall seconds) ``fly`` waits for a position, a 3-D fix and a home that a vehicle
#: just booted does not have yet (ArduCopter SITL reports NO_GPS for its first seconds).
DEFAULT_FIX_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class PreflightOptions:
    """home_tolerance_m: see :data:`DEFAULT_HOME_TOLERANCE_M`; in_air: accept a flying vehicle."""

    home_tolerance_m: float = DEFAULT_HOME_TOLERANCE_M
    in_air: bool = False


def awaited(status: VehicleStatus) -> list[str]:
    """What the vehicle lacks that it gets by itself after a boot: a position, a 3-D fix, a home.

    Empty when it has them all (a fix it does not report at all is not waited for).

    >>> awaited(VehicleStatus("ardupilot", "udpin://x", gps_fix="NO_GPS", satellites=0))
    ['a position', 'a 3-D fix', 'a home']
    """
    missing = []
    if status.position is None:
        missing.append("a position")
    if status.has_fix is False:
        missing.append("a 3-D fix")
    if status.home is None:
        missing.append("a home")
    return missing


def home_offset_m(a: GeoPoint, b: GeoPoint) -> float:
    """Horizontal distance (m) between two positions (local tangent plane at ``b``)."""
    import pymap3d

    e, n, _ = pymap3d.geodetic2enu(a.lat_deg, a.lon_deg, b.alt_m, b.lat_deg, b.lon_deg, b.alt_m)
    return math.hypot(float(e), float(n))


def preflight_problems(status: VehicleStatus, mission: Mission, options: PreflightOptions = PreflightOptions()) -> list[str]:
    """Reasons not to arm, one line each naming what to do; empty when ``fly`` may go.

    >>> from pso_mission.mavlink.mission import Mission
    >>> from pso_mission.model.geodesy import GeoPoint
    >>> home = GeoPoint(47.0, 8.0, 400.0)
    >>> ok = VehicleStatus("px4", "udpin://x", armed=False, landed_state="ON_GROUND", position=home, home=home, gps_fix="FIX_3D")
    >>> preflight_problems(ok, Mission(items=(), home=home))
    []
    >>> far = GeoPoint(47.001, 8.0, 400.0)
    >>> preflight_problems(ok, Mission(items=(), home=far))[0].split(':')[0]
    "the vehicle's home is 111 m from the mission's planned home (tolerance 5 m)"
    """
    problems: list[str] = []
    flying = status.armed or status.on_ground is False
    if flying and not options.in_air:
        where = f", {status.alt_rel_m:.0f} m above home" if status.alt_rel_m is not None else ""
        problems.append(
            f"the vehicle is already {'in the air' if status.on_ground is False else 'armed'} "
            f"(mode {status.flight_mode or 'unknown'}{where}): fly starts missions from the ground only; "
            "bring it down first (pso-mission land / rtl), or pass --in-air to fly the mission on from where it is"
        )
    if status.position is None:
        problems.append("the vehicle reports no position: wait for its position estimate (pso-mission status shows it)")
    elif status.has_fix is False:
        problems.append(
            f"the vehicle has no 3-D position fix (GPS {status.gps_fix or 'unknown'}, {status.satellites or 0} satellites): "
            "wait for the fix (pso-mission status shows it)"
        )
    if status.home is None:
        problems.append("the vehicle has no home position yet: wait until it sets one (pso-mission status shows it)")
    elif not flying:
        offset = home_offset_m(status.home, mission.home)
        if offset > options.home_tolerance_m:
            problems.append(
                f"the vehicle's home is {offset:.0f} m from the mission's planned home (tolerance "
                f"{options.home_tolerance_m:g} m): the mission was checked from the planned home; move the "
                "vehicle there, or re-plan from where it is with plan --connect URL (or widen --home-tolerance)"
            )
    if status.position is not None and not flying:
        # The take-off climbs where the vehicle stands, and PX4 and ArduPilot reset home to the
        # arming position: a vehicle landed elsewhere (after a land at the serving point, say)
        # would fly the mission from a place it was never checked from, even if its old home fits.
        offset = home_offset_m(status.position, mission.home)
        if offset > options.home_tolerance_m:
            problems.append(
                f"the vehicle stands {offset:.0f} m from the mission's planned home (tolerance "
                f"{options.home_tolerance_m:g} m), and it takes off where it stands: bring it back "
                "(pso-mission rtl before landing), or re-plan from where it is with plan --connect URL"
            )
    return problems


def route_from_here(position_enu: np.ndarray, items: Sequence[MissionItem], home: GeoPoint, origin: GeoPoint,
                    ground=None) -> np.ndarray:
    """The way (k, 3) a vehicle in the air flies when the mission starts: from where it is
    through every positional item in order (a take-off item in the air is flown as a
    waypoint at its position and altitude), in the plan's local frame around ``origin``.

    ``items`` are the uploaded items (relative-altitude frames are above ``home``; terrain
    frames above ``ground(lat, lon) -> m AMSL``).
    """
    from pso_mission.mavlink.missionbuild import item_alt_amsl_m

    from pso_mission.model.geodesy import geodetic_to_enu

    points = [np.asarray(position_enu, dtype=float).reshape(3)]
    for item in items:
        if item.command not in (MavCmd.NAV_TAKEOFF, MavCmd.NAV_WAYPOINT, MavCmd.NAV_SPLINE_WAYPOINT,
                                MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TIME, MavCmd.NAV_LOITER_TURNS, MavCmd.NAV_LAND):
            continue
        if item.x == 0 and item.y == 0:
            continue
        if int(item.frame) in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT) and int(item.seq) == 0 and (
                item.command == MavCmd.NAV_WAYPOINT):
            continue  # ArduPilot's seq 0 is home, not flown
        alt_amsl = item_alt_amsl_m(item, home.alt_m, ground)
        e, n, _ = geodetic_to_enu(np.array([[item.lat_deg, item.lon_deg, alt_amsl]]), origin)[0]
        points.append(np.array([float(e), float(n), float(alt_amsl - origin.alt_m)]))
    return np.array(points)
