"""Fly a fleet at once: every UAV's mission uploaded, verified and flown concurrently.

:func:`fly_fleet` runs one :func:`pso_mission.vehicle.flight.fly` per vehicle on one
event loop, each over its own link. The launches are released together: every vehicle
first passes its preflight, gets its mission uploaded and read back; only when all of
them have, the fleet's clock starts (the *release*), and vehicle ``k`` arms and takes
off ``launch_delay_s[k]`` vehicle seconds after it (the plan's time separation). If any
vehicle fails before the release, none takes off. After a vehicle reached its last
stop, its samples are still recorded until it is on the ground again (the mission's
return or landing), so that the separation is measured over the whole time in the air. Each vehicle flies on its
own thread and event loop.

:func:`separation_from_tracks` measures the closest approach of every pair of vehicles
from their logged tracks: between samples each vehicle moves linearly, the exact
closest approach of two such tracks is :func:`pso_mission.multi.fleet.min_separation_m`'s
(the same check the plan passed, now on the flown positions); a vehicle counts as in the
air from its first to its last sample above :data:`AIRBORNE_M` (on the ground, before the
launch and after touchdown, it is not in the airspace, as in the plan).
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ..errors import PsoMissionError, VehicleError
from .fleet import min_separation_m

__all__ = ["FleetMember", "MemberFlight", "fly_fleet", "separation_from_tracks", "AIRBORNE_M", "PairSeparation"]

#: A logged height above home over which a vehicle counts as in the air (m).
AIRBORNE_M = 0.5


@dataclass(frozen=True)
class FleetMember:
    """One vehicle of the fleet: where it is (a parsed connection), what it flies
    (a :class:`~pso_mission.mavlink.mission.Mission` and its
    :class:`~pso_mission.vehicle.flight.FlightOptions`), its launch delay after the
    release (vehicle seconds), its clearance watch (or None), and whether its mission
    ends on the ground (a return or a landing, followed to touchdown)."""

    connection: object
    mission: object
    flight: object
    launch_delay_s: float = 0.0
    watch: object = None
    ends_on_ground: bool = False


@dataclass
class MemberFlight:
    """What happened to one vehicle: its outcome (None if it failed before flying, then
    ``error``), its preflight status, and every sample with its wall clock
    (``time.monotonic()``), also those after the last stop until touchdown."""

    outcome: object = None
    error: str | None = None
    status: object = None
    samples: list = field(default_factory=list)
    clock_s: list[float] = field(default_factory=list)
    launched_at: float | None = None
    held_back: bool = False  # not launched because another vehicle failed first


async def _tail(link, member: FleetMember, record: Callable, limit_s: float) -> None:
    """Record samples until the vehicle is on the ground and disarmed (or ``limit_s`` wall seconds)."""
    if limit_s <= 0:
        return

    async def follow():
        async for sample in link.samples():
            record(sample)
            if not sample.in_air and not sample.armed:
                return

    try:
        await asyncio.wait_for(follow(), limit_s)
    except asyncio.TimeoutError:
        pass


def fly_fleet(
    members: Sequence[FleetMember],
    link_options,
    *,
    time_scale: float = 1.0,
    stop: threading.Event | None = None,
    on_event: Callable[[int, str], None] | None = None,
    tail_s: float = 300.0,
) -> tuple[list[MemberFlight], float | None]:
    """Fly every member at once; see the module docstring. Blocks until every flight ended.

    Each vehicle flies on its own thread and event loop (a link owns its loop's executor).
    ``stop`` (set e.g. on Ctrl-C) interrupts every flight as its ``on_interrupt`` says.
    Returns each member's :class:`MemberFlight` and the release time (``time.monotonic()``,
    None when the fleet was never released). ``tail_s``: wall seconds a vehicle's return
    and landing are followed at most after its last stop.
    """
    from ..vehicle import VehicleLink
    from ..vehicle.flight import fly

    tell = on_event or (lambda u, text: None)
    n = len(members)
    stop = stop or threading.Event()
    results = [MemberFlight() for _ in members]
    lock = threading.Lock()
    ready: set[int] = set()
    released, failed = threading.Event(), threading.Event()
    release_at: list[float | None] = [None]
    blame: list[str] = []

    def fail(u: int) -> None:
        with lock:
            if not blame and not results[u].held_back:
                blame.append(f"UAV {u + 1}")
        failed.set()

    async def one(u: int, member: FleetMember) -> None:
        result = results[u]
        stopped = asyncio.Event()

        async def watch_stop() -> None:
            while not stop.is_set():
                await asyncio.sleep(0.05)
            stopped.set()

        def record(sample) -> None:
            result.samples.append(sample)
            result.clock_s.append(time.monotonic())

        async def gate(link, report) -> None:
            await link.verify_unchanged(report)
            with lock:
                ready.add(u)
                if len(ready) == n:
                    release_at[0] = time.monotonic()
                    released.set()
            tell(u, "mission uploaded and verified; waiting for the fleet")
            while not (released.is_set() or failed.is_set()):
                await asyncio.sleep(0.01)
            if not released.is_set():
                result.held_back = True
                raise VehicleError(f"not launched: {blame[0] if blame else 'another UAV'} failed before the fleet's take-off")
            delay_wall_s = member.launch_delay_s / time_scale
            await asyncio.sleep(max(0.0, release_at[0] + delay_wall_s - time.monotonic()))
            result.launched_at = time.monotonic()
            tell(u, f"launching (+{member.launch_delay_s:.0f} s)")

        def on_status(status) -> None:
            result.status = status

        def on_sample(sample, togo_m: float):
            record(sample)
            return None

        watcher = asyncio.ensure_future(watch_stop())
        try:
            async with await VehicleLink.connect(member.connection, link_options) as link:
                try:
                    outcome = await fly(link, member.mission, member.flight, on_sample=on_sample, on_status=on_status,
                                        on_event=lambda text: tell(u, text), watch=member.watch, stop=stopped,
                                        verify_before_start=gate)
                except PsoMissionError as exc:
                    result.error = str(exc)
                    fail(u)
                    return
                result.outcome = outcome
                if not outcome.success:
                    fail(u)
                elif member.ends_on_ground and not stop.is_set():
                    await _tail(link, member, record, tail_s)
        except PsoMissionError as exc:  # the connection itself
            result.error = str(exc)
            fail(u)
        finally:
            watcher.cancel()
            await asyncio.gather(watcher, return_exceptions=True)

    def run(u: int, member: FleetMember) -> None:
        try:
            asyncio.run(one(u, member))
        except BaseException as exc:  # pragma: no cover - reported as this vehicle's failure, never lost
            results[u].error = results[u].error or f"{type(exc).__name__}: {exc}"
            fail(u)

    threads = [threading.Thread(target=run, args=(u, m), name=f"fleet-uav{u + 1}", daemon=True)
               for u, m in enumerate(members)]
    for thread in threads:
        thread.start()
    for thread in threads:
        while thread.is_alive():
            try:
                thread.join(0.1)
            except KeyboardInterrupt:  # Ctrl-C: every vehicle is left as its on_interrupt says
                stop.set()
    return results, release_at[0]


@dataclass(frozen=True)
class PairSeparation:
    """The closest approach of two vehicles (0-based ``i`` < ``j``) in the air, metres, and when
    (seconds of the tracks' common clock); inf when they were never in the air together."""

    i: int
    j: int
    distance_m: float
    time_s: float


def separation_from_tracks(tracks: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[PairSeparation]:
    """Every pair's closest approach from logged tracks ``(times (n,), enu (n, 3))`` on one
    clock, with heights above the shared home; see the module docstring."""
    air = []
    for times, enu in tracks:
        times, enu = np.asarray(times, dtype=float), np.asarray(enu, dtype=float).reshape(-1, 3)
        up = np.nonzero(enu[:, 2] > AIRBORNE_M)[0]
        air.append(None if len(up) == 0 else (times[up[0]: up[-1] + 1], enu[up[0]: up[-1] + 1]))
    out = []
    for i in range(len(air)):
        for j in range(i + 1, len(air)):
            if air[i] is None or air[j] is None or len(air[i][0]) < 2 or len(air[j][0]) < 2:
                out.append(PairSeparation(i, j, math.inf, math.nan))
                continue
            distance, (_, _, when) = min_separation_m([air[i], air[j]])
            out.append(PairSeparation(i, j, float(distance), float(when) if math.isfinite(distance) else math.nan))
    return out
