"""The vehicle link: connect, detect the autopilot, adapt, upload, verify, fly, watch.

The only ground-side module that imports ``mavsdk`` (the native binding, 4.x). A
:class:`~pso_mission.mission.Mission` is autopilot-neutral; :func:`adapt_items` turns
it into the exact MISSION_ITEM_INT list one autopilot accepts (ArduPilot: seq 0 is
home, takeoff first; PX4: ``DO_CHANGE_SPEED``/RTL in frame 2, no splines, hold in
frame 3), and :func:`compare_items` checks a read-back against it field by field,
looking only at what that autopilot stores (AUTOPILOT-NOTES.md). An upload is
reported as done only after such a read-back matched.

Example (against ``pso-mission sim``)::

    async with await VehicleLink.connect("udpin://127.0.0.1:14540") as link:
        report = await link.upload(mission)
        await link.arm_and_takeoff()
        await link.start_mission()
"""

from __future__ import annotations

import asyncio
import math
import struct
import time
from dataclasses import dataclass, fields, replace
from typing import AsyncIterator, Sequence

from pso_mission.errors import InputError, VehicleError
from pso_mission.mission import (
    Autopilot,
    FenceZone,
    GeoPoint,
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    MissionType,
    deg_to_e7,
)

__all__ = [
    "DEFAULT_CONNECT_URL",
    "LinkOptions",
    "UploadReport",
    "TelemetrySample",
    "VehicleLink",
    "adapt_items",
    "fence_items",
    "compare_items",
    "serving_index",
    "FlightOutcome",
    "fly",
    "distance_to_go_m",
    "quiet_mavsdk",
    "set_message_timeout",
    "upload_mission",
    "read_home",
]

#: Where MAVSDK apps listen for PX4 SITL (and ``pso-mission sim``).
DEFAULT_CONNECT_URL = "udpin://127.0.0.1:14540"

_POSITIONAL = (
    MavCmd.NAV_WAYPOINT,
    MavCmd.NAV_SPLINE_WAYPOINT,
    MavCmd.NAV_LOITER_UNLIM,
    MavCmd.NAV_LOITER_TIME,
    MavCmd.NAV_LOITER_TURNS,
    MavCmd.NAV_TAKEOFF,
    MavCmd.NAV_LAND,
)
_ITEM_FIELDS = tuple(f.name for f in fields(MissionItem))


@dataclass(frozen=True)
class LinkOptions:
    """Timeouts (seconds, wall clock) and retry counts of the vehicle link."""

    connect_timeout_s: float = 20.0
    transfer_timeout_s: float = 60.0
    retries: int = 3
    retry_delay_s: float = 1.0
    arm_timeout_s: float = 60.0
    takeoff_timeout_s: float = 60.0
    mode_timeout_s: float = 10.0
    message_timeout_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("connect_timeout_s", "transfer_timeout_s", "arm_timeout_s", "takeoff_timeout_s", "mode_timeout_s"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.retries < 1:
            raise InputError(f"retries must be at least 1, got {self.retries}")


@dataclass(frozen=True)
class UploadReport:
    """What was uploaded and read back; only built once the read-back matched."""

    autopilot: Autopilot
    items: tuple[MissionItem, ...]
    read_back: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...]
    fence_read_back: tuple[MissionItem, ...]
    attempts: int
    duration_s: float


@dataclass(frozen=True)
class TelemetrySample:
    """One position report with the state around it. ``time_s`` is wall clock since the watch began."""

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


# ---------------------------------------------------------------------- pure part
def _positional(item: MissionItem) -> bool:
    return item.command in _POSITIONAL and not (item.x == 0 and item.y == 0)


def adapt_items(mission: Mission, autopilot: Autopilot) -> tuple[MissionItem, ...]:
    """The MISSION_ITEM_INT list to upload to ``autopilot``: seq 0..n-1, first item current.

    ArduPilot: a home item (frame 0, AMSL) is seq 0, and a takeoff item comes first after
    it (one is inserted at the first waypoint's altitude if the mission has none).
    PX4 and generic: ``DO_CHANGE_SPEED`` and RTL go to frame 2, splines become plain
    waypoints, an unlimited loiter in frame 2 gets frame 3 and the previous position.
    Terrain frames are refused (``InputError``): neither autopilot is given terrain data.

    >>> from pso_mission.mission import GeoPoint, Mission
    >>> adapt_items(Mission(items=(), home=GeoPoint(0, 0)), Autopilot.PX4)
    ()
    """
    items = [replace(i, mission_type=MissionType.MISSION) for i in mission.items]
    for item in items:
        if item.frame in (MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT):
            raise InputError(
                f"mission item {item.seq} uses a terrain frame ({int(item.frame)}), which pso-mission "
                "does not upload: use frame 3 (relative to home)"
            )
    if autopilot is Autopilot.ARDUPILOT:
        if items and items[0].command != MavCmd.NAV_TAKEOFF:
            first = next((i for i in items if _positional(i)), None)
            alt_m = first.z if first is not None else 10.0
            items.insert(0, MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_TAKEOFF, z=alt_m))
        if items:
            home = mission.home
            items.insert(
                0,
                MissionItem(
                    0, MavFrame.GLOBAL, MavCmd.NAV_WAYPOINT,
                    x=deg_to_e7(home.lat_deg), y=deg_to_e7(home.lon_deg), z=float(home.alt_m),
                ),
            )
    else:
        last_position: tuple[int, int] | None = None
        adapted = []
        for item in items:
            if item.command in (MavCmd.DO_CHANGE_SPEED, MavCmd.NAV_RETURN_TO_LAUNCH):
                item = replace(item, frame=MavFrame.MISSION)
            elif item.command == MavCmd.NAV_SPLINE_WAYPOINT:
                item = replace(item, command=MavCmd.NAV_WAYPOINT)
            elif item.command == MavCmd.NAV_LOITER_UNLIM and item.frame == MavFrame.MISSION:
                x, y = (item.x, item.y) if (item.x or item.y) else (last_position or (0, 0))
                item = replace(item, frame=MavFrame.GLOBAL_RELATIVE_ALT, x=x, y=y)
            elif item.command == MavCmd.NAV_TAKEOFF and item.x == 0 and item.y == 0:
                # ArduPilot reads 0, 0 as "here"; PX4 SITL flew off towards 0 N, 0 E
                # ("First waypoint far away from home") and refused the mission: take off at home.
                item = replace(item, x=deg_to_e7(mission.home.lat_deg), y=deg_to_e7(mission.home.lon_deg))
            if _positional(item):
                last_position = (item.x, item.y)
            adapted.append(item)
        items = adapted
    return tuple(
        replace(item, seq=seq, current=1 if seq == 0 else 0) for seq, item in enumerate(items)
    )


def fence_items(fence: Sequence[FenceZone]) -> tuple[MissionItem, ...]:
    """Fence zones as MISSION_ITEM_INTs of mission type FENCE (frame 0, as QGC sends them).

    >>> z = FenceZone(inclusion=False, center_deg=(47.0, 8.0), radius_m=20.0)
    >>> [(i.command.name, i.param1) for i in fence_items([z])]
    [('NAV_FENCE_CIRCLE_EXCLUSION', 20.0)]
    """
    out: list[MissionItem] = []
    for zone in fence:
        if zone.is_circle:
            if not zone.radius_m > 0:
                raise InputError(f"fence circle radius must be positive, got {zone.radius_m}")
            cmd = MavCmd.NAV_FENCE_CIRCLE_INCLUSION if zone.inclusion else MavCmd.NAV_FENCE_CIRCLE_EXCLUSION
            lat, lon = zone.center_deg
            out.append(
                MissionItem(len(out), MavFrame.GLOBAL, cmd, param1=float(zone.radius_m),
                            x=deg_to_e7(lat), y=deg_to_e7(lon), mission_type=MissionType.FENCE)
            )
        else:
            if len(zone.vertices_deg) < 3:
                raise InputError(f"fence polygon needs at least 3 vertices, got {len(zone.vertices_deg)}")
            cmd = (
                MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION if zone.inclusion
                else MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            )
            for lat, lon in zone.vertices_deg:
                out.append(
                    MissionItem(len(out), MavFrame.GLOBAL, cmd, param1=float(len(zone.vertices_deg)),
                                x=deg_to_e7(lat), y=deg_to_e7(lon), mission_type=MissionType.FENCE)
                )
    return tuple(replace(i, current=0) for i in out)


def _f32(value: float) -> object:
    """A float as MAVLink carries it (float32); NaN compares equal to NaN."""
    value = float(value)
    if math.isnan(value):
        return "nan"
    return struct.unpack("<f", struct.pack("<f", value))[0]


# ArduPilot's AP_Mission::stored_in_location(): commands that keep a position.
_APM_LOCATION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 92, 94, 179, 188, 189, 191, 195, 201})


def _u16(value: float) -> float:
    """A float parameter stored in ArduPilot's 16-bit ``p1`` (C truncation)."""
    value = float(value)
    return float(math.trunc(value)) if math.isfinite(value) and 0.0 <= value < 65536.0 else 0.0


def _ardupilot_copter_view(item: MissionItem) -> dict[str, object] | None:
    """How ArduCopter reports a mission item it stored, per command (AP_Mission.cpp).

    It keeps altitude in integer centimetres (truncated), a few parameters per command
    (often in a 16-bit integer), no frame for commands without a position, and
    autocontinue always 1. None for commands not modelled here.
    """
    import numpy as np

    cmd = int(item.command)
    p = [float(item.param1), float(item.param2), float(item.param3), float(item.param4)]
    out = [0.0, 0.0, 0.0, 0.0]
    if cmd in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_SPLINE_WAYPOINT, MavCmd.NAV_TAKEOFF):
        out[0] = _u16(p[0])
    elif cmd == MavCmd.NAV_LAND:
        out[0] = _u16(p[0])
        out[3] = -1.0 if (not math.isnan(p[3]) and p[3] < 0) else 1.0
    elif cmd == MavCmd.NAV_LOITER_UNLIM:
        out[2] = _u16(abs(p[2])) * (-1.0 if p[2] < 0 else 1.0)
    elif cmd == MavCmd.NAV_LOITER_TIME:
        out[0] = _u16(p[0])
        out[2] = -1.0 if p[2] < 0 else 1.0
        out[3] = 1.0 if p[3] > 0 else 0.0
    elif cmd == MavCmd.DO_CHANGE_SPEED:
        speed_type = p[0] if math.isfinite(p[0]) and 0.0 <= p[0] < 256.0 else 0.0
        out[:3] = [float(math.trunc(speed_type)), p[1], p[2]]
    elif cmd != MavCmd.NAV_RETURN_TO_LAUNCH:
        return None
    view: dict[str, object] = {f"param{k + 1}": _f32(v) for k, v in enumerate(out)}
    view["autocontinue"] = 1
    if cmd in _APM_LOCATION_COMMANDS:
        alt_cm = math.trunc(float(np.float32(item.z) * np.float32(100.0)))
        view["z"] = _f32(float(np.float32(alt_cm) * np.float32(0.01)))
        relative = int(item.frame) in (MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT)
        view["frame"] = int(MavFrame.GLOBAL_RELATIVE_ALT if relative else MavFrame.GLOBAL)
    else:
        view.update(frame=int(MavFrame.GLOBAL), x=0, y=0, z=0.0)
    return view


def _raw(item: MissionItem) -> dict[str, object]:
    """The fields of ``item`` as MAVLink carries them."""
    values = {name: getattr(item, name) for name in _ITEM_FIELDS}
    for name in ("param1", "param2", "param3", "param4", "z"):
        values[name] = _f32(values[name])
    for name in ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type"):
        values[name] = int(values[name])
    return values


def _stored(item: MissionItem, autopilot: Autopilot) -> dict[str, object]:
    """The fields of ``item`` as ``autopilot`` stores and reports them (AUTOPILOT-NOTES).

    Fields the autopilot does not keep are left out, so they are not compared.
    """
    values = _raw(item)
    if autopilot is Autopilot.ARDUPILOT:
        values.pop("current")
        if int(item.mission_type) == MissionType.FENCE:
            # The fence store keeps type, param1 (vertex count or radius) and the position only.
            for name in ("frame", "autocontinue", "param2", "param3", "param4", "z"):
                values.pop(name)
            return values
        modelled = _ardupilot_copter_view(item) if int(item.mission_type) == MissionType.MISSION else None
        if modelled is not None:
            values.update(modelled)
            return values
        for name in ("param1", "param2", "param3", "param4", "z"):
            if values[name] == "nan":
                values[name] = 0.0
        if values["frame"] in (MavFrame.MISSION, MavFrame.GLOBAL_INT):
            values["frame"] = int(MavFrame.GLOBAL)
    elif autopilot is Autopilot.PX4:
        values["frame"] = {0: 5, 3: 6}.get(values["frame"], values["frame"])
        if int(item.mission_type) != MissionType.MISSION:
            # Seen on PX4 SITL: fence items read back autocontinue 0 and item 0 as current.
            values.pop("current")
            values.pop("autocontinue")
        if values["command"] == MavCmd.NAV_TAKEOFF:
            values.pop("param1")  # pitch: not stored
        if values["command"] == MavCmd.NAV_WAYPOINT:
            values.pop("param3")  # pass radius: not stored
    return values


def compare_items(
    sent: Sequence[MissionItem], read_back: Sequence[MissionItem], autopilot: Autopilot
) -> tuple[str, ...]:
    """Differences between an upload and its read-back, one line each; empty if they match.

    Compares exactly, but only what ``autopilot`` stores, as it stores it: ArduPilot's seq 0
    (home, replaced by the vehicle's own), its ``current``, centimetre altitudes and
    per-command parameters; PX4's frame 3 → 6 and its unstored takeoff pitch and pass radius.

    >>> a = MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, current=1, z=10.0)
    >>> compare_items([a], [replace(a, frame=MavFrame.GLOBAL_RELATIVE_ALT_INT)], Autopilot.PX4)
    ()
    >>> compare_items([a], [], Autopilot.PX4)
    ('item count: sent 1, read back 0',)
    """
    problems: list[str] = []
    if len(sent) != len(read_back):
        problems.append(f"item count: sent {len(sent)}, read back {len(read_back)}")
        return tuple(problems)
    for index, (a, b) in enumerate(zip(sent, read_back)):
        if autopilot is Autopilot.ARDUPILOT and index == 0 and int(a.mission_type) == MissionType.MISSION:
            if int(b.seq) != 0:
                problems.append(f"item 0 (home): seq {b.seq}")
            continue
        want, got = _stored(a, autopilot), _raw(b)
        for name, value in want.items():
            if name in got and got[name] != value:
                problems.append(f"item {index}: {name} sent {value!r}, read back {got[name]!r}")
    return tuple(problems)


def serving_index(items: Sequence[MissionItem]) -> int:
    """Index of the serving point in an uploaded list: the last positional item.

    >>> serving_index([MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, x=1, y=1)])
    0
    """
    for index in range(len(items) - 1, -1, -1):
        item = items[index]
        if _positional(item) and item.command not in (MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF):
            return index
    raise InputError("the mission has no waypoint to serve from")


def set_message_timeout(mavsdk, timeout_s: float) -> None:
    """MAVSDK's per-message timeout (default 0.5 s) before it resends; not wrapped by the binding."""
    import ctypes

    from mavsdk.cmavsdk_loader import _cmavsdk_lib as lib

    lib.mavsdk_set_timeout_s.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.mavsdk_set_timeout_s.restype = None
    lib.mavsdk_set_timeout_s(mavsdk._mavsdk._handle, float(timeout_s))


def _to_mavsdk(item: MissionItem):
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    return RawItem(
        int(item.seq), int(item.frame), int(item.command), int(item.current), int(item.autocontinue),
        float(item.param1), float(item.param2), float(item.param3), float(item.param4),
        int(item.x), int(item.y), float(item.z), int(item.mission_type),
    )


def _from_mavsdk(raw) -> MissionItem:
    def enum_or_int(enum_type, value):
        try:
            return enum_type(int(value))
        except ValueError:
            return int(value)

    return MissionItem(
        seq=int(raw.seq), frame=enum_or_int(MavFrame, raw.frame), command=enum_or_int(MavCmd, raw.command),
        current=int(raw.current), autocontinue=int(raw.autocontinue),
        param1=float(raw.param1), param2=float(raw.param2), param3=float(raw.param3), param4=float(raw.param4),
        x=int(raw.x), y=int(raw.y), z=float(raw.z), mission_type=enum_or_int(MissionType, raw.mission_type),
    )


# ---------------------------------------------------------------------- the link
# Transfer results worth another try: a lost datagram, a vehicle still booting (ArduPilot
# answers NO_SPACE), or a vehicle that gave up on a stalled transfer (CANCELLED).
_TRANSIENT = {
    "TIMEOUT", "BUSY", "PROTOCOL_ERROR", "TOO_MANY_MISSION_ITEMS", "ERROR", "NEXT", "UNKNOWN", "TRANSFER_CANCELLED",
}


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
        self._state: dict[str, object] = {"current": 0, "total": 0, "armed": False, "in_air": False, "mode": "UNKNOWN"}
        self._watchers: list[asyncio.Future] = []

    @classmethod
    async def connect(cls, url: str = DEFAULT_CONNECT_URL, options: LinkOptions = LinkOptions()) -> "VehicleLink":
        """Open ``url`` (a MAVSDK connection URL) and wait for an autopilot's heartbeat."""
        from mavsdk import Autopilot as MavsdkAutopilot
        from mavsdk import ComponentType
        from mavsdk.asyncio import Configuration, Mavsdk

        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        if options.message_timeout_s is not None:
            set_message_timeout(mavsdk, options.message_timeout_s)
        try:
            try:
                await mavsdk.add_any_connection(url)
            except Exception as exc:
                raise VehicleError(f"cannot open connection {url!r}: {exc}") from exc
            system = await mavsdk.first_autopilot(timeout_s=options.connect_timeout_s)
            if system is None:
                raise VehicleError(
                    f"no autopilot heartbeat on {url} within {options.connect_timeout_s:g} s "
                    "(is the vehicle or 'pso-mission sim' running, and sending to this address?)"
                )
            kind = await system.autopilot_type()
            autopilot = {
                MavsdkAutopilot.PX4: Autopilot.PX4,
                MavsdkAutopilot.ARDUPILOT: Autopilot.ARDUPILOT,
            }.get(kind, Autopilot.GENERIC)
            link = cls(mavsdk, system, autopilot, url, options)
            link._start_watchers()
            await link._request_rates()
            return link
        except BaseException:
            mavsdk.destroy()
            raise

    async def _request_rates(self) -> None:
        # ArduPilot streams nothing unless asked (AUTOPILOT-NOTES); PX4 ignores the ask.
        if self.autopilot is not Autopilot.ARDUPILOT:
            return
        for call, rate_hz in (
            (self._telemetry.set_rate_position, 5.0),
            (self._telemetry.set_rate_home, 1.0),
            (self._telemetry.set_rate_in_air, 2.0),
            (self._telemetry.set_rate_battery, 1.0),
        ):
            try:
                await asyncio.wait_for(call(rate_hz), self.options.mode_timeout_s)
            except Exception:
                pass  # a missing stream shows up later as a clear timeout

    async def close(self) -> None:
        for task in self._watchers:
            task.cancel()
        await asyncio.gather(*self._watchers, return_exceptions=True)
        self._mavsdk.destroy()

    async def __aenter__(self) -> "VehicleLink":
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    # -------------------------------------------------------------- transfers
    async def _attempt(self, what: str, make_call, cancel=None) -> tuple[bool, object]:
        """One MAVSDK transfer: (True, result), or (False, reason) for a transient failure.

        A refusal that another try cannot fix raises :class:`VehicleError` at once.
        """
        from mavsdk.plugins.mission_raw import MissionRawError

        timeout_s = self.options.transfer_timeout_s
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
            if name not in _TRANSIENT:
                raise VehicleError(f"{what} rejected by the vehicle ({name})") from exc
            return False, f"vehicle answered {name}"

    async def _transfer(self, what: str, make_call, cancel=None):
        """Run a transfer with the retries; return (result, attempts) or raise VehicleError."""
        opts = self.options
        last = "no attempt"
        for attempt in range(1, opts.retries + 1):
            ok, value = await self._attempt(what, make_call, cancel)
            if ok:
                return value, attempt
            last = value
            if attempt < opts.retries:
                await asyncio.sleep(opts.retry_delay_s)
        raise VehicleError(f"{what} failed after {opts.retries} attempt(s): {last}")

    async def _upload_verified(self, what: str, items: tuple[MissionItem, ...], upload, download) -> tuple[tuple[MissionItem, ...], int]:
        """Upload ``items`` and read them back until they match; (read-back, attempts).

        An upload that timed out may still have completed (only the final ack was
        lost), so the read-back decides; an upload the vehicle acknowledged but stores
        differently is an error at once, since sending it again cannot change that.
        """
        opts = self.options
        raw = [_to_mavsdk(i) for i in items]
        last = "no attempt"
        for attempt in range(1, opts.retries + 1):
            acked, value = await self._attempt(f"{what} upload", lambda: upload(raw), self._mission.cancel_mission_upload)
            if not acked:
                last = value
            # One download per attempt: nested retries would multiply the worst case.
            got, value = await self._attempt(f"{what} download", download, self._mission.cancel_mission_download)
            read_back = tuple(_from_mavsdk(r) for r in value) if got else None
            if not got:
                last = f"{last}; download: {value}" if not acked else f"download: {value}"
            if read_back is not None:
                problems = compare_items(items, read_back, self.autopilot)
                if not problems:
                    return read_back, attempt
                if acked:
                    raise VehicleError(
                        f"{what} read back from the vehicle differs from the upload ({len(problems)} "
                        f"difference(s)): {problems[0]}"
                    )
                last = f"{last}; read-back incomplete ({problems[0]})"
            if attempt < opts.retries:
                await asyncio.sleep(opts.retry_delay_s)
        raise VehicleError(f"{what} upload not verified after {opts.retries} attempt(s): {last}")

    async def download_mission(self) -> tuple[MissionItem, ...]:
        raw, _ = await self._transfer(
            "mission download", self._mission.download_mission, self._mission.cancel_mission_download
        )
        return tuple(_from_mavsdk(r) for r in raw)

    async def download_fence(self) -> tuple[MissionItem, ...]:
        raw, _ = await self._transfer(
            "fence download", self._mission.download_geofence, self._mission.cancel_mission_download
        )
        return tuple(_from_mavsdk(r) for r in raw)

    async def upload(self, mission: Mission, *, fence: bool = False) -> UploadReport:
        """Adapt, upload, read back and compare; raise :class:`VehicleError` unless they match."""
        start = time.monotonic()
        items = adapt_items(mission, self.autopilot)
        if not items:
            raise InputError("the mission has no items to upload")
        read_back, attempts = await self._upload_verified(
            "mission", items, self._mission.upload_mission, self._mission.download_mission
        )
        fence_sent: tuple[MissionItem, ...] = ()
        fence_back: tuple[MissionItem, ...] = ()
        if fence:
            fence_sent = fence_items(mission.fence)
            if not fence_sent:
                raise InputError("--fence given but the mission has no fence zones")
            fence_back, _ = await self._upload_verified(
                "fence", fence_sent, self._mission.upload_geofence, self._mission.download_geofence
            )
        return UploadReport(self.autopilot, items, read_back, fence_sent, fence_back, attempts, time.monotonic() - start)

    # -------------------------------------------------------------- state
    async def home(self, timeout_s: float | None = None) -> GeoPoint:
        """The vehicle's home position (AMSL altitude)."""
        timeout_s = timeout_s or self.options.connect_timeout_s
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
        # Arm and takeoff are retried as a pair: ArduPilot may arm in STABILIZE while GUIDED
        # still refuses the takeoff, and then disarms itself after a few seconds.
        deadline = time.monotonic() + opts.arm_timeout_s
        step = "arming"
        while True:
            try:
                step = "arming"
                await asyncio.wait_for(self._action.arm(), opts.mode_timeout_s)
                step = "takeoff"
                await asyncio.wait_for(self._action.takeoff(), opts.mode_timeout_s)
                break
            except (ActionError, asyncio.TimeoutError) as exc:
                if time.monotonic() >= deadline:
                    reason = getattr(getattr(exc, "result", None), "name", "no answer")
                    raise VehicleError(f"{step} refused by the vehicle for {opts.arm_timeout_s:g} s: {reason}") from exc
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

    async def start_mission(self) -> None:
        """Start the mission and confirm the vehicle really is in mission mode.

        PX4 acknowledges the start even when it refuses the mission (AUTOPILOT-NOTES),
        so the flight mode is watched, not just the answer.
        """
        from mavsdk.plugins.mission_raw import MissionRawError
        from mavsdk.plugins.telemetry import FlightMode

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

        def on_progress(p) -> None:
            state["current"], state["total"] = int(p.current), int(p.total)

        self._watchers = [
            asyncio.ensure_future(follow(self._mission.subscribe_mission_progress(), on_progress)),
            asyncio.ensure_future(follow(self._telemetry.subscribe_armed(), lambda v: state.update(armed=bool(v)))),
            asyncio.ensure_future(follow(self._telemetry.subscribe_in_air(), lambda v: state.update(in_air=bool(v)))),
            asyncio.ensure_future(
                follow(self._telemetry.subscribe_flight_mode(), lambda v: state.update(mode=getattr(v, "name", str(v))))
            ),
        ]

    async def samples(self) -> AsyncIterator[TelemetrySample]:
        """One :class:`TelemetrySample` per position report, until the caller stops."""
        state = self._state
        start = time.monotonic()
        positions = self._telemetry.subscribe_position()
        try:
            async for pos in positions:
                if not math.isfinite(pos.latitude_deg):
                    continue
                yield TelemetrySample(
                    time_s=time.monotonic() - start,
                    lat_deg=pos.latitude_deg,
                    lon_deg=pos.longitude_deg,
                    alt_rel_m=pos.relative_altitude_m,
                    alt_amsl_m=pos.absolute_altitude_m,
                    mission_current=state["current"],
                    mission_total=state["total"],
                    armed=state["armed"],
                    in_air=state["in_air"],
                    flight_mode=state["mode"],
                )
        finally:
            await positions.aclose()


# ---------------------------------------------------------------------- flying
@dataclass(frozen=True)
class FlightOutcome:
    """How a flight ended. ``served_time_s`` is the sample time the serving point was reached."""

    reached: bool
    reason: str
    served_time_s: float | None
    upload: UploadReport
    serving_index: int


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
                continue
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
        return await asyncio.wait_for(asyncio.shield(watcher), max(1.0, deadline - time.monotonic()))
    except asyncio.TimeoutError:
        return FlightOutcome(
            False, f"the serving point was not reached within {timeout_s:g} s", None, report, target_index
        )
    finally:
        watcher.cancel()
        await asyncio.gather(watcher, return_exceptions=True)


def quiet_mavsdk(min_level: str = "ERROR") -> None:
    """Keep MAVSDK's own console log below ``min_level`` (DEBUG, INFO, WARN, ERROR) quiet."""
    from mavsdk import LogLevel, log_subscribe

    try:
        floor = LogLevel[min_level.upper()]
    except KeyError:
        raise InputError(f"unknown log level {min_level!r}: use DEBUG, INFO, WARN or ERROR") from None
    log_subscribe(lambda level, _message, _file, _line: level < floor)


# ---------------------------------------------------------------------- sync helpers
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
