"""Blocking wrappers for one-shot vehicle jobs (one event loop, one connection, closed after)."""

from __future__ import annotations

import asyncio

from pso_mission.errors import VehicleError
from pso_mission.mavlink.mission import Mission
from pso_mission.model.geodesy import GeoPoint

from .link import LinkOptions, UploadReport, VehicleLink

__all__ = ["upload_mission", "read_home"]


def upload_mission(
    url: str, mission: Mission, *, fence: bool = False, options: LinkOptions = LinkOptions()
) -> UploadReport:
    """Connect, upload, verify and disconnect (blocking)."""

    async def run() -> UploadReport:
        async with await VehicleLink.connect(url, options) as link:
            return await link.upload(mission, fence=fence)

    return asyncio.run(run())


def read_home(url: str, *, options: LinkOptions = LinkOptions(), current_if_no_home: bool = True) -> GeoPoint:
    """The connected vehicle's home (or, failing that, current) position, blocking.

    For ``pso-mission plan --connect``: the start of the path.
    """

    async def run() -> GeoPoint:
        async with await VehicleLink.connect(url, options) as link:
            try:
                return await link.home()
            except VehicleError:
                if not current_if_no_home:
                    raise
                return await link.position()

    return asyncio.run(run())
