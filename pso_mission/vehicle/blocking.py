"""Blocking wrappers for one-shot vehicle jobs (one event loop, one connection, closed after)."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any

from pso_mission.errors import VehicleError
from pso_mission.mavlink.mission import Autopilot, Mission
from pso_mission.model.geodesy import GeoPoint

from .link import LinkOptions, UploadReport, VehicleLink

__all__ = ["upload_mission", "read_home", "read_vehicle_home", "VehicleHome"]


def upload_mission(
    url: str, mission: Mission, *, fence: bool = False, options: LinkOptions = LinkOptions()
) -> UploadReport:
    """Connect, upload, verify and disconnect (blocking)."""

    async def run() -> UploadReport:
        async with await VehicleLink.connect(url, options) as link:
            return await link.upload(mission, fence=fence)

    return asyncio.run(run())


@dataclass(frozen=True)
class VehicleHome:
    """Where a vehicle starts from, and which autopilot it is (from its heartbeat's autopilot field).

    limits: its navigation limits for the flight-time model, from its own parameters
    (:class:`~pso_mission.mavlink.flighttime.FlightLimits`; None when not asked for).
    """

    home: GeoPoint
    autopilot: Autopilot
    limits: Any = None


def read_vehicle_home(
    url: str, *, options: LinkOptions = LinkOptions(), current_if_no_home: bool = True, with_limits: bool = False,
) -> VehicleHome:
    """The connected vehicle's home (or, failing that, current) position and its autopilot, blocking.

    For ``pso-mission plan --connect``: the start of the path, and whose items to write;
    ``with_limits``: also its navigation parameters, for the predicted flight time (issue #17).
    """

    async def run() -> VehicleHome:
        async with await VehicleLink.connect(url, options) as link:
            try:
                home = await link.home()
            except VehicleError:
                if not current_if_no_home:
                    raise
                home = await link.position()
            return VehicleHome(home, link.autopilot, await link.flight_limits() if with_limits else None)

    return asyncio.run(run())


def read_home(url: str, *, options: LinkOptions = LinkOptions(), current_if_no_home: bool = True) -> GeoPoint:
    """The connected vehicle's home (or, failing that, current) position, blocking."""
    return read_vehicle_home(url, options=options, current_if_no_home=current_if_no_home).home
