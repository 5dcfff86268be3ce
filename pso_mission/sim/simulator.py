"""The simulated vehicle: MAVSDK's server plugins wired to the state, physics and commands.

It plays the vehicle side of the MAVLink link the way PX4 SITL does: it sends to
``127.0.0.1:14540`` (the port MAVSDK apps listen on with ``udpin://127.0.0.1:14540``),
uses system id 1 / component id 1, and answers mission upload and download
(``mission_raw_server``), arming (``action_server``), takeoff and mode changes, while
publishing position, home, landed state and battery (``telemetry_server``).

The link is MAVSDK's ``raw://`` connection fed by our own UDP socket bound to the
loopback address (:mod:`.udp`). Owning the bytes lets the vehicle heartbeat as PX4 or
ArduPilot and store the mission as that autopilot does (:mod:`.rewrite`), and reject one
item on request, as a real vehicle's MISSION_ACK error would.
"""

from __future__ import annotations

import asyncio
import json
import threading
from dataclasses import replace
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from pso_mission.mavlink.autopilot import model_for
from pso_mission.errors import InputError
from pso_mission.mavlink.mission import Autopilot, MavCmd, MissionItem, MissionType

from . import commands, physics
from .config import SimConfig
from .mission_protocol import MissionServer
from .modes import reported_custom_mode
from .physics import SimState, StoredItem
from .rewrite import rewrite_heartbeat, rewrite_home, rewrite_position_time
from .telemetry import publish_loop
from .udp import UdpLink

__all__ = ["SimVehicle", "run_sim"]


class SimVehicle:
    """The simulated vehicle; ``async with SimVehicle(config) as sim: ...`` runs it.

    ``state_snapshot()`` returns (lat_deg, lon_deg, alt_rel_m, mode, current_seq) for
    tests; everything else is observed through MAVLink.
    """

    def __init__(self, config: SimConfig = SimConfig()) -> None:
        if config.speedup <= 0:
            raise InputError(f"speedup must be positive, got {config.speedup}")
        if not 1 <= config.system_id <= 255:
            raise InputError(f"system id must be 1 to 255, got {config.system_id}")
        if config.autopilot not in (Autopilot.PX4, Autopilot.ARDUPILOT):
            raise InputError(
                f"simulated autopilot must be px4 or ardupilot, got {config.autopilot.value}"
            )
        self.config = config
        home = config.home
        self._state = SimState(home.lat_deg, home.lon_deg, 0.0, speed_m_s=config.cruise_speed_m_s)
        self._lock = threading.Lock()
        self._position_time_s = 0.0  # simulated time of the position being published
        self._first_arm_request_s: float | None = None  # vehicle time of the first arm request (arm_delay_s)
        self._send_lock = threading.Lock()
        self._tasks: list[asyncio.Task] = []
        self._stop = threading.Event()
        self._mav_out = mavlink2.MAVLink(None, srcSystem=config.system_id, srcComponent=1)
        self._mav_out.robust_parsing = True
        self._mav_in = mavlink2.MAVLink(None)
        self._mav_in.robust_parsing = True
        self._mavsdk = None
        self._link: UdpLink | None = None
        self._reader: threading.Thread | None = None
        self.model = model_for(config.autopilot)
        self.missions = MissionServer(
            self.model, system_id=config.system_id, home=config.home, encoder=self._mav_out,
            send=self._send_own, on_stored=self._on_stored, on_current=self._on_set_current, reject_seq=config.reject_seq,
            receive_timeout_s=config.mission_timeout_s, request_retry_s=config.mission_retry_s,
        )

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        from mavsdk import ComponentType
        from mavsdk.asyncio import Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action_server import ActionServerAsync
        from mavsdk.asyncio.plugins.mavlink_direct_server import MavlinkDirectServerAsync
        from mavsdk.asyncio.plugins.param_server import ParamServerAsync
        from mavsdk.asyncio.plugins.telemetry_server import TelemetryServerAsync

        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = self.config.system_id
        self._mavsdk = Mavsdk(cfg)
        if self.config.message_timeout_s is not None:
            from pso_mission.vehicle.mavsdk_setup import set_message_timeout

            set_message_timeout(self._mavsdk, self.config.message_timeout_s)
        self._link = UdpLink(self.config.connect_url)
        # Subscribe first so nothing MAVSDK sends is lost (it warns, harmlessly).
        self._raw_sub = self._mavsdk._mavsdk.subscribe_raw_bytes_to_be_sent(self._on_outgoing)
        await self._mavsdk.add_any_connection("raw://")
        server = await self._mavsdk.server_component()
        self._telemetry = TelemetryServerAsync(server)
        self._action = ActionServerAsync(server)
        self._direct = MavlinkDirectServerAsync(server)
        # The navigation parameters of the autopilot it imitates, as that autopilot names them (issue #17).
        self._params = ParamServerAsync(server)
        for name, value in self.config.flight_limits().params:
            await self._params.provide_param_float(name, float(value))
        await self._action.set_armable(True, True)
        await self._action.set_disarmable(True, True)
        await self._action.set_allow_takeoff(True)
        from mavsdk.plugins.action_server import AllowableFlightModes

        await self._action.set_allowable_flight_modes(AllowableFlightModes(*([True] * 7)))
        self._reader = threading.Thread(target=self._read_loop, name="sim-link", daemon=True)
        self._reader.start()
        loop = asyncio.get_running_loop()
        for coro in (
            self._watch_arm(),
            self._watch_command(int(MavCmd.NAV_TAKEOFF), self._locked(commands.takeoff, self.config), ack=False),
            self._watch_command(int(MavCmd.MISSION_START), self._on_mission_start),
            self._watch_command(int(MavCmd.NAV_LAND), self._locked(commands.land, self.config)),
            self._watch_command(int(MavCmd.NAV_RETURN_TO_LAUNCH), self._locked(commands.rtl, self.config)),
            self._physics_loop(),
            self._heartbeat_loop(),
            publish_loop(self._telemetry, self.config, self._snapshot, self._position_taken),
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
        # A cancelled task's MAVSDK call may still run in the loop's executor thread: let it
        # finish before the instance is destroyed under it (it outlived the sim otherwise).
        try:
            await asyncio.wait_for(asyncio.get_running_loop().shutdown_default_executor(), 5.0)
        except (asyncio.TimeoutError, RuntimeError):
            pass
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
            self.missions.tick()
            if not data or self._mavsdk is None:
                continue
            data = self._filter_incoming(data)
            if data and self._mavsdk is not None:
                try:
                    self._mavsdk._mavsdk.pass_received_raw_bytes(data)
                except Exception:  # destroyed during shutdown
                    return

    def _filter_incoming(self, data: bytes) -> bytes:
        """The bytes to pass to MAVSDK: all but the messages this vehicle answers itself.

        Those are the mission protocol (:class:`MissionServer`, from the autopilot model)
        and the mode changes: ``action_server`` knows only PX4's modes, and on PX4 it
        answered a hold in mission mode with TEMPORARILY_REJECTED while the state switched
        anyway (the second ``fly`` then aborted in MAVSDK's arm); one answer, from the state.
        """
        try:
            msgs = self._mav_in.parse_buffer(data) or []
        except Exception:
            return data
        passed = []
        for msg in msgs:
            if self.missions.handle(msg):
                continue
            if (
                msg.get_type() == "COMMAND_LONG"
                and msg.command == MavCmd.DO_SET_MODE
                and msg.target_system == self.config.system_id
            ):
                result = self._on_set_mode({"param2": msg.param2, "param3": msg.param3})
                ack = self._mav_out.command_ack_encode(
                    msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                )
                self._send_own(ack)
                continue
            if (
                msg.get_type() == "COMMAND_LONG"
                and msg.command == MavCmd.COMPONENT_ARM_DISARM
                and msg.target_system == self.config.system_id
                and msg.param1 == 1.0
            ):
                with self._lock:
                    refusal = commands.arm_refusal(self._state, self.config)
                    refusal = refusal or self._arm_delayed()
                if refusal is not None:
                    # As ArduCopter does: the reason as STATUSTEXT, the command FAILED.
                    self._send_own(self._mav_out.statustext_encode(mavlink2.MAV_SEVERITY_CRITICAL, refusal.encode()))
                    self._send_own(self._mav_out.command_ack_encode(
                        msg.command, mavlink2.MAV_RESULT_FAILED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                    ))
                    continue
            passed.append(msg.get_msgbuf())
        return b"".join(passed)

    def _position_taken(self, sim_time_s: float) -> None:
        """The telemetry loop is about to publish the position of ``sim_time_s`` (simulated seconds)."""
        self._position_time_s = sim_time_s

    def _arm_delayed(self) -> str | None:
        """The refusal of an arm request within ``arm_delay_s`` of the first one (under the lock), or None."""
        if self.config.arm_delay_s <= 0 or self._state.armed:
            return None
        now = self._state.sim_time_s
        first = self._first_arm_request_s
        if first is None:
            first = self._first_arm_request_s = now
        if now - first < self.config.arm_delay_s:
            return "PreArm: checks still running"
        return None

    def _send_own(self, msg) -> None:
        with self._send_lock:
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
        if len(msgs) != 1 or msgs[0].get_type() not in ("HEARTBEAT", "HOME_POSITION", "AUTOPILOT_VERSION", "GLOBAL_POSITION_INT"):
            self._link.send(data)
            return
        msg = msgs[0]
        if msg.get_type() == "HEARTBEAT":
            with self._lock:
                s = self._state
                armed, custom, in_air = s.armed, reported_custom_mode(s, self.config.autopilot), s.in_air
            rewrite_heartbeat(msg, self.config.autopilot, armed=armed, custom=custom, in_air=in_air)
        elif msg.get_type() == "GLOBAL_POSITION_INT":
            # The time of the state the position was taken from, not of its sending.
            rewrite_position_time(msg, self._position_time_s)
        elif msg.get_type() == "AUTOPILOT_VERSION":
            # Our mission server speaks MISSION_ITEM_INT (MAVSDK's client insists on the flag).
            msg.capabilities |= mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        else:
            with self._lock:
                home = commands.home(self._state, self.config)
            rewrite_home(msg, home)
        header = msg.get_header()
        packer = mavlink2.MAVLink(None, srcSystem=header.srcSystem, srcComponent=header.srcComponent)
        packer.seq = header.seq
        self._link.send(msg.pack(packer))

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

    def _locked(self, handler: Callable, *args) -> Callable[[dict], int]:
        """``handler(state, *args, fields)`` run under the state's lock."""

        def run(fields: dict) -> int:
            with self._lock:
                return handler(self._state, *args, fields)

        return run

    def _on_set_mode(self, fields: dict) -> int:
        if self.missions.receiving:
            return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED  # fly only a complete mission
        with self._lock:
            return commands.set_mode(self._state, self.config, fields)

    async def _watch_arm(self) -> None:
        async for _result, arm in self._action.subscribe_arm_disarm():
            with self._lock:
                s = self._state
                if arm.arm:
                    commands.armed(s, self.config)
                    self.missions.home = commands.home(s, self.config)  # ArduPilot's seq 0
                elif not s.in_air or arm.force:
                    physics.disarm(s, self.config)

    def _on_stored(self, mission_type: int, items: list[MissionItem]) -> None:
        """A store changed (called by the mission server under its lock): fly the new mission from its start."""
        if mission_type != MissionType.MISSION:
            return  # fence and rally are stored, not flown here
        stored = [
            StoredItem(
                i.seq, int(i.frame), int(i.command), i.current, i.autocontinue, i.param1, i.param2,
                i.param3, i.param4, i.x, i.y, i.z, int(i.mission_type),
            )
            for i in items
        ]
        with self._lock:
            self._state.mission = stored
            self._state.current_seq = self.missions.current_seq  # the autopilot model's rule (0 but for PX4)
            self._state.loiter_since_s = None
            self._state.reached_seq = -1

    def _on_set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT (called by the mission server under its lock)."""
        with self._lock:
            self._state.current_seq = int(seq)
            self._state.loiter_since_s = None
            self._state.reached_seq = -1

    def _on_mission_start(self, fields: dict) -> int:
        if self.missions.receiving:
            return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED  # an upload is still arriving
        with self._lock:
            return commands.mission_start(self._state, self.config, fields)

    async def _heartbeat_loop(self) -> None:
        """Extra heartbeats at ``config.heartbeat_hz`` (see :class:`SimConfig`)."""
        if not self.config.heartbeat_hz > 0:
            return
        while True:
            await asyncio.sleep(1.0 / self.config.heartbeat_hz)
            msg = self._mav_out.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 0, 0, 0)
            with self._lock:
                s = self._state
                armed, custom, in_air = s.armed, reported_custom_mode(s, self.config.autopilot), s.in_air
            rewrite_heartbeat(msg, self.config.autopilot, armed=armed, custom=custom, in_air=in_air)
            self._send_own(msg)

    # ------------------------------------------------------------------ flight
    async def _physics_loop(self) -> None:
        import time

        dt_wall_s = 1.0 / self.config.step_hz
        progress_every = max(1, round(self.config.step_hz / 2))  # MISSION_CURRENT at 2 Hz, and on change
        tick = 0
        last = time.monotonic()
        while True:
            await asyncio.sleep(dt_wall_s)
            # Simulated time follows the wall clock times the speed-up even when the loop
            # runs late (a busy machine), so flight times measured on the ground are true.
            now = time.monotonic()
            elapsed_s, last = min(now - last, 1.0), now
            with self._lock:
                before = self._state.current_seq
            completed = self._step(elapsed_s * self.config.speedup)
            with self._lock:
                after = self._state.current_seq
            self.missions.set_current(after)
            for seq in range(before, before + completed):
                self._send_own(self.missions.item_reached(seq))
            if completed or after != before or tick % progress_every == 0:
                self._send_own(self.missions.mission_current())
            tick += 1

    def _step(self, dt_s: float) -> int:
        """Advance the simulation by ``dt_s``; return how many mission items completed."""
        with self._lock:
            completed = physics.step(self._state, self.config, dt_s)
            if commands.update_home(self._state, self.config):
                self.missions.home = commands.home(self._state, self.config)
            return completed

    def _snapshot(self) -> SimState:
        with self._lock:
            return replace(self._state, mission=[])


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
