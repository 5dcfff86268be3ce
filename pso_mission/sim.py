"""A simulated multicopter built on MAVSDK's server plugins, for tests and dry runs.

It plays the vehicle side of the MAVLink link the way PX4 SITL does: it sends to
``127.0.0.1:14540`` (the port MAVSDK apps listen on with ``udpin://127.0.0.1:14540``),
uses system id 1 / component id 1, and answers mission upload and download
(``mission_raw_server``), arming (``action_server``), takeoff and mode changes, while
publishing position, home, landed state and battery (``telemetry_server``). It flies the
mission kinematically: straight lines at the commanded horizontal speed
(``DO_CHANGE_SPEED``) with the climb and descent limits, ``speedup`` times faster than
the wall clock, and holds at ``NAV_LOITER_UNLIM``.

The link is MAVSDK's ``raw://`` connection fed by our own UDP socket bound to the
loopback address. Owning the bytes lets the vehicle heartbeat as PX4 or ArduPilot
(MAVSDK's own heartbeat says "generic"), store the mission as that autopilot does
(ArduPilot: seq 0 is home, ``current`` reads back 0; PX4: frame 3 reads back as 6, takeoff
pitch and pass radius are not stored), and reject one item on request, as a real
vehicle's MISSION_ACK error would.
"""

from __future__ import annotations

import asyncio
import json
import math
import socket
import threading
from dataclasses import dataclass, field, replace
from typing import Callable

import pymap3d
from pymavlink.dialects.v20 import common as mavlink2

from pso_mission.errors import InputError
from pso_mission.mission import Autopilot, GeoPoint, MavCmd, MavFrame, MissionType

__all__ = [
    "SimConfig",
    "SimVehicle",
    "DEFAULT_SIM_URL",
    "DEFAULT_HOME",
    "parse_udp_url",
    "run_sim",
]

#: Where PX4 SITL sends its API link; MAVSDK apps connect with ``udpin://127.0.0.1:14540``.
DEFAULT_SIM_URL = "udpout://127.0.0.1:14540"
#: PX4 SITL's default home (Zurich, Irchel park), AMSL metres.
DEFAULT_HOME = GeoPoint(47.397742, 8.545594, 488.0)

# PX4 custom mode: main mode in bits 16-23, sub mode in bits 24-31.
_PX4_MAIN_AUTO = 4
_PX4_MAIN_POSCTL = 3
_PX4_SUB_READY, _PX4_SUB_TAKEOFF, _PX4_SUB_LOITER, _PX4_SUB_MISSION = 1, 2, 3, 4
_PX4_SUB_RTL, _PX4_SUB_LAND = 5, 6
# ArduCopter modes.
_APM_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9}

_APM_POSITIONAL = {
    MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TURNS, MavCmd.NAV_LOITER_TIME,
    MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF, MavCmd.NAV_SPLINE_WAYPOINT,
}

_MODE_READY, _MODE_TAKEOFF, _MODE_HOLD, _MODE_MISSION, _MODE_RTL, _MODE_LAND = (
    "ready",
    "takeoff",
    "hold",
    "mission",
    "rtl",
    "land",
)


@dataclass(frozen=True)
class SimConfig:
    """How the simulated vehicle behaves.

    ``connect_url`` is ``udpout://HOST:PORT`` (send to a listening ground station, as
    PX4 SITL does) or ``udpin://HOST:PORT`` (listen; reply to whoever spoke last).
    Speeds in m/s of simulated time; ``speedup`` scales simulated time to wall time.
    ``reject_seq``: answer the upload of that item with MISSION_ACK ``MAV_MISSION_INVALID``.
    """

    connect_url: str = DEFAULT_SIM_URL
    home: GeoPoint = DEFAULT_HOME
    autopilot: Autopilot = Autopilot.PX4
    speedup: float = 1.0
    cruise_speed_m_s: float = 5.0
    climb_speed_m_s: float = 3.0
    descent_speed_m_s: float = 1.5
    takeoff_alt_m: float = 2.5
    acceptance_radius_m: float = 1.0
    step_hz: float = 25.0
    position_hz: float = 10.0
    system_id: int = 1
    reject_seq: int | None = None
    battery_capacity_s: float = 1800.0
    message_timeout_s: float | None = None


@dataclass
class _Item:
    """A stored mission item, as plain numbers."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int


@dataclass
class _State:
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    armed: bool = False
    in_air: bool = False
    mode: str = _MODE_READY
    speed_m_s: float = 5.0
    current_seq: int = 0
    mission: list[_Item] = field(default_factory=list)
    reached_seq: int = -1
    sim_time_s: float = 0.0
    takeoff_target_m: float = 0.0
    hold: tuple[float, float, float] | None = None


def _number(value, default: float = float("nan")) -> float:
    """A COMMAND_LONG parameter from MAVSDK's JSON (NaN arrives as null)."""
    if value is None:
        return default
    value = float(value)
    return value if math.isfinite(value) else default


def parse_udp_url(url: str) -> tuple[str, str, int]:
    """Split ``udpin://HOST:PORT`` or ``udpout://HOST:PORT`` into (mode, host, port).

    >>> parse_udp_url("udpout://127.0.0.1:14540")
    ('udpout', '127.0.0.1', 14540)
    """
    scheme, sep, rest = url.partition("://")
    host, colon, port = rest.rpartition(":")
    if not sep or scheme not in ("udpin", "udpout") or not colon or not port.isdigit():
        raise InputError(
            f"unsupported simulator address {url!r}: use udpout://HOST:PORT or udpin://HOST:PORT"
        )
    return scheme, host or "127.0.0.1", int(port)


class _Link:
    """A UDP socket on loopback, between MAVSDK's raw:// connection and the peer."""

    def __init__(self, url: str) -> None:
        mode, host, port = parse_udp_url(url)
        if not (host == "localhost" or host.startswith("127.")):
            raise InputError(f"the simulator talks on loopback only (127.0.0.1), not {host!r}")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if mode == "udpin":
            self._sock.bind((host, port))
            self._peer: tuple[str, int] | None = None
        else:
            self._sock.bind(("127.0.0.1", 0))
            self._peer = (host, port)
        self._sock.settimeout(0.1)
        self.local_address = self._sock.getsockname()

    def send(self, data: bytes) -> None:
        peer = self._peer
        if peer is not None:
            try:
                self._sock.sendto(data, peer)
            except OSError:
                pass  # a listener not up yet is normal for UDP; the heartbeat retries

    def recv(self) -> bytes | None:
        try:
            data, addr = self._sock.recvfrom(65535)
        except (socket.timeout, BlockingIOError):
            return None
        except OSError:
            return None
        self._peer = addr
        return data

    def close(self) -> None:
        self._sock.close()


class SimVehicle:
    """The simulated vehicle; ``async with SimVehicle(config) as sim: ...`` runs it.

    ``state_snapshot()`` returns (lat_deg, lon_deg, alt_rel_m, mode, current_seq) for
    tests; everything else is observed through MAVLink.
    """

    def __init__(self, config: SimConfig = SimConfig()) -> None:
        if config.speedup <= 0:
            raise InputError(f"speedup must be positive, got {config.speedup}")
        if config.autopilot not in (Autopilot.PX4, Autopilot.ARDUPILOT):
            raise InputError(
                f"simulated autopilot must be px4 or ardupilot, got {config.autopilot.value}"
            )
        self.config = config
        home = config.home
        self._state = _State(home.lat_deg, home.lon_deg, 0.0, speed_m_s=config.cruise_speed_m_s)
        self._lock = threading.Lock()
        self._tasks: list[asyncio.Task] = []
        self._stop = threading.Event()
        self._mav_out = mavlink2.MAVLink(None, srcSystem=config.system_id, srcComponent=1)
        self._mav_out.robust_parsing = True
        self._mav_in = mavlink2.MAVLink(None)
        self._mav_in.robust_parsing = True
        self._mavsdk = None
        self._link: _Link | None = None
        self._reader: threading.Thread | None = None
        self._rejected_upload = False

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        from mavsdk import ComponentType
        from mavsdk.asyncio import Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action_server import ActionServerAsync
        from mavsdk.asyncio.plugins.mavlink_direct_server import MavlinkDirectServerAsync
        from mavsdk.asyncio.plugins.mission_raw_server import MissionRawServerAsync
        from mavsdk.asyncio.plugins.telemetry_server import TelemetryServerAsync

        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = self.config.system_id
        self._mavsdk = Mavsdk(cfg)
        if self.config.message_timeout_s is not None:
            from pso_mission.vehicle import set_message_timeout

            set_message_timeout(self._mavsdk, self.config.message_timeout_s)
        self._link = _Link(self.config.connect_url)
        # Subscribe first so nothing MAVSDK sends is lost (it warns, harmlessly).
        self._raw_sub = self._mavsdk._mavsdk.subscribe_raw_bytes_to_be_sent(self._on_outgoing)
        await self._mavsdk.add_any_connection("raw://")
        server = await self._mavsdk.server_component()
        self._mission_server = MissionRawServerAsync(server)
        self._telemetry = TelemetryServerAsync(server)
        self._action = ActionServerAsync(server)
        self._direct = MavlinkDirectServerAsync(server)
        await self._action.set_armable(True, True)
        await self._action.set_disarmable(True, True)
        await self._action.set_allow_takeoff(True)
        from mavsdk.plugins.action_server import AllowableFlightModes

        await self._action.set_allowable_flight_modes(AllowableFlightModes(*([True] * 7)))
        self._reader = threading.Thread(target=self._read_loop, name="sim-link", daemon=True)
        self._reader.start()
        loop = asyncio.get_running_loop()
        for coro in (
            self._watch_incoming_missions(),
            self._watch_current_item(),
            self._watch_arm(),
            self._watch_command(int(MavCmd.NAV_TAKEOFF), self._on_takeoff, ack=False),
            self._watch_command(176, self._on_set_mode_px4, ack=False),  # MAV_CMD_DO_SET_MODE
            self._watch_command(300, self._on_mission_start),  # MAV_CMD_MISSION_START
            self._watch_command(int(MavCmd.NAV_LAND), self._on_land),
            self._watch_command(int(MavCmd.NAV_RETURN_TO_LAUNCH), self._on_rtl),
            self._physics_loop(),
            self._publish_loop(),
        ):
            self._tasks.append(loop.create_task(coro))

    async def stop(self) -> None:
        self._stop.set()
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks.clear()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None
        if self._link is not None:
            self._link.close()

    async def __aenter__(self) -> "SimVehicle":
        await self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.stop()

    def state_snapshot(self) -> tuple[float, float, float, str, int]:
        with self._lock:
            s = self._state
            return s.lat_deg, s.lon_deg, s.alt_rel_m, s.mode, s.current_seq

    # ------------------------------------------------------------------ raw link
    def _read_loop(self) -> None:
        while not self._stop.is_set():
            data = self._link.recv() if self._link else None
            if not data or self._mavsdk is None:
                continue
            data = self._filter_incoming(data)
            if data and self._mavsdk is not None:
                try:
                    self._mavsdk._mavsdk.pass_received_raw_bytes(data)
                except Exception:  # destroyed during shutdown
                    return

    def _filter_incoming(self, data: bytes) -> bytes:
        """Pass bytes to MAVSDK, except those this vehicle answers itself.

        That is the item we were told to reject, and on ArduPilot the mode changes
        (``action_server`` knows only PX4's modes).
        """
        if self.config.reject_seq is None and self.config.autopilot is not Autopilot.ARDUPILOT:
            return data
        try:
            msgs = self._mav_in.parse_buffer(data) or []
        except Exception:
            return data
        for msg in msgs:
            if (
                self.config.autopilot is Autopilot.ARDUPILOT
                and msg.get_type() == "COMMAND_LONG"
                and msg.command == mavlink2.MAV_CMD_DO_SET_MODE
                and msg.target_system == self.config.system_id
            ):
                result = self._on_set_mode({"param2": msg.param2, "param3": msg.param3})
                ack = self._mav_out.command_ack_encode(
                    msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                )
                self._send_own(ack)
                return b""
            if (
                msg.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM")
                and msg.mission_type == MissionType.MISSION
                and msg.seq == self.config.reject_seq
            ):
                ack = self._mav_out.mission_ack_encode(
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                    mavlink2.MAV_MISSION_INVALID,
                    MissionType.MISSION,
                )
                self._send_own(ack)
                self._rejected_upload = True
                return b""
        return data

    def _send_own(self, msg) -> None:
        with self._lock:
            buf = msg.pack(self._mav_out)
            self._mav_out.seq = (self._mav_out.seq + 1) % 256
        if self._link:
            self._link.send(buf)

    def _on_outgoing(self, data: bytes) -> None:
        """Rewrite what MAVSDK sends so the vehicle looks like the configured autopilot."""
        if self._link is None:
            return
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:
            msgs = []
        if len(msgs) != 1 or msgs[0].get_type() not in ("HEARTBEAT", "MISSION_ITEM_INT", "HOME_POSITION"):
            self._link.send(data)
            return
        msg = msgs[0]
        if msg.get_type() == "HEARTBEAT":
            self._rewrite_heartbeat(msg)
        elif msg.get_type() == "HOME_POSITION":
            # telemetry_server drops the home altitude; send the configured one.
            home = self.config.home
            msg.latitude, msg.longitude = round(home.lat_deg * 1e7), round(home.lon_deg * 1e7)
            msg.altitude = round(home.alt_m * 1000.0)
        elif msg.mission_type == MissionType.MISSION:
            self._rewrite_stored_item(msg)
        elif self.config.autopilot is Autopilot.PX4:
            msg.frame = {0: 5, 3: 6}.get(msg.frame, msg.frame)
        header = msg.get_header()
        packer = mavlink2.MAVLink(None, srcSystem=header.srcSystem, srcComponent=header.srcComponent)
        packer.seq = header.seq
        self._link.send(msg.pack(packer))

    def _rewrite_heartbeat(self, msg) -> None:
        with self._lock:
            s = self._state
            armed, mode, in_air = s.armed, s.mode, s.in_air
        msg.type = mavlink2.MAV_TYPE_QUADROTOR
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        msg.base_mode = base
        msg.system_status = mavlink2.MAV_STATE_ACTIVE if in_air else mavlink2.MAV_STATE_STANDBY
        if self.config.autopilot is Autopilot.ARDUPILOT:
            msg.autopilot = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
            msg.custom_mode = _APM_MODES[
                {
                    _MODE_READY: "STABILIZE",
                    _MODE_TAKEOFF: "GUIDED",
                    _MODE_HOLD: "GUIDED",
                    _MODE_MISSION: "AUTO",
                    _MODE_RTL: "RTL",
                    _MODE_LAND: "LAND",
                }[mode]
            ]
        else:
            msg.autopilot = mavlink2.MAV_AUTOPILOT_PX4
            main, sub = {
                _MODE_READY: (_PX4_MAIN_AUTO, _PX4_SUB_LOITER),
                _MODE_TAKEOFF: (_PX4_MAIN_AUTO, _PX4_SUB_TAKEOFF),
                _MODE_HOLD: (_PX4_MAIN_AUTO, _PX4_SUB_LOITER),
                _MODE_MISSION: (_PX4_MAIN_AUTO, _PX4_SUB_MISSION),
                _MODE_RTL: (_PX4_MAIN_AUTO, _PX4_SUB_RTL),
                _MODE_LAND: (_PX4_MAIN_AUTO, _PX4_SUB_LAND),
            }[mode]
            msg.custom_mode = (main << 16) | (sub << 24)

    def _rewrite_stored_item(self, msg) -> None:
        """Report an item as the configured autopilot stores it (see AUTOPILOT-NOTES)."""
        if self.config.autopilot is Autopilot.ARDUPILOT:
            msg.current = 0
            for name in ("param1", "param2", "param3", "param4", "z"):
                if math.isnan(getattr(msg, name)):
                    setattr(msg, name, 0.0)
            if msg.frame in (MavFrame.MISSION, MavFrame.GLOBAL_INT):
                msg.frame = MavFrame.GLOBAL
            if msg.command not in _APM_POSITIONAL:
                # ArduPilot keeps no position (and so no frame) for DO_ commands.
                msg.frame, msg.x, msg.y, msg.z = MavFrame.GLOBAL, 0, 0, 0.0
            if msg.seq == 0:
                home = self.config.home
                msg.frame = MavFrame.GLOBAL
                msg.command = MavCmd.NAV_WAYPOINT
                msg.param1 = msg.param2 = msg.param3 = msg.param4 = 0.0
                msg.x = round(home.lat_deg * 1e7)
                msg.y = round(home.lon_deg * 1e7)
                msg.z = home.alt_m
        else:
            msg.frame = {0: 5, 3: 6}.get(msg.frame, msg.frame)
            if msg.command == MavCmd.NAV_TAKEOFF:
                msg.param1 = 0.0
            if msg.command == MavCmd.NAV_WAYPOINT:
                msg.param3 = 0.0

    # ------------------------------------------------------------------ commands
    async def _watch_command(self, command: int, handler: Callable, ack: bool = True) -> None:
        async for msg in self._direct.subscribe_command(command):
            try:
                result = handler(json.loads(msg.fields_json))
            except (ValueError, TypeError, KeyError):
                result = mavlink2.MAV_RESULT_FAILED
            if ack:
                await self._ack(msg, command, result)

    async def _ack(self, msg, command: int, result: int) -> None:
        from mavsdk.plugins.mavlink_direct_server import MavlinkMessage

        fields = {
            "command": command,
            "result": result,
            "progress": 0,
            "result_param2": 0,
            "target_system": msg.system_id,
            "target_component": msg.component_id,
        }
        await self._direct.send_message(
            MavlinkMessage(
                "COMMAND_ACK", self.config.system_id, 1, msg.system_id, msg.component_id,
                json.dumps(fields),
            )
        )

    def _on_takeoff(self, fields: dict) -> int:
        with self._lock:
            s = self._state
            if not s.armed:
                return mavlink2.MAV_RESULT_DENIED
            alt_m = self.config.takeoff_alt_m
            param7 = _number(fields.get("param7", fields.get("z")))
            if math.isfinite(param7):
                # PX4 takes AMSL, ArduPilot relative altitude.
                alt_m = param7 if self.config.autopilot is Autopilot.ARDUPILOT else param7 - self.config.home.alt_m
            s.takeoff_target_m = max(alt_m, 1.0)
            s.mode = _MODE_TAKEOFF
            s.in_air = True
        return mavlink2.MAV_RESULT_ACCEPTED

    def _on_set_mode(self, fields: dict) -> int:
        custom = round(_number(fields.get("param2"), 0.0))
        if self.config.autopilot is Autopilot.ARDUPILOT:
            names = {v: k for k, v in _APM_MODES.items()}
            name = names.get(custom)
            mode = {
                "AUTO": _MODE_MISSION,
                "GUIDED": _MODE_HOLD,
                "LOITER": _MODE_HOLD,
                "RTL": _MODE_RTL,
                "LAND": _MODE_LAND,
                "STABILIZE": _MODE_READY,
            }.get(name or "")
        else:
            main, sub = custom, round(_number(fields.get("param3"), 0.0))
            mode = None
            if main == _PX4_MAIN_AUTO:
                mode = {
                    _PX4_SUB_MISSION: _MODE_MISSION,
                    _PX4_SUB_LOITER: _MODE_HOLD,
                    _PX4_SUB_TAKEOFF: _MODE_TAKEOFF,
                    _PX4_SUB_RTL: _MODE_RTL,
                    _PX4_SUB_LAND: _MODE_LAND,
                }.get(sub)
            elif main == _PX4_MAIN_POSCTL:
                mode = _MODE_HOLD
        if mode is None:
            return mavlink2.MAV_RESULT_UNSUPPORTED
        return self._enter_mode(mode)

    def _on_set_mode_px4(self, fields: dict) -> int:
        if self.config.autopilot is Autopilot.ARDUPILOT:
            return mavlink2.MAV_RESULT_ACCEPTED  # answered in _filter_incoming
        return self._on_set_mode(fields)

    def _on_mission_start(self, fields: dict) -> int:
        return self._enter_mode(_MODE_MISSION)

    def _on_land(self, fields: dict) -> int:
        return self._enter_mode(_MODE_LAND)

    def _on_rtl(self, fields: dict) -> int:
        return self._enter_mode(_MODE_RTL)

    def _enter_mode(self, mode: str) -> int:
        with self._lock:
            s = self._state
            if mode == _MODE_MISSION and not s.mission:
                return mavlink2.MAV_RESULT_DENIED  # AUTO with no mission is refused
            if mode in (_MODE_MISSION, _MODE_TAKEOFF) and not s.armed:
                return mavlink2.MAV_RESULT_DENIED
            if mode == _MODE_HOLD and not s.in_air:
                s.mode = _MODE_READY  # GUIDED on the ground: wait for takeoff
                return mavlink2.MAV_RESULT_ACCEPTED
            if mode == _MODE_HOLD:
                s.hold = (s.lat_deg, s.lon_deg, s.alt_rel_m)
            if mode == _MODE_MISSION:
                s.in_air = True
                s.reached_seq = -1
            s.mode = mode
        return mavlink2.MAV_RESULT_ACCEPTED

    async def _watch_arm(self) -> None:
        async for _result, arm in self._action.subscribe_arm_disarm():
            with self._lock:
                s = self._state
                if arm.arm:
                    s.armed = True
                elif not s.in_air or arm.force:
                    s.armed = False
                    s.in_air = False
                    s.mode = _MODE_READY

    async def _watch_incoming_missions(self) -> None:
        async for _result, plan in self._mission_server.subscribe_incoming_mission():
            items = [
                _Item(
                    i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1, i.param2,
                    i.param3, i.param4, i.x, i.y, i.z, i.mission_type,
                )
                for i in plan.mission_items
            ]
            if not items or items[0].mission_type != MissionType.MISSION:
                continue  # fence and rally are stored by the server; not flown here
            with self._lock:
                self._state.mission = items
                self._state.current_seq = 0
                self._state.reached_seq = -1

    async def _watch_current_item(self) -> None:
        async for item in self._mission_server.subscribe_current_item_changed():
            with self._lock:
                self._state.current_seq = int(item.seq)

    # ------------------------------------------------------------------ flight
    async def _physics_loop(self) -> None:
        dt_wall_s = 1.0 / self.config.step_hz
        while True:
            await asyncio.sleep(dt_wall_s)
            completed = self._step(dt_wall_s * self.config.speedup)
            for _ in range(completed):
                try:
                    await self._mission_server.set_current_item_complete()
                except Exception:
                    pass

    def _step(self, dt_s: float) -> int:
        """Advance the simulation by ``dt_s``; return how many mission items completed."""
        cfg = self.config
        with self._lock:
            s = self._state
            s.sim_time_s += dt_s
            if not s.armed:
                return 0
            if s.mode == _MODE_TAKEOFF:
                self._move_to(s, s.lat_deg, s.lon_deg, s.takeoff_target_m, dt_s)
                if abs(s.alt_rel_m - s.takeoff_target_m) < 0.05:
                    s.mode = _MODE_HOLD
                    s.hold = (s.lat_deg, s.lon_deg, s.alt_rel_m)
                return 0
            if s.mode == _MODE_HOLD and s.hold is not None:
                self._move_to(s, *s.hold, dt_s)
                return 0
            if s.mode == _MODE_RTL:
                home = cfg.home
                if self._horizontal_m(s, home.lat_deg, home.lon_deg) > 0.5:
                    self._move_to(s, home.lat_deg, home.lon_deg, max(s.alt_rel_m, 10.0), dt_s)
                else:
                    s.mode = _MODE_LAND
                return 0
            if s.mode == _MODE_LAND:
                self._move_to(s, s.lat_deg, s.lon_deg, 0.0, dt_s)
                if s.alt_rel_m <= 0.01:
                    s.alt_rel_m, s.in_air, s.armed, s.mode = 0.0, False, False, _MODE_READY
                return 0
            if s.mode == _MODE_MISSION:
                return self._step_mission(s, dt_s)
            return 0

    def _step_mission(self, s: _State, dt_s: float) -> int:
        completed = 0
        budget_s = dt_s
        for _ in range(len(s.mission) + 1):
            if s.current_seq >= len(s.mission):
                s.mode = _MODE_HOLD
                s.hold = (s.lat_deg, s.lon_deg, s.alt_rel_m)
                return completed
            item = s.mission[s.current_seq]
            done, budget_s = self._fly_item(s, item, budget_s)
            if not done:
                return completed
            s.reached_seq = item.seq
            completed += 1
            s.current_seq += 1
            if budget_s <= 0:
                return completed
        return completed

    def _fly_item(self, s: _State, item: _Item, dt_s: float) -> tuple[bool, float]:
        """Work on one item for up to ``dt_s``; return (done, time left)."""
        cmd = item.command
        if cmd == MavCmd.DO_CHANGE_SPEED:
            if item.param2 > 0:
                s.speed_m_s = float(item.param2)
            return True, dt_s
        if self.config.autopilot is Autopilot.ARDUPILOT and item.seq == 0:
            return True, dt_s  # home
        if cmd == MavCmd.NAV_TAKEOFF:
            self._move_to(s, s.lat_deg, s.lon_deg, item.z, dt_s)
            return abs(s.alt_rel_m - item.z) < 0.3, 0.0
        if cmd in (MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_LAND):
            s.mode = _MODE_RTL if cmd == MavCmd.NAV_RETURN_TO_LAUNCH else _MODE_LAND
            return True, 0.0
        if cmd in (
            MavCmd.NAV_WAYPOINT,
            MavCmd.NAV_SPLINE_WAYPOINT,
            MavCmd.NAV_LOITER_UNLIM,
            MavCmd.NAV_LOITER_TIME,
        ):
            lat, lon = item.x / 1e7, item.y / 1e7
            if item.x == 0 and item.y == 0:
                lat, lon = s.lat_deg, s.lon_deg
            alt = item.z
            used_s = self._move_to(s, lat, lon, alt, dt_s)
            radius = self.config.acceptance_radius_m
            if cmd == MavCmd.NAV_WAYPOINT and item.param2 > 0:
                radius = float(item.param2)
            arrived = self._distance_m(s, lat, lon, alt) <= radius
            if cmd == MavCmd.NAV_LOITER_UNLIM:
                return False, 0.0
            return arrived, dt_s - used_s if arrived else 0.0
        return True, dt_s  # commands the simulation does not model complete at once

    def _move_to(self, s: _State, lat: float, lon: float, alt_rel_m: float, dt_s: float) -> float:
        """Move toward the target at the speed and climb limits; return time used."""
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt_rel_m, s.lat_deg, s.lon_deg, s.alt_rel_m)
        dist = math.sqrt(e * e + n * n + u * u)
        if dist < 1e-6:
            return 0.0
        speed = s.speed_m_s if s.mode == _MODE_MISSION else self.config.cruise_speed_m_s
        limit = self.config.climb_speed_m_s if u > 0 else self.config.descent_speed_m_s
        if abs(u) > 1e-9:
            speed = min(speed, limit * dist / abs(u))
        step = speed * dt_s
        if step >= dist:
            s.lat_deg, s.lon_deg, s.alt_rel_m = lat, lon, alt_rel_m
            return dist / speed
        k = step / dist
        s.lat_deg, s.lon_deg, s.alt_rel_m = pymap3d.enu2geodetic(
            e * k, n * k, u * k, s.lat_deg, s.lon_deg, s.alt_rel_m
        )
        s.lat_deg, s.lon_deg, s.alt_rel_m = float(s.lat_deg), float(s.lon_deg), float(s.alt_rel_m)
        return dt_s

    @staticmethod
    def _distance_m(s: _State, lat: float, lon: float, alt_rel_m: float) -> float:
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt_rel_m, s.lat_deg, s.lon_deg, s.alt_rel_m)
        return math.sqrt(e * e + n * n + u * u)

    @staticmethod
    def _horizontal_m(s: _State, lat: float, lon: float) -> float:
        e, n, _u = pymap3d.geodetic2enu(lat, lon, s.alt_rel_m, s.lat_deg, s.lon_deg, s.alt_rel_m)
        return math.hypot(e, n)

    # ------------------------------------------------------------------ telemetry
    async def _publish_loop(self) -> None:
        from mavsdk.plugins.telemetry_server import (
            Battery,
            Heading,
            LandedState,
            Position,
            VelocityNed,
            VtolState,
        )

        period_s = 1.0 / self.config.position_hz
        home = self.config.home
        home_pos = Position(home.lat_deg, home.lon_deg, home.alt_m, 0.0)
        tick = 0
        while True:
            with self._lock:
                s = replace(self._state, mission=[])
            position = Position(s.lat_deg, s.lon_deg, home.alt_m + s.alt_rel_m, s.alt_rel_m)
            try:
                await self._telemetry.publish_position(position, VelocityNed(0.0, 0.0, 0.0), Heading(0.0))
                if tick % max(1, round(self.config.position_hz / 2)) == 0:
                    landed = LandedState.IN_AIR if s.in_air else LandedState.ON_GROUND
                    await self._telemetry.publish_extended_sys_state(VtolState.UNDEFINED, landed)
                if tick % max(1, round(self.config.position_hz)) == 0:
                    await self._telemetry.publish_home(home_pos)
                    remaining = max(0.0, 100.0 * (1.0 - s.sim_time_s / self.config.battery_capacity_s))
                    battery = Battery(16.0, remaining)
                    await self._telemetry.publish_sys_status(battery, True, True, True, True, True)
                    await self._telemetry.publish_battery(battery)
            except Exception:
                pass  # a publish racing shutdown
            tick += 1
            await asyncio.sleep(period_s)


async def run_sim(
    config: SimConfig, *, duration_s: float | None = None, on_ready=None, stop: asyncio.Event | None = None
) -> None:
    """Run the simulated vehicle until ``stop`` is set or cancelled (or for ``duration_s`` wall seconds)."""
    stop = stop or asyncio.Event()
    async with SimVehicle(config) as sim:
        if on_ready is not None:
            on_ready(sim)
        try:
            await asyncio.wait_for(stop.wait(), duration_s)
        except asyncio.TimeoutError:
            pass
