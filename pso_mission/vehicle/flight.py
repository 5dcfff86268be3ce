"""The flight supervisor: preflight, upload, arm, take off, fly to the serving point, serve, watch.

:func:`fly` runs one flight and returns a :class:`FlightOutcome`:

1. **Preflight** (:mod:`.preflight`): connected, disarmed and landed, a position fix,
   a home within ``home_tolerance_m`` of the mission's planned home. A vehicle just
   booted gets ``fix_timeout_s`` to find its position, 3-D fix and home (one waiting line),
   then is refused in one line. A vehicle in the
   air is refused unless ``in_air``; then the way from where it is through the mission
   is checked against the obstacles first.
2. **Upload** and verify (the link), arm and take off, start the mission.
3. **Follow** it to the serving point (the last waypoint or hold, reached within
   ``tolerance_m`` on its item), failing on leaving mission mode, disarming, a stall or
   the time-out. The telemetry is taken off MAVSDK as it comes (:class:`SampleFeed`) and
   judged at the supervisor's pace; no sample for ``link_timeout_s`` (wall clock) means
   the link to the vehicle is lost, and a vehicle that comes back after a gap disarmed on
   the ground has restarted: either ends the flight at once, with the last state seen.
4. **Serve**: stay for the hold (``serve_s`` of vehicle time; default the mission's
   NAV_LOITER_TIME, else 30 s) and measure the share of it during which the requirement
   held, from the samples ``on_sample`` judged (:func:`pso_mission.vehicle.service.held_share`).
5. **Watch** every position against the obstacles (a
   :class:`~pso_mission.vehicle.clearance_watch.ClearanceWatch`): closer than its margin, the
   vehicle is told to hold and the flight ends there.
6. **Interruption**: when ``stop`` is set, the vehicle is left as ``on_interrupt``
   says (hold, rtl, land or continue) and the flight ends.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence


from pso_mission.errors import InputError, VehicleError
from pso_mission.mavlink.mission import MavCmd, Mission, MissionItem
from pso_mission.model.geodesy import GeoPoint
from pso_mission.vehicle.service import DEFAULT_MIN_SHARE, DEFAULT_SERVE_S, held_share
from pso_mission.vehicle.preflight import DEFAULT_FIX_TIMEOUT_S, awaited

from .clearance_watch import OUTSIDE_SCOPE
from .commands import VehicleCommand, send_command
from .items import is_positional as _positional
from .items import serving_index
from .link import SampleClock, TelemetrySample, UploadReport, VehicleLink
from .preflight import PreflightOptions, preflight_problems, route_from_here
from .status import VehicleStatus, read_status

__all__ = ["FlightOptions", "FlightOutcome", "SampleFeed", "fly", "distance_to_go_m", "INTERRUPT_ACTIONS",
           "DEFAULT_LINK_TIMEOUT_S"]

#: No telemetry sample for this long (wall seconds) during a flight: the link is lost.
DEFAULT_LINK_TIMEOUT_S = 10.0
#: A pause in the telemetry at least this long (wall seconds) before a vehicle that was in
#: the air shows up disarmed on the ground means it restarted (no vehicle lands between two
#: samples); shorter pauses are ordinary jitter.
RESTART_GAP_S = 1.0
#: ... and the vehicle's disarmed state may arrive this long (wall seconds) after its position
#: does (the state comes with the heartbeat, once a second).
RESTART_WINDOW_S = 3.0

#: What ``fly`` leaves the vehicle doing when it is interrupted.
INTERRUPT_ACTIONS = ("hold", "rtl", "land", "continue")


@dataclass(frozen=True)
class FlightOptions:
    """How :func:`fly` runs. Wall-clock seconds unless a name says vehicle seconds.

    serve_s: hold measured at the serving point, vehicle seconds (None: the mission's
      NAV_LOITER_TIME, else :data:`~pso_mission.vehicle.service.DEFAULT_SERVE_S`).
    min_share: the flight succeeds only if the requirement held this share of the hold.
    time_scale: vehicle seconds per wall second (a simulator's speed-up).
    home_tolerance_m, in_air: preflight (:class:`~.preflight.PreflightOptions`).
    fix_timeout_s: how long preflight waits for a position, 3-D fix and home the vehicle
      does not have yet (0: refuse at once).
    link_timeout_s: no telemetry sample for this long means the link is lost.
    on_interrupt: one of :data:`INTERRUPT_ACTIONS`.
    """

    fence: bool = False
    timeout_s: float = 900.0
    tolerance_m: float = 2.0
    off_mission_s: float = 5.0
    stall_s: float = 60.0
    serve_s: float | None = None
    min_share: float = DEFAULT_MIN_SHARE
    time_scale: float = 1.0
    home_tolerance_m: float = 5.0
    in_air: bool = False
    on_interrupt: str = "hold"
    fix_timeout_s: float = DEFAULT_FIX_TIMEOUT_S
    link_timeout_s: float = DEFAULT_LINK_TIMEOUT_S

    def __post_init__(self) -> None:
        if self.on_interrupt not in INTERRUPT_ACTIONS:
            raise InputError(f"--on-interrupt {self.on_interrupt!r} is unknown: use {', '.join(INTERRUPT_ACTIONS)}")
        if not 0.0 <= self.min_share <= 1.0:
            raise InputError(f"--min-share {self.min_share!r} must be between 0 and 1")
        for name in ("timeout_s", "tolerance_m", "stall_s", "time_scale", "link_timeout_s"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise InputError(f"{name} must be a positive number, got {getattr(self, name)!r}")
        if self.serve_s is not None and not (math.isfinite(self.serve_s) and self.serve_s >= 0):
            raise InputError(f"--serve-s {self.serve_s!r} must be zero or a positive number of seconds")
        if not (math.isfinite(self.fix_timeout_s) and self.fix_timeout_s >= 0):
            raise InputError(f"--fix-timeout {self.fix_timeout_s!r} must be zero or a positive number of seconds")


@dataclass(frozen=True)
class FlightOutcome:
    """How a flight ended. Times are the samples' clock: seconds since the watch began, of the
    vehicle's time over the time scale (``clock`` ``vehicle``; :class:`~.link.SampleClock`), or
    of the ground's arrival clock where the vehicle gave no time (``arrival``).

    reached: the vehicle got to the serving point (``served_time_s`` when).
    serve_window_s: (start, end) of the hold that was measured; held_share the share of
    it the requirement held (None when not measured, e.g. no requirement known).
    min_clearance_m: the smallest clearance flown (inf: no obstacle near; None: no watch).
    breach: the vehicle came closer than the margin and was told to hold.
    interrupted: the action taken on interruption (None if not interrupted).
    link_lost: the telemetry stopped (or the vehicle restarted) mid-flight; ``last_sample_s``
    is then the time of the last sample of this flight (later ones, if any, are another boot's).
    samples_skipped: samples the supervisor passed over because it fell behind (:class:`SampleFeed`).
    unjudged_legs, longest_unjudged_m: ways between two samples too long for the clearance
    watch to judge as straight (:meth:`ClearanceWatch.judge_leg`), judged at their ends only.
    """

    reached: bool
    reason: str
    served_time_s: float | None
    upload: UploadReport | None
    serving_index: int
    serve_window_s: tuple[float, float] | None = None
    held_share: float | None = None
    min_share: float = DEFAULT_MIN_SHARE
    min_clearance_m: float | None = None
    breach: bool = False
    interrupted: str | None = None
    preflight: VehicleStatus | None = field(default=None, compare=False)
    #: the first sample after the mission started: its time and height above home (issue #17:
    #: the flight time to the serving point is measured, and predicted, from there)
    mission_start_s: float | None = None
    mission_start_alt_m: float | None = None
    mission_start_climb_m_s: float | None = None  # wall-clock m/s, from the samples around the start
    link_lost: bool = False
    last_sample_s: float | None = None
    samples_skipped: int = 0
    unjudged_legs: int = 0
    longest_unjudged_m: float = 0.0
    clock: str = "arrival"

    @property
    def success(self) -> bool:
        """Reached, served (the requirement held at least ``min_share`` of the hold; with
        ``min_share`` 0 the service need not be measured), no breach, not interrupted, the
        link kept."""
        served = self.min_share <= 0 or (self.held_share is not None and self.held_share >= self.min_share)
        return self.reached and served and not self.breach and self.interrupted is None and not self.link_lost


def _item_enu(item: MissionItem, origin: GeoPoint, ground=None) -> tuple[float, float, float]:
    """An item in the local frame of ``origin`` (home); ``ground(lat, lon) -> m AMSL`` reads
    a terrain frame (:func:`~pso_mission.mavlink.missionbuild.item_alt_amsl_m`)."""
    import pymap3d

    from pso_mission.mavlink.missionbuild import item_alt_amsl_m

    alt_amsl_m = item_alt_amsl_m(item, origin.alt_m, ground)
    e, n, u = pymap3d.geodetic2enu(item.lat_deg, item.lon_deg, alt_amsl_m, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return float(e), float(n), float(u)


def distance_to_go_m(
    sample: TelemetrySample, items: Sequence[MissionItem], target_index: int, home: GeoPoint, ground=None
) -> float:
    """Path length left: from the vehicle to its current item, then item to item to ``target_index``.

    Items' altitudes are read in their frames (relative ones above ``home``; terrain ones
    with ``ground``, see :func:`_item_enu`); non-positional items are skipped.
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
        there = _item_enu(item, home, ground)
        total += math.dist(here, there)
        here = there
    return total


def _passed_enu(items: Sequence[MissionItem], before: int, now: int, here_enu, watch, home: GeoPoint, ground=None):
    """The positional items (k, 3) a vehicle reached between two samples, the first (at
    ``here_enu``) heading for item ``before`` and the second for item ``now``, in the watch's
    frame (:func:`~.preflight.route_from_here` over those items; relative altitudes above the
    planned ``home``, as the samples are read); () when both are on one leg, None when the
    way is unknown (the mission went back)."""
    if now == before:
        return ()
    if before < 0 or now < before or now > len(items):
        return None
    return route_from_here(here_enu, items[before:now], home, watch.origin, ground)[1:]


def _mission_hold_s(items: Sequence[MissionItem], target_index: int) -> float | None:
    """The hold the mission itself asks for at the serving point (NAV_LOITER_TIME's param1)."""
    item = items[target_index]
    if item.command == MavCmd.NAV_LOITER_TIME and item.param1 > 0:
        return float(item.param1)
    return None


async def _leave_vehicle(link: VehicleLink, action: str) -> str:
    """Carry out ``on_interrupt`` (or a breach hold); return what the vehicle is doing, one phrase."""
    if action == "continue":
        return "left flying its mission"
    mode = await send_command(link, VehicleCommand(action))
    return {"hold": "holding position", "rtl": "returning to launch", "land": "landing"}[action] + f" ({mode})"


class SampleFeed:
    """The vehicle's telemetry samples, taken off MAVSDK as they come and kept for the supervisor.

    A task drains :meth:`VehicleLink.samples` at once (MAVSDK's callback thread only ever
    hands a sample over; no work is done there), into a bounded queue of the newest
    ``size`` samples: a supervisor that falls behind (a slow machine, a simulator run ten
    times faster than real time) judges the newest positions, not a growing backlog, and
    the samples it passed over are counted (``skipped``). The samples carry the vehicle's
    time of the report (``clock``), so a late or bunched arrival does not move them on the
    flight's clock (the hold and the service share are measured on it). :meth:`next` returns None when
    no sample came for ``timeout_s``: the link's watchdog runs on the wall clock, not on
    the arrival of samples.
    """

    def __init__(self, link: VehicleLink, size: int = 64, time_scale: float = 1.0) -> None:
        self.skipped = 0
        #: stamps the samples with the vehicle's time (:class:`~.link.SampleClock`)
        self.clock = SampleClock(time_scale)
        self._queue: asyncio.Queue = asyncio.Queue(maxsize=size)
        self._task = asyncio.ensure_future(self._drain(link))

    async def _drain(self, link: VehicleLink) -> None:
        async for sample in link.samples(self.clock):
            if self._queue.full():
                self._queue.get_nowait()
                self.skipped += 1
            self._queue.put_nowait(sample)

    async def next(self, timeout_s: float) -> TelemetrySample | None:
        """The next sample, or None if none came within ``timeout_s`` (wall clock)."""
        try:
            return await asyncio.wait_for(self._queue.get(), timeout_s)
        except asyncio.TimeoutError:
            return None

    async def close(self) -> None:
        self._task.cancel()
        await asyncio.gather(self._task, return_exceptions=True)


def _last_seen(sample: TelemetrySample | None, togo_m: float | None) -> str:
    """How the vehicle was when last heard of, one phrase."""
    if sample is None:
        return "no telemetry sample had come"
    state = "armed" if sample.armed else "disarmed"
    air = "in the air" if sample.in_air else "on the ground"
    where = f"{sample.alt_rel_m:.0f} m above home at {sample.lat_deg:.7f},{sample.lon_deg:.7f}"
    item = f"item {sample.mission_current} of {max(sample.mission_total - 1, 0)}"
    togo = "" if togo_m is None else f", {togo_m:.0f} m from the serving point"
    return f"{state}, {air}, mode {sample.flight_mode}, {where}, {item}{togo}"


def _and(parts: Sequence[str]) -> str:
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


async def _ready_status(link: VehicleLink, timeout_s: float, tell: Callable[[str], None]) -> VehicleStatus:
    """The vehicle's status once it has a position, a 3-D fix and a home (at most ``timeout_s``).

    A vehicle just booted has none of them for a while (ArduCopter SITL reports NO_GPS for
    its first seconds): one line says what is waited for; if they do not come in time, one
    line refuses. Whatever else is wrong is left to the preflight.
    """
    status = await read_status(link)
    missing = awaited(status)
    if not missing or timeout_s <= 0:
        return status

    def gps(st: VehicleStatus) -> str:
        return f"GPS {st.gps_fix or 'not reported'}, {st.satellites or 0} satellites"

    tell(f"waiting up to {timeout_s:g} s for the vehicle's {_and([m.split(' ', 1)[1] for m in missing])} ({gps(status)})")
    deadline = time.monotonic() + timeout_s
    while missing and time.monotonic() < deadline:
        await asyncio.sleep(min(0.5, max(0.0, deadline - time.monotonic())))
        status = await read_status(link, timeout_s=min(1.5, max(0.2, deadline - time.monotonic())))
        missing = awaited(status)
    if missing:
        raise VehicleError(
            f"the vehicle still has no {' and no '.join(m.split(' ', 1)[1] for m in missing)} after {timeout_s:g} s "
            f"({gps(status)}): fly arms only a vehicle that knows where it is; check its GPS and position "
            "estimate (pso-mission status), or wait longer with --fix-timeout S"
        )
    return status


async def fly(
    link: VehicleLink,
    mission: Mission,
    options: FlightOptions = FlightOptions(),
    *,
    on_sample: Callable[[TelemetrySample, float], bool | None] | None = None,
    on_upload: Callable[[UploadReport], None] | None = None,
    on_status: Callable[[VehicleStatus], None] | None = None,
    on_event: Callable[[str], None] | None = None,
    watch=None,
    stop: asyncio.Event | None = None,
    verify_before_start: Callable | None = None,
    before_mission_start: Callable | None = None,
) -> FlightOutcome:
    """Fly ``mission`` on the vehicle behind ``link``; see the module docstring.

    ``on_sample(sample, distance_to_go_m)`` sees every telemetry sample and returns
    whether the requirement held there (None: unknown); those answers are what the hold
    is measured from. ``on_status`` gets the preflight status, ``on_event`` one line
    per event worth telling (waiting for the fix, a hold commanded, an interruption).
    ``watch`` is a
    :class:`~pso_mission.vehicle.clearance_watch.ClearanceWatch` (None: no obstacles known).
    ``verify_before_start(link, upload_report)`` is awaited right before the mission
    starts and raises :class:`VehicleError` if the vehicle's mission changed (default:
    :meth:`VehicleLink.verify_unchanged`). ``before_mission_start(link)`` is awaited once the
    vehicle is in the air and right before the mission starts (a fleet holds a vehicle
    there until its start keeps the planned separation).
    Raises :class:`VehicleError` when the preflight refuses or a step fails before the
    flight is under way.
    """
    tell = on_event or (lambda text: None)
    status = await _ready_status(link, options.fix_timeout_s, tell)
    if on_status is not None:
        on_status(status)
    problems = preflight_problems(status, mission, PreflightOptions(options.home_tolerance_m, options.in_air))
    if problems:
        raise VehicleError(problems[0] + (f" (and {len(problems) - 1} more problem(s))" if len(problems) > 1 else ""))
    flying = bool(status.armed) or status.on_ground is False
    stop = stop or asyncio.Event()

    state: dict[str, object] = {"report": None, "target_index": -1, "started": False}
    first: dict = {"sample": None, "before": None}  # the samples around the mission start
    min_clearance: list[float] = [math.inf] if watch is not None else []
    unjudged: dict = {"unjudged_legs": 0, "longest_unjudged_m": 0.0}  # the watch's long gaps
    # Items above the terrain (frame 10) are read over the plan's ground (#13).
    ground = watch.ground_amsl_m if watch is not None and watch.world.terrain is not None else None
    breach: list[str] = []

    async def body() -> FlightOutcome:
        report = await link.upload(mission, fence=options.fence)
        state["report"] = report
        if on_upload is not None:
            on_upload(report)
        items = report.items
        target_index = serving_index(items)
        state["target_index"] = target_index
        home = status.home or await link.home()
        if flying and watch is not None:
            rel_m = status.alt_rel_m if status.alt_rel_m is not None else status.position.alt_m - home.alt_m
            here = watch.to_enu(status.position.lat_deg, status.position.lon_deg, mission.home.alt_m + rel_m)
            route = route_from_here(here, items, mission.home, watch.origin, ground)
            if not watch.covers_route_enu(route):
                scope = watch.scope
                raise VehicleError(
                    f"the vehicle is in the air and the way from where it is through the mission leaves the region whose "
                    f"obstacles the plan carries (within {scope.margin_m:g} m of the planned flight; {scope.n_left_out} "
                    "obstacles left out): land it (pso-mission land) and fly from the ground, or re-plan from here with "
                    "plan --connect URL"
                )
            if watch.world.path_blocked(route):
                hits = watch.world.blocking_obstacles(route)
                raise VehicleError(
                    f"the vehicle is in the air and the way from where it is through the mission crosses "
                    f"obstacle(s) {hits} within the planned clearance: land it (pso-mission land) and fly from the ground, "
                    "or re-plan from here with plan --connect URL"
                )
        target_enu = _item_enu(items[target_index], home, ground)
        serve_vehicle_s = options.serve_s if options.serve_s is not None else (_mission_hold_s(items, target_index) or DEFAULT_SERVE_S)
        serve_wall_s = serve_vehicle_s / options.time_scale
        times: list[float] = []
        met: list[bool | None] = []
        off_since: float | None = None
        progress_mark: tuple[float, int, float] | None = None  # (distance to go, item, when)
        arrived_at: float | None = None
        last_enu: list = [None, -1]  # the previous airborne sample, plan frame, and its current item
        feed = SampleFeed(link, time_scale=options.time_scale)
        seen: dict = {"last": None, "togo": None}  # the last sample and its distance to go
        gap: dict = {"before": None, "until": None, "togo": None}  # the last pause in the telemetry

        def outcome(reached: bool, reason: str, *, cut_s: float | None = None, **kw) -> FlightOutcome:
            """``cut_s``: the samples after it are not this flight's (a restarted vehicle's)."""
            window_end = kw.pop("window_end", None)
            n = len(times) if cut_s is None else sum(1 for t in times if t <= cut_s)
            if window_end is None and arrived_at is not None:
                window_end = arrived_at + serve_wall_s
                if kw.get("link_lost"):  # the hold was measured as far as the telemetry went
                    window_end = min(window_end, max(arrived_at, times[n - 1] if n else arrived_at))
            window = None if arrived_at is None else (arrived_at, window_end)
            share = None
            if window is not None and window[1] > window[0] and all(m is not None for m in met[:n]):
                share = held_share(times[:n], [bool(m) for m in met[:n]], *window)
            return FlightOutcome(
                reached, reason, arrived_at, report, target_index, window, share, options.min_share,
                min_clearance[0] if min_clearance else None, bool(breach), None, status,
                samples_skipped=feed.skipped, last_sample_s=times[n - 1] if n else None, **unjudged,
                clock=feed.clock.name, **kw,
            )

        async def follow() -> FlightOutcome:
            nonlocal off_since, progress_mark, arrived_at
            import pymap3d

            while True:
                sample = await feed.next(options.link_timeout_s)
                last = seen["last"]
                if sample is None:
                    return outcome(
                        arrived_at is not None,
                        f"lost the link to the vehicle: no telemetry for {options.link_timeout_s:g} s; it was last "
                        f"seen {_last_seen(last, seen['togo'])}; what it does now is up to its own link-loss "
                        "failsafe",
                        link_lost=True,
                    )
                if last is not None and sample.time_s - last.time_s >= RESTART_GAP_S:
                    gap["before"], gap["until"], gap["togo"] = last, sample.time_s, seen["togo"]
                    last_enu[:] = [None, -1]  # the way flown across the pause is unknown
                before = gap["before"]
                if (before is not None and before.armed and before.in_air and not sample.armed
                        and sample.time_s - gap["until"] <= RESTART_WINDOW_S):
                    # No vehicle lands and disarms during a pause of a second or two in its
                    # telemetry: it restarted (or rebooted); what came since is not this flight's.
                    return outcome(
                        arrived_at is not None,
                        f"the vehicle restarted mid-flight: its telemetry paused for "
                        f"{gap['until'] - before.time_s:.1f} s and came back from a disarmed vehicle; "
                        f"it was last seen "
                        f"{_last_seen(before, gap['togo'])}",
                        link_lost=True, cut_s=before.time_s,
                    )
                togo = distance_to_go_m(sample, items, target_index, home, ground)
                seen["last"], seen["togo"] = sample, togo
                ok = on_sample(sample, togo) if on_sample is not None else None
                times.append(sample.time_s)
                met.append(None if ok is None else bool(ok))
                if watch is not None and sample.in_air and sample.armed:
                    # Heights from the vehicle's relative altitude over the planned home: the
                    # items are relative to home, whatever AMSL altitude the vehicle gives it.
                    here_enu = watch.to_enu(sample.lat_deg, sample.lon_deg, mission.home.alt_m + sample.alt_rel_m)
                    via = _passed_enu(items, last_enu[1], sample.mission_current, last_enu[0], watch, mission.home, ground)
                    reading = watch.judge_leg(last_enu[0], here_enu, via)
                    last_enu[:] = [here_enu, sample.mission_current]
                    min_clearance[0] = min(min_clearance[0], reading.clearance_m)
                    if reading.unjudged_m > 0:
                        unjudged["unjudged_legs"] += 1
                        unjudged["longest_unjudged_m"] = max(unjudged["longest_unjudged_m"], reading.unjudged_m)
                    if reading.too_close:
                        breach.append(
                            f"outside the region whose obstacles the plan carries (more than "
                            f"{watch.scope.margin_m - watch.search_m:g} m off the planned flight's hull): "
                            "obstacles the plan left out may be near"
                            if reading.obstacle == OUTSIDE_SCOPE else
                            f"{reading.clearance_m:.1f} m from {reading.source} "
                            f"(margin {watch.margin_m[0]:g} m sideways, {watch.margin_m[1]:g} m above)"
                        )
                        tell(f"clearance breach: the vehicle is {breach[0]}; commanding a hold")
                        doing = await _leave_vehicle(link, "hold")
                        return outcome(arrived_at is not None,
                                       f"clearance breach: {breach[0]}; the vehicle is {doing}",
                                       window_end=sample.time_s)
                if not state["started"]:
                    first["before"] = sample
                    continue
                if first["sample"] is None:
                    first["sample"] = sample
                if arrived_at is not None:
                    if sample.time_s - arrived_at >= serve_wall_s:
                        return outcome(True, "reached the serving point and held there")
                    continue
                e, n, u = pymap3d.geodetic2enu(
                    sample.lat_deg, sample.lon_deg, home.alt_m + sample.alt_rel_m, home.lat_deg, home.lon_deg, home.alt_m
                )
                near = math.dist((float(e), float(n), float(u)), target_enu) <= options.tolerance_m
                if sample.mission_current >= target_index and near:
                    arrived_at = sample.time_s
                    if serve_wall_s <= 0:
                        return outcome(True, "reached the serving point")
                    continue
                now = time.monotonic()
                if progress_mark is None or togo < progress_mark[0] - 0.5 or sample.mission_current != progress_mark[1]:
                    progress_mark = (togo, sample.mission_current, now)
                elif now - progress_mark[2] > options.stall_s:
                    return outcome(
                        False,
                        f"the vehicle made no progress for {options.stall_s:g} s on item {sample.mission_current} "
                        f"({togo:.0f} m to go)",
                    )
                if sample.flight_mode not in ("MISSION", "UNKNOWN") or not sample.armed:
                    off_since = off_since if off_since is not None else now
                    if now - off_since > options.off_mission_s:
                        mode = sample.flight_mode if sample.armed else "disarmed"
                        return outcome(False, f"the vehicle left the mission ({mode}) before the serving point")
                else:
                    off_since = None

        async def start() -> None:
            # Read the mission back right before the start (#12): another ground station or a
            # reboot in between would make the vehicle fly something else than was verified.
            if verify_before_start is not None:
                await verify_before_start(link, report)
            else:
                await link.verify_unchanged(report)
            # The flight's time-out runs from here: a fleet's vehicle waiting (in the gate) for
            # the vehicles it follows is not flying yet.
            deadline[0] = time.monotonic() + options.timeout_s
            if not flying:
                await link.arm_and_takeoff()
            if before_mission_start is not None:
                await before_mission_start(link)
            await link.start_mission()
            state["started"] = True

        # Until the start's read-back (or a fleet's gate) has passed, the time-out is that of
        # the read-back itself (a fleet's gate ends when its predecessors start or fail).
        deadline = [math.inf]
        watcher = asyncio.ensure_future(follow())
        starting = asyncio.ensure_future(start())
        try:
            # The watcher runs from here on: a vehicle that goes silent (or restarts) while it
            # is being armed and started ends the flight as well as one that does so later.
            while not watcher.done():
                if starting.done():
                    starting.result()  # a refusal raises here
                left_s = deadline[0] - time.monotonic()
                if left_s <= 0:
                    raise asyncio.TimeoutError
                waiting = {watcher} if starting.done() else {watcher, starting}
                await asyncio.wait(waiting, timeout=min(left_s, 1.0), return_when=asyncio.FIRST_COMPLETED)
            return watcher.result()
        except asyncio.TimeoutError:
            where = "reached and served" if arrived_at is None else "served for the whole hold"
            return FlightOutcome(
                arrived_at is not None, f"the serving point was not {where} within {options.timeout_s:g} s",
                arrived_at, report, target_index, None, None, options.min_share,
                min_clearance[0] if min_clearance else None, bool(breach), None, status,
                samples_skipped=feed.skipped, last_sample_s=times[-1] if times else None, **unjudged,
                clock=feed.clock.name,
            )
        finally:
            for task in (starting, watcher):
                task.cancel()
            await asyncio.gather(starting, watcher, return_exceptions=True)
            await feed.close()

    task = asyncio.ensure_future(body())
    stopper = asyncio.ensure_future(stop.wait())
    try:
        await asyncio.wait({task, stopper}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        stopper.cancel()
        await asyncio.gather(stopper, return_exceptions=True)
    if task.done():
        return _with_mission_start(task.result(), first)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    report = state["report"]
    armed = bool(link._state.get("armed")) or flying
    action = options.on_interrupt
    if not armed and not state["started"]:
        doing = "on the ground (it had not taken off)"
    else:
        doing = await _leave_vehicle(link, action)
    tell(f"interrupted: the vehicle is {doing}")
    return FlightOutcome(
        False, f"interrupted: the vehicle is {doing}", None, report, int(state["target_index"]), None, None,
        options.min_share, min_clearance[0] if min_clearance else None, bool(breach), action, status, **unjudged,
    )


def _with_mission_start(outcome: FlightOutcome, first: dict) -> FlightOutcome:
    """``outcome`` with the mission start's time, height and climb rate (issue #17's flight-time figures)."""
    start = first["sample"]
    if start is None:
        return outcome
    before = first["before"]
    climb = None
    if before is not None and start.time_s > before.time_s:
        climb = (start.alt_rel_m - before.alt_rel_m) / (start.time_s - before.time_s)
    return replace(outcome, mission_start_s=start.time_s, mission_start_alt_m=start.alt_rel_m, mission_start_climb_m_s=climb)
