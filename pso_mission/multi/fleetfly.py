"""Fly a fleet at once: every UAV's mission uploaded, verified and flown concurrently.

:func:`fly_fleet` runs one :func:`pso_mission.vehicle.flight.fly` per vehicle on one
event loop, each over its own link. The launches are released together: every vehicle
first passes its preflight, gets its mission uploaded and read back; only when all of
them have, the fleet's clock starts (the *release*). If any vehicle fails before the
release, none takes off.

Launch timing (the plan's time separation holds in time, whatever the arming takes).
The plan separates vehicle ``k`` from those launched before it by ``launch_delay_s[k]``;
what flies the plan is each vehicle's *mission start*, so that is what is timed, not the
arming. Vehicle ``k`` follows every vehicle ``w`` with a smaller delay: it waits until
each has committed its mission start ``S_w``, then aims at ``T_k = max(release + d_k,
max_w S_w + d_k - d_w)`` (a late vehicle re-times those after it). It arms ahead of
``T_k`` by the arm-to-airborne time measured on the vehicles before it, and once in the
air holds its mission start until ``T_k``. A vehicle that is still late (its arming took
longer), or any vehicle with a ``timeline`` (its planned motion), is checked before its
start against the vehicles already committed, each placed at its own start (the
waiting vehicle hovering above its home until then): its start moves on by
:data:`~pso_mission.multi.fleet.LAUNCH_STEP_S` until the separation holds at that
start and ``jitter_s`` after it, so the separation the plan guarantees is restored
rather than lost. A vehicle whose predecessor failed before its mission start is not
launched.

After a vehicle reached its last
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
from .fleet import LAUNCH_JITTER_S, LAUNCH_STEP_S, MAX_LAUNCH_DELAY_S, min_separation_m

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
    #: Its planned motion from its mission start: times (m,) vehicle seconds from the start,
    #: positions (m, 3) in the fleet's frame (:func:`pso_mission.multi.fleet.path_timeline`); None: not checked.
    timeline: tuple[np.ndarray, np.ndarray] | None = None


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
    mission_start_at: float | None = None  # wall clock of its (committed) mission start
    held_s: float = 0.0  # vehicle seconds its mission start was held past its aim to keep the separation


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
    separation_m: float | None = None,
    jitter_s: float = LAUNCH_JITTER_S,
) -> tuple[list[MemberFlight], float | None]:
    """Fly every member at once; see the module docstring. Blocks until every flight ended.

    ``separation_m``: the least distance the members' ``timeline`` are kept apart by
    holding a mission start (None: no check, the relative timing only); ``jitter_s``:
    vehicle seconds a start may come late with the separation still kept.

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
    aim: list[float | None] = [None] * n  # wall clock each vehicle's mission start aims at
    leads: list[float] = []  # measured arm-to-airborne times, wall seconds
    ended = [False] * n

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
            # Follow the vehicles launched before this one: their committed mission starts.
            ahead = [w for w in range(n) if members[w].launch_delay_s < member.launch_delay_s]
            while True:
                if stop.is_set():
                    result.held_back = True
                    raise VehicleError("not launched: the fleet's flight was interrupted")
                with lock:
                    lost = [w for w in ahead if results[w].mission_start_at is None and ended[w]]
                    pending = [w for w in ahead if results[w].mission_start_at is None]
                if lost:
                    result.held_back = True
                    raise VehicleError(f"not launched: UAV {lost[0] + 1}, which this one follows, failed before its "
                                       "mission start")
                if not pending:
                    break
                await asyncio.sleep(0.01)
            with lock:
                aim[u] = max([release_at[0] + member.launch_delay_s / time_scale]
                             + [results[w].mission_start_at + (member.launch_delay_s - members[w].launch_delay_s)
                                / time_scale for w in ahead])
                # Arm ahead by the quickest arm-to-airborne seen, at most the jitter the plan allows for.
                lead = min(min(leads, default=0.0), jitter_s / time_scale)
                late = (aim[u] - release_at[0]) * time_scale - member.launch_delay_s
                if checked:  # where it waits above its home must be clear too: arm later if not
                    aim[u] = earliest_start(u, aim[u], hover_at(0.0), hover_wall_s=lead)
            await asyncio.sleep(max(0.0, aim[u] - lead - time.monotonic()))
            result.launched_at = time.monotonic()
            tell(u, f"launching (+{member.launch_delay_s:.0f} s" + (f", re-timed {late:+.1f} s after the vehicles before it)"
                                                                   if abs(late) >= 0.05 else ")"))

        checked = separation_m is not None and member.timeline is not None

        def vehicle_s(wall: float) -> float:
            return (wall - release_at[0]) * time_scale

        def hover_at(height_m: float) -> np.ndarray:
            return np.asarray(member.timeline[1][0], dtype=float) + np.array([0.0, 0.0, height_m])

        def lines_of_others(u: int) -> list:
            return [(vehicle_s(results[w].mission_start_at) + members[w].timeline[0], members[w].timeline[1])
                    for w in range(n) if w != u and results[w].mission_start_at is not None
                    and members[w].timeline is not None]

        def clear_of(others: list, line) -> bool:
            return all(min_separation_m([line, other])[0] >= separation_m - 1e-6 for other in others)

        def earliest_start(u: int, start_wall: float, hover_enu: np.ndarray, *, hover_wall_s: float = 0.0,
                           hovering_since: float | None = None) -> float:
            """The earliest mission start from ``start_wall`` on (a step at a time) at which u's timeline,
            hovering at ``hover_enu`` before it (for ``hover_wall_s``, or since ``hovering_since``, wall
            clock), keeps ``separation_m`` from every committed vehicle's, also when the start comes
            ``jitter_s`` late (under the lock)."""
            t_u, p_u = members[u].timeline
            others = lines_of_others(u)
            first = start_wall
            while others:
                begin = vehicle_s(start_wall)
                hover_from = vehicle_s(hovering_since) if hovering_since is not None else begin - hover_wall_s * time_scale
                hover_from = min(hover_from, begin - 1e-3)
                hover = (np.array([hover_from, begin]), np.vstack([hover_enu, hover_enu]))
                if not clear_of(others, hover):
                    if hovering_since is not None:  # in the air already: holding longer cannot help
                        raise VehicleError(f"waiting above its home it comes within {separation_m:g} m of another UAV: "
                                           "no mission start keeps the separation")
                else:
                    ok = True
                    for shift in (0.0, jitter_s):
                        line = (np.concatenate([[hover_from], begin + shift + t_u]), np.vstack([hover_enu, p_u]))
                        ok = ok and clear_of(others, line)
                    if ok:
                        return start_wall
                start_wall += LAUNCH_STEP_S / time_scale
                if vehicle_s(start_wall) - vehicle_s(first) > MAX_LAUNCH_DELAY_S:
                    raise VehicleError(f"its mission start cannot keep {separation_m:g} m from the others however long "
                                       "it is held")
            return start_wall

        async def hold_start(link) -> None:
            now = time.monotonic()
            with lock:
                leads.append(now - (result.launched_at or now))
                start = max(now, aim[u] if aim[u] is not None else now)
                first = start
                if checked:  # decided and committed at once: a vehicle starting at the same time sees this one
                    height = float(result.samples[-1].alt_rel_m) if result.samples else 0.0
                    start = earliest_start(u, start, hover_at(height), hovering_since=now)
                result.mission_start_at = start
                result.held_s = (start - first) * time_scale
            late = (start - (aim[u] or start)) * time_scale
            if late >= 0.05:
                tell(u, f"mission start {late:.1f} s after its aim" + (
                    f" (held {result.held_s:.0f} s to keep {separation_m:g} m from the others)" if result.held_s > 0 else ""))
            await asyncio.sleep(max(0.0, start - time.monotonic()))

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
                                        verify_before_start=gate, before_mission_start=hold_start)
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
        finally:
            with lock:
                ended[u] = True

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
