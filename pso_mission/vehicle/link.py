"""The async vehicle link: connect, detect the autopilot, upload and verify, arm, start, watch.

The only ground-side module that talks to ``mavsdk`` (the native binding, 4.x). An
upload is reported as done only after a read-back matched (:func:`compare_items`).

Example (against ``pso-mission sim``)::

    async with await VehicleLink.connect("udpin://127.0.0.1:14540") as link:
        report = await link.upload(mission)
        await link.arm_and_takeoff()
        await link.start_mission()
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, field
from typing import AsyncIterator, Callable

from pso_mission.vehicle.connection import DEFAULT_CONNECT_URL  # where MAVSDK apps listen for PX4 SITL (re-exported)
from pso_mission.errors import InputError, VehicleError
from pso_mission.mavlink.autopilot import model_for
from pso_mission.mavlink.mission import Autopilot, MavCmd, Mission, MissionItem
from pso_mission.model.geodesy import GeoPoint

from .convert import from_mavsdk as _from_mavsdk
from .convert import to_mavsdk as _to_mavsdk
from .items import adapt_items, fence_items
from .mavsdk_setup import set_message_timeout
from .udp_ground import GroundUdp, udp_address

__all__ = ["DEFAULT_CONNECT_URL", "LinkOptions", "UploadReport", "TransferCounts", "TelemetrySample", "SampleClock", "VehicleLink"]



@dataclass(frozen=True)
class LinkOptions:
    """Timeouts (seconds, wall clock) and retry counts of the vehicle link.

    ``vehicle_timeout_s``: how long the vehicle waits for a stalled upload before it gives
    it up (default: the autopilot model's, PX4 5 s, ArduPilot 8 s); the link waits that
    long (plus a margin) before reading back an upload that was not acknowledged.
    ``message_timeout_s``: MAVSDK's time-out per message (default: MAVSDK's 0.5 s, or twice
    the vehicle's item re-request period if that is longer: ArduPilot re-requests a lost
    item only after 1 s, and MAVSDK gives an upload up after five silent time-outs).
    """

    connect_timeout_s: float = 20.0
    transfer_timeout_s: float = 60.0
    retries: int = 3
    retry_delay_s: float = 1.0
    arm_timeout_s: float = 60.0
    takeoff_timeout_s: float = 60.0
    mode_timeout_s: float = 10.0
    message_timeout_s: float | None = None
    #: Called once with a "waiting for a vehicle on URL ..." line when no heartbeat came
    #: within :data:`pso_mission.vehicle.connection.WAITING_AFTER_S` (the CLI prints it on stderr).
    on_waiting: Callable[[str], None] | None = field(default=None, compare=False)
    vehicle_timeout_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("connect_timeout_s", "transfer_timeout_s", "arm_timeout_s", "takeoff_timeout_s", "mode_timeout_s"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.retries < 1:
            raise InputError(f"retries must be at least 1, got {self.retries}")


@dataclass(frozen=True)
class UploadReport:
    """What was uploaded and read back; only built once the read-back matched.

    ``attempts``: mission uploads sent; ``read_backs``: downloads tried (mission and fence);
    ``download_retries``: downloads tried again after a refusal (DENIED, BUSY) or a loss.
    """

    autopilot: Autopilot
    items: tuple[MissionItem, ...]
    read_back: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...]
    fence_read_back: tuple[MissionItem, ...]
    attempts: int
    duration_s: float
    download_retries: int = 0
    read_backs: int = 1


@dataclass(frozen=True)
class TelemetrySample:
    """One position report with the state around it.

    ``time_s``: seconds since the watch began on the flight's clock (:class:`SampleClock`):
    the vehicle's own time of the report (GLOBAL_POSITION_INT ``time_boot_ms``) over the
    time scale, so that a ground that takes the reports late or in bursts does not move
    them; the ground's arrival clock only when the vehicle gives no time.
    ``vehicle_time_s``: that ``time_boot_ms`` in seconds (None: the vehicle gave none);
    ``arrival_s``: when the report reached the ground (wall seconds since the watch began).
    """

    time_s: float
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    alt_amsl_m: float
    mission_current: int
    mission_total: int
    armed: bool
    in_air: bool
    flight_mode: str
    vehicle_time_s: float | None = None
    arrival_s: float | None = None


class SampleClock:
    """The flight's clock: a report's vehicle time as seconds since the watch began.

    The first report with a vehicle time is put at its arrival; each later one at that
    point plus the vehicle time elapsed since, over ``time_scale`` (vehicle seconds per wall
    second, a simulator's speed-up): its spacing is the vehicle's, not the ground's. A
    vehicle time that goes back (a restart) puts the clock anew at that report's arrival.
    A report without vehicle time (``None``) takes its arrival. Never goes back.
    """

    def __init__(self, time_scale: float = 1.0) -> None:
        if not (math.isfinite(time_scale) and time_scale > 0):
            raise InputError(f"time_scale must be a positive number, got {time_scale!r}")
        self.time_scale = time_scale
        self._anchor: tuple[float, float] | None = None  # (clock s, vehicle s)
        self._last_s = -math.inf
        self._last_vehicle_s = -math.inf
        self.arrival_stamps = 0  # reports that took their arrival time
        self.vehicle_stamps = 0

    def stamp(self, arrival_s: float, vehicle_s: float | None) -> float:
        if vehicle_s is None:
            self.arrival_stamps += 1
            t = arrival_s
        else:
            self.vehicle_stamps += 1
            if self._anchor is None or vehicle_s < self._last_vehicle_s:
                self._anchor = (max(arrival_s, self._last_s), vehicle_s)
            self._last_vehicle_s = vehicle_s
            t = self._anchor[0] + (vehicle_s - self._anchor[1]) / self.time_scale
        self._last_s = max(self._last_s, t)
        return self._last_s

    @property
    def name(self) -> str:
        """``vehicle`` if every report so far had the vehicle's time, else ``arrival`` (or ``vehicle and arrival``)."""
        if self.arrival_stamps == 0:
            return "vehicle"
        return "arrival" if self.vehicle_stamps == 0 else "vehicle and arrival"

# Transfer results worth another try: a lost datagram, a vehicle still booting (ArduPilot
# answers NO_SPACE), a vehicle that gave up on a stalled transfer (CANCELLED), or one that
# got an item twice (ArduPilot answers INVALID_SEQUENCE to an item it did not ask for,
# e.g. after its own re-request crossed the ground's reply, and MAVSDK gives up on it).
_TRANSIENT = {
    "TIMEOUT", "BUSY", "PROTOCOL_ERROR", "TOO_MANY_MISSION_ITEMS", "ERROR", "NEXT", "UNKNOWN", "TRANSFER_CANCELLED",
    "INVALID_SEQUENCE",
}
# A download may also be refused while the vehicle is still receiving an upload: ArduPilot
# answers DENIED, MAVSDK reports BUSY for its own transfer still running.
_TRANSIENT_DOWNLOAD = _TRANSIENT | {"DENIED"}
# Upload results that are the vehicle's own answer ending its receive (NO_SPACE, CANCELLED):
# no receive of that attempt can still be open, so no quiet wait is needed.
_RECEIVE_ENDED = {"TOO_MANY_MISSION_ITEMS", "TRANSFER_CANCELLED"}
#: MAVSDK's own time-out per message.
MAVSDK_MESSAGE_TIMEOUT_S = 0.5
#: Added to the vehicle's receive time-out before a read-back after an unacknowledged upload.
QUIET_MARGIN_S = 1.0


@dataclass
class TransferCounts:
    """What a verified upload took: upload attempts, read-backs, and download tries refused or lost."""

    uploads: int = 0
    read_backs: int = 0
    download_retries: int = 0
    waits_s: float = 0.0


#: How long after a vehicle's first heartbeat the link listens for a second one with its id.
DUPLICATE_WINDOW_S = 1.2


def _refuse_duplicates(udp: GroundUdp, sysid: int, url: str) -> None:
    heard = udp.addresses(sysid)
    if len(heard) > 1:
        where = " and ".join(f"{h}:{p}" for h, p in heard)
        raise VehicleError(
            f"two vehicles answer as system {sysid} on {url} (from {where}): stop the one you do not mean "
            "(a forgotten 'pso-mission sim'?) or give it another system id (pso-mission sim --system-id N)"
        )


class VehicleLink:
    """A MAVSDK connection to one autopilot. Use :meth:`connect`; close with ``async with``."""

    def __init__(self, mavsdk, system, autopilot: Autopilot, url: str, options: LinkOptions) -> None:
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        self._mavsdk = mavsdk
        self._system = system
        self.autopilot = autopilot
        self.url = url
        self.options = options
        self._mission = MissionRawAsync(system)
        self._telemetry = TelemetryAsync(system)
        self._action = ActionAsync(system)
        self._direct = None  # MavlinkDirectAsync, made when first needed
        self._state: dict[str, object] = {"current": 0, "total": 0, "armed": False, "in_air": False, "mode": "UNKNOWN"}
        self._watchers: list[asyncio.Future] = []
        self._udp: GroundUdp | None = None
        self.system_id = 0
        self._timeout_set = MAVSDK_MESSAGE_TIMEOUT_S
        self._closed = False
        self._executor = None
        self._window_ends_s = 0.0  # when the listening for a second vehicle with this id is over

    @classmethod
    async def connect(cls, url: "str | Connection" = DEFAULT_CONNECT_URL, options: LinkOptions = LinkOptions()) -> "VehicleLink":
        """Open ``url`` (any form :func:`pso_mission.vehicle.connection.parse_connection` reads) and wait for a heartbeat."""
        from mavsdk import Autopilot as MavsdkAutopilot
        from mavsdk import ComponentType
        from mavsdk.asyncio import Configuration, Mavsdk

        from pso_mission.vehicle.connection import (
            Connection, check_device, first_autopilot, no_heartbeat_message, open_error_message, parse_connection,
        )

        conn = url if isinstance(url, Connection) else parse_connection(url)
        check_device(conn)
        url = conn.url
        # The binding runs its blocking calls on the loop's default executor; the link
        # owns that executor so that close() can wait for them before destroying MAVSDK.
        from concurrent.futures import ThreadPoolExecutor

        executor = ThreadPoolExecutor(thread_name_prefix="mavsdk-call")
        asyncio.get_running_loop().set_default_executor(executor)
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        if options.message_timeout_s is not None:
            set_message_timeout(mavsdk, options.message_timeout_s)
        udp: GroundUdp | None = None
        try:
            try:
                if udp_address(url) is not None:
                    # Our own socket, so that we see who sends what (two vehicles as one system id).
                    core = mavsdk._mavsdk
                    udp = GroundUdp(url, core.pass_received_raw_bytes)
                    core.subscribe_raw_bytes_to_be_sent(udp.send)
                    await mavsdk.add_any_connection("raw://")
                    udp.start()
                else:
                    await mavsdk.add_any_connection(url)
            except Exception as exc:
                raise VehicleError(open_error_message(conn, exc)) from exc
            system = await first_autopilot(mavsdk, conn, options.connect_timeout_s, on_waiting=options.on_waiting)
            if system is None:
                raise VehicleError(no_heartbeat_message(conn, options.connect_timeout_s))
            sysid = int(await system.get_system_id())
            window_ends_s = time.monotonic()
            if udp is not None:
                # A second vehicle with the same id heartbeats within a second of the first. The
                # link does not sit that second out here: it listens on while the command reads
                # and transfers, and waits for the rest of it only before it arms, commands or
                # reports (ensure_single_vehicle).
                first = udp.first_heartbeat_s(sysid)
                window_ends_s = (first if first is not None else time.monotonic()) + DUPLICATE_WINDOW_S
                _refuse_duplicates(udp, sysid, url)
            kind = await system.autopilot_type()
            autopilot = {
                MavsdkAutopilot.PX4: Autopilot.PX4,
                MavsdkAutopilot.ARDUPILOT: Autopilot.ARDUPILOT,
            }.get(kind, Autopilot.GENERIC)
            link = cls(mavsdk, system, autopilot, url, options)
            link._udp, link.system_id, link._window_ends_s = udp, sysid, window_ends_s
            link._executor = executor
            link._start_watchers()
            await link._request_rates()
            return link
        except BaseException:
            if udp is not None:
                udp.close()  # before MAVSDK goes: its reader feeds MAVSDK
            executor.shutdown(wait=True)
            mavsdk.destroy()
            raise

    #: Telemetry rates (Hz) asked of every autopilot: ArduPilot streams nothing unless
    #: asked, and PX4 honours the ask too (its position stream went from 48.8 to 5.0
    #: messages/s on v1.16.2, AUTOPILOT-NOTES). A few position reports per second are
    #: all ``fly`` needs; at PX4's default rate, sped-up SITL made MAVSDK drop callbacks.
    STREAM_RATES_HZ = {
        "position": 5.0, "home": 1.0, "in_air": 2.0, "landed_state": 2.0, "battery": 1.0, "gps_info": 1.0,
    }

    async def _request_rates(self) -> None:
        for name, rate_hz in self.STREAM_RATES_HZ.items():
            call = getattr(self._telemetry, f"set_rate_{name}")
            try:
                await asyncio.wait_for(call(rate_hz), self.options.mode_timeout_s)
            except Exception:
                pass  # a missing stream shows up later as a clear timeout

    # Public handles on the MAVSDK plugins, for the flight supervisor, status and commands.
    @property
    def telemetry(self):
        return self._telemetry

    @property
    def action(self):
        return self._action

    @property
    def mission_raw(self):
        return self._mission

    @property
    def mission_progress(self) -> tuple[int, int] | None:
        """(current item, item count) as last reported; None before any report."""
        return (int(self._state["current"]), int(self._state["total"])) if self._state.get("progress_seen") else None

    @property
    def armed(self) -> bool | None:
        """Armed, as last reported (None before any report)."""
        return self._state.get("armed") if self._state.get("armed_seen") else None

    async def close(self) -> None:
        """Close every MAVSDK object this link made, in order; idempotent.

        Watchers (subscriptions) first; then the blocking MAVSDK calls still running
        in the executor are waited for (one abandoned by a timeout completes within
        MAVSDK's own timeouts): destroying MAVSDK under a call that is waiting for its
        answer aborts the process; then the plugins, the system and MAVSDK itself
        (``Mavsdk.destroy`` releases its children first).
        """
        if self._closed:
            return
        self._closed = True
        for task in self._watchers:
            task.cancel()
        await asyncio.gather(*self._watchers, return_exceptions=True)
        self._watchers.clear()
        executor, self._executor = self._executor, None
        if executor is not None:
            from concurrent.futures import ThreadPoolExecutor

            executor.shutdown(wait=True)  # blocking calls still running end within MAVSDK's timeouts
            asyncio.get_running_loop().set_default_executor(ThreadPoolExecutor(thread_name_prefix="asyncio"))
        if self._udp is not None:
            self._udp.close()  # before MAVSDK goes: its reader feeds MAVSDK
        for plugin in (self._action, self._telemetry, self._mission, self._direct):
            inner = getattr(plugin, "_plugin", None)
            if inner is not None and hasattr(inner, "destroy"):
                inner.destroy()
        inner_system = getattr(self._system, "_system", None)
        if inner_system is not None and hasattr(inner_system, "destroy"):
            inner_system.destroy()
        self._mavsdk.destroy()

    def check_single_vehicle(self) -> None:
        """Raise :class:`VehicleError` if a second vehicle answered with this one's system id so far."""
        if self._udp is not None:
            _refuse_duplicates(self._udp, self.system_id, self.url)

    async def ensure_single_vehicle(self) -> None:
        """Wait out the rest of :data:`DUPLICATE_WINDOW_S` after the first heartbeat (nothing once
        it is over), then :meth:`check_single_vehicle`.

        Awaited before anything that acts on the vehicle or reports on it as one vehicle:
        arming, a mission start, a mode command, a verified upload, a status. Reads and
        transfers before it run during the window instead of after it.
        """
        if self._udp is None:
            return
        left_s = self._window_ends_s - time.monotonic()
        if left_s > 0:
            await asyncio.sleep(left_s)
        self.check_single_vehicle()

    async def __aenter__(self) -> "VehicleLink":
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    # -------------------------------------------------------------- transfers
    async def _attempt(self, what: str, make_call, cancel=None, transient=_TRANSIENT) -> tuple[bool, object]:
        """One MAVSDK transfer: (True, result), or (False, reason) for a transient failure.

        A refusal that another try cannot fix raises :class:`VehicleError` at once.
        """
        from mavsdk.plugins.mission_raw import MissionRawError

        timeout_s = self.options.transfer_timeout_s
        self.check_single_vehicle()
        try:
            return True, await asyncio.wait_for(make_call(), timeout_s)
        except asyncio.TimeoutError:
            if cancel is not None:
                try:
                    await asyncio.wait_for(cancel(), 2.0)
                except Exception:
                    pass
            return False, f"no answer within {timeout_s:g} s"
        except MissionRawError as exc:
            name = getattr(exc.result, "name", str(exc.result))
            if name not in transient:
                raise VehicleError(f"{what} rejected by the vehicle ({name})") from exc
            return False, f"vehicle answered {name}"

    def _message_timeout(self, *, uploading: bool) -> None:
        """MAVSDK's per-message time-out for the next transfer (unless the options fix one).

        While uploading, MAVSDK waits for the vehicle's next item request and gives up
        after five silent time-outs; ArduPilot re-requests a lost item only once a second,
        so with MAVSDK's 0.5 s most uploads over a lossy link would fail. Uploads get twice
        the vehicle's re-request period; downloads (where MAVSDK itself re-requests) keep 0.5 s.
        """
        if self.options.message_timeout_s is not None:
            return
        retry_s = model_for(self.autopilot).request_retry_s
        want = max(MAVSDK_MESSAGE_TIMEOUT_S, 2.0 * retry_s) if uploading else MAVSDK_MESSAGE_TIMEOUT_S
        if want != self._timeout_set:
            set_message_timeout(self._mavsdk, want)
            self._timeout_set = want

    async def _download(self, what: str, download, counts: TransferCounts) -> tuple[tuple[MissionItem, ...] | None, str]:
        """Read the vehicle's list back, retrying refusals (DENIED, BUSY) and losses; (items or None, last reason)."""
        opts = self.options
        last = "no attempt"
        self._message_timeout(uploading=False)
        for attempt in range(1, opts.retries + 1):
            counts.read_backs += 1
            got, value = await self._attempt(
                f"{what} download", download, self._mission.cancel_mission_download, _TRANSIENT_DOWNLOAD
            )
            if got:
                return tuple(_from_mavsdk(r) for r in value), ""
            last = f"download: {value}"
            if attempt < opts.retries:
                counts.download_retries += 1
                await asyncio.sleep(opts.retry_delay_s)
        return None, last

    @property
    def quiet_s(self) -> float:
        """How long after an unacknowledged upload any receive of it on the vehicle has surely ended."""
        if self.options.vehicle_timeout_s is not None:
            return self.options.vehicle_timeout_s + QUIET_MARGIN_S
        return model_for(self.autopilot).receive_timeout_s + QUIET_MARGIN_S

    async def _upload_verified(
        self, what: str, items: tuple[MissionItem, ...], upload, download, counts: TransferCounts
    ) -> tuple[MissionItem, ...]:
        """Upload ``items`` and read them back until they match; the read-back.

        No false success, by construction (docs/bridge.md, "Why verified means verified"):
        a read-back is trusted only if no receive of ours can still change the vehicle's
        store after it was answered. After an acknowledged upload that holds at once (the
        vehicle stored the list before it acknowledged, and our download starts after the
        acknowledgement). After an unacknowledged one we first wait out the vehicle's
        receive time-out (:attr:`quiet_s`), so whatever it does with a partial upload
        (discard it, keep it, or store it late) has been done. An acknowledged upload that
        reads back differently is an error at once: sending it again cannot change that.
        """
        opts = self.options
        raw = [_to_mavsdk(i) for i in items]
        last = "no attempt"
        for attempt in range(1, opts.retries + 1):
            counts.uploads += 1
            self._message_timeout(uploading=True)
            acked, value = await self._attempt(f"{what} upload", lambda: upload(raw), self._mission.cancel_mission_upload)
            if not acked:
                last = value
                if not any(value.endswith(name) for name in _RECEIVE_ENDED):
                    await asyncio.sleep(self.quiet_s)
                    counts.waits_s += self.quiet_s
            read_back, why = await self._download(what, download, counts)
            if read_back is None:
                last = f"{last}; {why}" if not acked else why
            else:
                problems = model_for(self.autopilot).compare(items, read_back)
                if not problems:
                    return read_back
                if acked:
                    raise VehicleError(
                        f"{what} read back from the vehicle differs from the upload ({len(problems)} "
                        f"difference(s)): {problems[0]}"
                    )
                last = f"{last}; read-back differs ({problems[0]})"
            if attempt < opts.retries:
                await asyncio.sleep(opts.retry_delay_s)
        raise VehicleError(f"{what} upload not verified after {opts.retries} attempt(s): {last}")

    async def _transfer(self, what: str, make_call, cancel=None):
        """Run a transfer with the retries; return (result, attempts) or raise VehicleError."""
        opts = self.options
        last = "no attempt"
        for attempt in range(1, opts.retries + 1):
            ok, value = await self._attempt(what, make_call, cancel, _TRANSIENT_DOWNLOAD)
            if ok:
                return value, attempt
            last = value
            if attempt < opts.retries:
                await asyncio.sleep(opts.retry_delay_s)
        raise VehicleError(f"{what} failed after {opts.retries} attempt(s): {last}")

    async def download_mission(self) -> tuple[MissionItem, ...]:
        raw, _ = await self._transfer(
            "mission download", self._mission.download_mission, self._mission.cancel_mission_download
        )
        await self.ensure_single_vehicle()  # the items may be two vehicles' otherwise
        return tuple(_from_mavsdk(r) for r in raw)

    async def download_fence(self) -> tuple[MissionItem, ...]:
        raw, _ = await self._transfer(
            "fence download", self._mission.download_geofence, self._mission.cancel_mission_download
        )
        await self.ensure_single_vehicle()
        return tuple(_from_mavsdk(r) for r in raw)

    async def upload(self, mission: Mission, *, fence: bool = False) -> UploadReport:
        """Adapt, upload, read back and compare; raise :class:`VehicleError` unless they match."""
        start = time.monotonic()
        items = adapt_items(mission, self.autopilot)
        if not items:
            raise InputError("the mission has no items to upload")
        fence_sent: tuple[MissionItem, ...] = ()
        if fence:
            fence_sent = fence_items(mission.fence)
            if not fence_sent:
                raise InputError("--fence given but the mission has no fence zones")
        counts = TransferCounts()
        await self.ensure_single_vehicle()  # write into no vehicle while a second one may answer with its id
        read_back = await self._upload_verified(
            "mission", items, self._mission.upload_mission, self._mission.download_mission, counts
        )
        mission_uploads = counts.uploads
        fence_back: tuple[MissionItem, ...] = ()
        if fence:
            fence_back = await self._upload_verified(
                "fence", fence_sent, self._mission.upload_geofence, self._mission.download_geofence, counts
            )
        return UploadReport(
            self.autopilot, items, read_back, fence_sent, fence_back, mission_uploads, time.monotonic() - start,
            download_retries=counts.download_retries, read_backs=counts.read_backs,
        )

    async def verify_unchanged(self, report: UploadReport) -> tuple[MissionItem, ...]:
        """Read the mission (and the fence, if it was uploaded) back now and compare with ``report``.

        For ``fly``, right before it starts the mission: raises :class:`VehicleError` if the
        vehicle no longer holds what was verified (another ground station uploaded, the
        vehicle rebooted, or the read-back fails). Returns the mission read back.
        """
        counts = TransferCounts()
        checks = [("mission", report.items, self._mission.download_mission)]
        if report.fence:
            checks.append(("fence", report.fence, self._mission.download_geofence))
        mission_back: tuple[MissionItem, ...] = ()
        for what, sent, download in checks:
            read_back, why = await self._download(what, download, counts)
            if read_back is None:
                raise VehicleError(f"could not read the {what} back before the start ({why}): not starting")
            problems = model_for(self.autopilot).compare(sent, read_back)
            if problems:
                raise VehicleError(
                    f"the vehicle's {what} changed since it was uploaded and verified ({len(problems)} "
                    f"difference(s), first: {problems[0]}): not starting"
                )
            if what == "mission":
                mission_back = read_back
        return mission_back

    # -------------------------------------------------------------- parameters
    async def read_params(self, names, timeout_s: float = 3.0) -> dict[str, float]:
        """The vehicle's values of the parameters ``names`` (floats, or integers as floats).

        A parameter the vehicle does not have, or does not answer within ``timeout_s``,
        is left out: the caller falls back on its defaults (issue #17: the flight-time
        model reads the navigation limits this way, :data:`pso_mission.mavlink.flighttime.PARAM_NAMES`).
        """
        from mavsdk.asyncio.plugins.param import ParamAsync

        param = ParamAsync(self._system)
        values: dict[str, float] = {}
        try:
            for name in names:
                for getter in (param.get_param_float, param.get_param_int):
                    try:
                        value = await asyncio.wait_for(getter(name), timeout_s)
                    except asyncio.TimeoutError:
                        break
                    except Exception as exc:  # WRONG_TYPE: try the other getter; else give up on it
                        if "WRONG_TYPE" in str(getattr(exc, "_result", exc)) or "TYPE" in str(exc):
                            continue
                        break
                    values[name] = float(value)
                    break
        finally:
            try:
                param.destroy()
            except Exception:
                pass
        return values

    async def flight_limits(self):
        """The flight-time model's limits from this vehicle's own parameters (defaults where missing)."""
        from pso_mission.mavlink.flighttime import PARAM_NAMES, limits_from_params

        params = await self.read_params(PARAM_NAMES[self.autopilot])
        source = "vehicle" if params else "defaults: the vehicle answered no parameter"
        return limits_from_params(self.autopilot, params, source=source)

    # -------------------------------------------------------------- state
    async def home(self, timeout_s: float | None = None) -> GeoPoint:
        """The vehicle's home position (AMSL altitude)."""
        timeout_s = timeout_s or self.options.connect_timeout_s
        cached = self._state.get("home")
        if cached is not None:
            return cached
        try:
            home = await asyncio.wait_for(self._first(self._telemetry.subscribe_home()), timeout_s)
        except asyncio.TimeoutError:
            raise VehicleError(f"the vehicle reported no home position within {timeout_s:g} s") from None
        if not (math.isfinite(home.latitude_deg) and math.isfinite(home.longitude_deg)):
            raise VehicleError("the vehicle's home position is not set yet")
        return GeoPoint(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)

    async def position(self, timeout_s: float | None = None) -> GeoPoint:
        """The vehicle's current position (AMSL altitude)."""
        timeout_s = timeout_s or self.options.connect_timeout_s
        try:
            pos = await asyncio.wait_for(self._first(self._telemetry.subscribe_position()), timeout_s)
        except asyncio.TimeoutError:
            raise VehicleError(f"the vehicle reported no position within {timeout_s:g} s") from None
        return GeoPoint(pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m)

    @staticmethod
    async def _first(agen):
        """The first position-like value that is set: finite and not the (0, 0) placeholder.

        Seen on PX4 SITL: before its home is set, PX4 reports a home at 0 N, 0 E.
        """
        try:
            async for value in agen:
                if hasattr(value, "latitude_deg"):
                    lat, lon = value.latitude_deg, value.longitude_deg
                    if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0.0 and lon == 0.0):
                        continue
                return value
        finally:
            await agen.aclose()

    async def arm_and_takeoff(self, min_alt_rel_m: float = 1.0) -> None:
        """Arm, take off (GUIDED on ArduPilot, TAKEOFF on PX4) and wait until airborne."""
        from mavsdk.plugins.action import ActionError

        opts = self.options
        await self.ensure_single_vehicle()
        # Mode, arm and takeoff are retried together: ArduPilot refuses GUIDED until it has
        # a position, and disarms itself a few seconds after an arm without a takeoff.
        deadline = time.monotonic() + opts.arm_timeout_s
        step = "arming"
        while True:
            try:
                step = "the mode change before arming"
                await self._mode_for_arming()
                step = "arming"
                await asyncio.wait_for(self._action.arm(), opts.mode_timeout_s)
                step = "takeoff"
                await asyncio.wait_for(self._action.takeoff(), opts.mode_timeout_s)
                break
            except (ActionError, VehicleError, asyncio.TimeoutError) as exc:
                if time.monotonic() >= deadline:
                    reason = getattr(getattr(exc, "result", None), "name", None) or str(exc) or "no answer"
                    said = self._state.get("status_text")
                    said = f" (the vehicle said: {said})" if said else ""
                    raise VehicleError(f"{step} refused by the vehicle for {opts.arm_timeout_s:g} s: {reason}{said}") from exc
            await asyncio.sleep(opts.retry_delay_s)

        async def airborne() -> None:
            agen = self._telemetry.subscribe_position()
            try:
                async for pos in agen:
                    if pos.relative_altitude_m >= min_alt_rel_m:
                        return
            finally:
                await agen.aclose()

        try:
            await asyncio.wait_for(airborne(), opts.takeoff_timeout_s)
        except asyncio.TimeoutError:
            raise VehicleError(
                f"the vehicle did not climb to {min_alt_rel_m:g} m within {opts.takeoff_timeout_s:g} s of takeoff"
            ) from None

    #: The flight modes (MAVSDK names) in which MAVSDK's ``arm()`` first switches to hold.
    _HOLD_BEFORE_ARM = ("MISSION", "RETURN_TO_LAUNCH", "LAND")

    async def _mode_for_arming(self) -> None:
        """Put the vehicle in a mode it can arm and take off in, as its autopilot model says.

        ArduPilot: its ``launch_mode`` (GUIDED). A vehicle that landed stays in RTL or
        LAND, where MAVSDK's ``arm()`` first asks for hold, which MAVSDK sends to
        ArduCopter as BRAKE, and ArduCopter refuses to arm in BRAKE ("Arm: BRAKE mode not
        armable", seen on SITL after every landing). GUIDED arms from a ground station and
        is where MAVSDK's takeoff goes anyway.

        PX4 and others: hold, if in mission, return or land mode. MAVSDK's ``arm()``
        does this itself, but when the vehicle refuses that mode change MAVSDK 4.1 reports
        the arm result twice (``set_flight_mode_async``'s callback reports the failure and
        still sends the arm command), which aborts the process with ``std::future_error``:
        the second ``fly`` on a vehicle still in mission mode did. Done here, a refusal is
        one clear error.
        """
        from .commands import hold

        launch_mode = model_for(self.autopilot).launch_mode
        if launch_mode is not None:
            await self._set_custom_mode(launch_mode)
            return
        mode = await self._first_mode()
        if mode in self._HOLD_BEFORE_ARM:
            await hold(self)

    async def _set_custom_mode(self, custom_mode: int) -> None:
        """DO_SET_MODE to the autopilot's ``custom_mode``; wait until MAVSDK no longer sees a mode its arm() would change."""
        import json

        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        if self._direct is None:
            self._direct = MavlinkDirectAsync(self._system)
        fields = {
            "target_system": self.system_id, "target_component": 1, "command": int(MavCmd.DO_SET_MODE),
            "confirmation": 0, "param1": 1.0, "param2": float(custom_mode),  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            "param3": 0.0, "param4": 0.0, "param5": 0.0, "param6": 0.0, "param7": 0.0,
        }
        message = MavlinkMessage("COMMAND_LONG", 0, 0, self.system_id, 1, json.dumps(fields))
        timeout_s = self.options.mode_timeout_s
        try:
            ack = await asyncio.wait_for(self._direct.send_command(message), timeout_s)
        except asyncio.TimeoutError:
            raise VehicleError(f"no answer to the mode change within {timeout_s:g} s") from None
        except Exception as exc:  # MavlinkDirectError: no final answer
            raise VehicleError(f"no answer to the mode change: {exc}") from exc
        result = json.loads(ack.fields_json or "{}").get("result")
        if result != 0:
            raise VehicleError(f"the vehicle refused mode {custom_mode} (MAV_RESULT {result})")
        deadline = time.monotonic() + timeout_s
        while (await self._first_mode()) in self._HOLD_BEFORE_ARM:
            if time.monotonic() >= deadline:
                raise VehicleError(f"the vehicle accepted mode {custom_mode} but still reports its old mode")
            await asyncio.sleep(0.2)

    async def _first_mode(self, timeout_s: float = 2.0) -> str | None:
        agen = self._telemetry.subscribe_flight_mode()
        try:
            mode = await asyncio.wait_for(agen.__anext__(), timeout_s)
            return getattr(mode, "name", str(mode))
        except (asyncio.TimeoutError, StopAsyncIteration):
            return None
        finally:
            await agen.aclose()

    async def start_mission(self) -> None:
        """Start the mission and confirm the vehicle really is in mission mode.

        PX4 acknowledges the start even when it refuses the mission (AUTOPILOT-NOTES),
        so the flight mode is watched, not just the answer.

        The mission starts at its first item. PX4 resumes at its current item, which an
        upload of the same mission does not reset (the autopilot model's
        ``current_after_upload``): after a flight that ended early (a hold, then a return),
        it would skip the first legs and cut straight to a later waypoint. So where the
        model says the start would not begin at item 0 (``start_seq``), item 0 is made
        current first, and only then: on PX4 v1.16.2 SITL, with the set before every
        start, three starts in 44 were acknowledged and then not entered, with no message
        (the set republishes the mission, which PX4's navigator checks again; the likely
        cause, not proven).
        """
        from mavsdk.plugins.mission_raw import MissionRawError
        from mavsdk.plugins.telemetry import FlightMode

        await self.ensure_single_vehicle()
        model = model_for(self.autopilot)
        if not model.resets_mission_on_disarm:
            # The vehicle's current item, as it reports it (MAVSDK knows a mission's progress
            # only once reported, and sets an item only then).
            deadline = time.monotonic() + self.options.mode_timeout_s
            while self.mission_progress is None and time.monotonic() < deadline:
                await asyncio.sleep(0.1)
            current, total = self.mission_progress or (1, 0)  # unknown: set it
        if not model.resets_mission_on_disarm and (total == 0 or model.start_seq(current, total) != 0):
            try:
                await asyncio.wait_for(self._mission.set_current_mission_item(0), self.options.mode_timeout_s)
            except MissionRawError as exc:
                raise VehicleError(f"the vehicle refused to restart the mission at its first item: {exc.result.name}") from exc
            except asyncio.TimeoutError:
                raise VehicleError("no answer when setting the mission's first item as current") from None
        try:
            await asyncio.wait_for(self._mission.start_mission(), self.options.mode_timeout_s)
        except MissionRawError as exc:
            raise VehicleError(f"the vehicle refused to start the mission: {exc.result.name}") from exc
        except asyncio.TimeoutError:
            raise VehicleError("no answer to the mission start command") from None

        async def in_mission() -> None:
            agen = self._telemetry.subscribe_flight_mode()
            try:
                async for mode in agen:
                    if mode == FlightMode.MISSION:
                        return
            finally:
                await agen.aclose()

        try:
            await asyncio.wait_for(in_mission(), self.options.mode_timeout_s)
        except asyncio.TimeoutError:
            raise VehicleError(
                f"the vehicle accepted the mission start but did not enter mission mode within "
                f"{self.options.mode_timeout_s:g} s (invalid mission, or a fence violation?)"
            ) from None

    def _start_watchers(self) -> None:
        """Follow progress, arming, air and mode for the link's life (MAVSDK reports changes only)."""
        state = self._state

        async def follow(agen, update) -> None:
            try:
                async for value in agen:
                    update(value)
            finally:
                await agen.aclose()

        def on_home(h) -> None:
            # Only a set home: PX4 reports 0 N 0 E before it has one (AUTOPILOT-NOTES).
            lat, lon = h.latitude_deg, h.longitude_deg
            if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0.0 and lon == 0.0):
                state["home"] = GeoPoint(lat, lon, h.absolute_altitude_m)

        def on_progress(p) -> None:
            state["current"], state["total"], state["progress_seen"] = int(p.current), int(p.total), True

        self._watchers = [
            asyncio.ensure_future(follow(self._mission.subscribe_mission_progress(), on_progress)),
            asyncio.ensure_future(follow(self._telemetry.subscribe_armed(), lambda v: state.update(armed=bool(v), armed_seen=True))),
            asyncio.ensure_future(follow(self._telemetry.subscribe_in_air(), lambda v: state.update(in_air=bool(v)))),
            asyncio.ensure_future(follow(self._telemetry.subscribe_home(), on_home)),
            # The vehicle's last words (ArduPilot says why it refuses to arm).
            asyncio.ensure_future(follow(self._telemetry.subscribe_status_text(), lambda t: state.update(status_text=t.text))),
            asyncio.ensure_future(
                follow(self._telemetry.subscribe_flight_mode(), lambda v: state.update(mode=getattr(v, "name", str(v))))
            ),
        ]

    async def samples(self, clock: "SampleClock | None" = None) -> AsyncIterator[TelemetrySample]:
        """One :class:`TelemetrySample` per GLOBAL_POSITION_INT of this vehicle, until the caller stops.

        Read raw (MAVSDK's mavlink_direct), for the report's ``time_boot_ms``: its time on the
        vehicle's clock, stamped by ``clock`` (default: a :class:`SampleClock` at scale 1).
        MAVSDK's position comes from that message as well, at the rate set for it.
        """
        import json

        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync

        state = self._state
        clock = clock or SampleClock()
        start = time.monotonic()
        if self._direct is None:
            self._direct = MavlinkDirectAsync(self._system)
        messages = self._direct.subscribe_message("GLOBAL_POSITION_INT")
        try:
            async for msg in messages:
                arrival_s = time.monotonic() - start
                if self.system_id and msg.system_id != self.system_id:
                    continue
                try:
                    f = json.loads(msg.fields_json or "{}")
                    lat, lon = int(f["lat"]) / 1e7, int(f["lon"]) / 1e7
                    alt_amsl_m, alt_rel_m = int(f["alt"]) / 1000.0, int(f["relative_alt"]) / 1000.0
                    boot_ms = int(f.get("time_boot_ms") or 0)
                except (ValueError, TypeError, KeyError):
                    continue
                vehicle_s = boot_ms / 1000.0 if boot_ms > 0 else None
                yield TelemetrySample(
                    time_s=clock.stamp(arrival_s, vehicle_s),
                    lat_deg=lat,
                    lon_deg=lon,
                    alt_rel_m=alt_rel_m,
                    alt_amsl_m=alt_amsl_m,
                    mission_current=state["current"],
                    mission_total=state["total"],
                    armed=state["armed"],
                    in_air=state["in_air"],
                    flight_mode=state["mode"],
                    vehicle_time_s=vehicle_s,
                    arrival_s=arrival_s,
                )
        finally:
            await messages.aclose()
