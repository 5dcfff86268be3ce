"""The flight supervisor: upload, arm, take off, start the mission and follow it to the serving point."""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, replace
from typing import Sequence

from pso_mission.mission import GeoPoint, MavCmd, MavFrame, Mission, MissionItem

from .items import is_positional as _positional
from .items import serving_index
from .link import TelemetrySample, UploadReport, VehicleLink

__all__ = ["FlightOutcome", "fly", "distance_to_go_m"]


@dataclass(frozen=True)
class FlightOutcome:
    """How a flight ended. ``served_time_s`` is the sample time the serving point was reached."""

    reached: bool
    reason: str
    served_time_s: float | None
    upload: UploadReport
    serving_index: int
    #: the first sample after the mission started: its time and height above home (issue #17:
    #: the flight time to the serving point is measured, and predicted, from there)
    mission_start_s: float | None = None
    mission_start_alt_m: float | None = None
    mission_start_climb_m_s: float | None = None  # wall-clock m/s, from the samples around the start


def _item_enu(item: MissionItem, origin: GeoPoint) -> tuple[float, float, float]:
    import pymap3d

    alt_amsl_m = item.z if item.frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT) else origin.alt_m + item.z
    e, n, u = pymap3d.geodetic2enu(item.lat_deg, item.lon_deg, alt_amsl_m, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return float(e), float(n), float(u)


def distance_to_go_m(
    sample: TelemetrySample, items: Sequence[MissionItem], target_index: int, home: GeoPoint
) -> float:
    """Path length left: from the vehicle to its current item, then item to item to ``target_index``.

    Items are in relative-altitude frames (z above ``home``); non-positional items are skipped.
    """
    import pymap3d

    e, n, u = pymap3d.geodetic2enu(
        sample.lat_deg, sample.lon_deg, home.alt_m + sample.alt_rel_m, home.lat_deg, home.lon_deg, home.alt_m
    )
    here = (float(e), float(n), float(u))
    total = 0.0
    start = max(0, min(sample.mission_current, target_index))
    for item in items[start : target_index + 1]:
        if not _positional(item) or item.command == MavCmd.NAV_TAKEOFF:
            continue
        there = _item_enu(item, home)
        total += math.dist(here, there)
        here = there
    return total


async def fly(
    link: VehicleLink,
    mission: Mission,
    *,
    fence: bool = False,
    on_sample=None,
    on_upload=None,
    timeout_s: float = 900.0,
    tolerance_m: float = 2.0,
    off_mission_s: float = 5.0,
    stall_s: float = 60.0,
) -> FlightOutcome:
    """Upload and verify, arm, take off, start the mission, follow it to the serving point.

    ``on_sample(sample, distance_to_go_m)`` sees every telemetry sample. The serving
    point is the last waypoint or hold (:func:`serving_index`); it is reached when the
    vehicle is on that item and within ``tolerance_m`` (3D) of it. The flight fails if
    the vehicle leaves mission mode for ``off_mission_s``, disarms, or ``timeout_s``
    (wall clock) passes first, or when it makes no progress (distance to go down by
    half a metre, or a new item) for ``stall_s``: PX4 may sit in mission mode on a
    mission it judged invalid.
    """
    report = await link.upload(mission, fence=fence)
    if on_upload is not None:
        on_upload(report)
    items = report.items
    target_index = serving_index(items)
    target = items[target_index]
    home = await link.home()
    target_enu = _item_enu(target, home)
    started = False
    first: dict = {"sample": None, "before": None}
    off_since: float | None = None
    progress_mark: tuple[float, int, float] | None = None  # (distance to go, item, when)

    async def follow() -> FlightOutcome:
        nonlocal off_since, progress_mark
        import pymap3d

        async for sample in link.samples():
            togo = distance_to_go_m(sample, items, target_index, home)
            if on_sample is not None:
                on_sample(sample, togo)
            if not started:
                first["before"] = sample
                continue
            if first["sample"] is None:
                first["sample"] = sample
            e, n, u = pymap3d.geodetic2enu(
                sample.lat_deg, sample.lon_deg, home.alt_m + sample.alt_rel_m, home.lat_deg, home.lon_deg, home.alt_m
            )
            near = math.dist((float(e), float(n), float(u)), target_enu) <= tolerance_m
            if sample.mission_current >= target_index and near:
                return FlightOutcome(True, "reached the serving point", sample.time_s, report, target_index)
            now = time.monotonic()
            if (
                progress_mark is None
                or togo < progress_mark[0] - 0.5
                or sample.mission_current != progress_mark[1]
            ):
                progress_mark = (togo, sample.mission_current, now)
            elif now - progress_mark[2] > stall_s:
                return FlightOutcome(
                    False,
                    f"the vehicle made no progress for {stall_s:g} s on item {sample.mission_current} "
                    f"({togo:.0f} m to go)",
                    None, report, target_index,
                )
            if sample.flight_mode not in ("MISSION", "UNKNOWN") or not sample.armed:
                off_since = off_since if off_since is not None else time.monotonic()
                if time.monotonic() - off_since > off_mission_s:
                    state = sample.flight_mode if sample.armed else "disarmed"
                    return FlightOutcome(
                        False, f"the vehicle left the mission ({state}) before the serving point", None, report, target_index
                    )
            else:
                off_since = None
        return FlightOutcome(False, "telemetry stopped", None, report, target_index)

    deadline = time.monotonic() + timeout_s
    watcher = asyncio.ensure_future(follow())
    try:
        await link.arm_and_takeoff()
        await link.start_mission()
        started = True
        outcome = await asyncio.wait_for(asyncio.shield(watcher), max(1.0, deadline - time.monotonic()))
    except asyncio.TimeoutError:
        outcome = FlightOutcome(
            False, f"the serving point was not reached within {timeout_s:g} s", None, report, target_index
        )
    finally:
        watcher.cancel()
        await asyncio.gather(watcher, return_exceptions=True)
    start = first["sample"]
    if start is None:
        return outcome
    before = first["before"]
    climb = None
    if before is not None and start.time_s > before.time_s:
        climb = (start.alt_rel_m - before.alt_rel_m) / (start.time_s - before.time_s)
    return replace(outcome, mission_start_s=start.time_s, mission_start_alt_m=start.alt_rel_m, mission_start_climb_m_s=climb)
