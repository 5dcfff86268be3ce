"""Commands a user sends to a flying vehicle: hold, return to launch, land; each one confirmed.

An autopilot may acknowledge a mode change it then does not make (PX4 acknowledged a
mission start it refused, AUTOPILOT-NOTES), so each command is followed until the
vehicle reports the new flight mode (or, for land, that it is on the ground already).
"""

from __future__ import annotations

import asyncio
import enum

from pso_mission.errors import InputError, VehicleError

from .status import first_value

__all__ = ["VehicleCommand", "send_command", "hold", "return_to_launch", "land"]


class VehicleCommand(str, enum.Enum):
    """What a user (or ``fly --on-interrupt``) can ask of a flying vehicle."""

    HOLD = "hold"
    RTL = "rtl"
    LAND = "land"

    @classmethod
    def parse(cls, value: str) -> "VehicleCommand":
        try:
            return cls(value)
        except ValueError:
            raise InputError(f"unknown vehicle command {value!r}: use {', '.join(c.value for c in cls)}") from None


# The flight modes (MAVSDK names) that show each command took effect. A vehicle
# returning lands at the end, and one landing may already be down (READY/ON_GROUND).
_CONFIRMING_MODES = {
    VehicleCommand.HOLD: ("HOLD",),
    VehicleCommand.RTL: ("RETURN_TO_LAUNCH", "LAND"),
    VehicleCommand.LAND: ("LAND",),
}


async def _mode_reached(link, modes: tuple[str, ...], timeout_s: float, *, landed_counts: bool) -> str | None:
    """The first flight mode in ``modes`` the vehicle reports within ``timeout_s``; None if not.

    With ``landed_counts``, a vehicle that reports being disarmed counts too (as
    ``"LANDED"``): a fast vehicle (or a sped-up simulator) can return and land between
    two reports of its mode, which come with the heartbeat, once a second.
    """
    def name(mode) -> str:
        return getattr(mode, "name", str(mode))

    def done(mode) -> bool:
        return name(mode) in modes or (landed_counts and link.armed is False)

    mode = await first_value(link.telemetry.subscribe_flight_mode(), timeout_s, done)
    if mode is None:
        return None
    return name(mode) if name(mode) in modes else "LANDED"


async def send_command(link, command: VehicleCommand | str, *, timeout_s: float | None = None) -> str:
    """Send ``command`` and wait until the vehicle shows it; return the flight mode it reported.

    Raises :class:`VehicleError` when the vehicle refuses or does not switch within
    ``timeout_s`` (default: the link's ``mode_timeout_s``).
    """
    from mavsdk.plugins.action import ActionError

    command = VehicleCommand.parse(command) if isinstance(command, str) else command
    timeout_s = timeout_s or link.options.mode_timeout_s
    call = {
        VehicleCommand.HOLD: link.action.hold,
        VehicleCommand.RTL: link.action.return_to_launch,
        VehicleCommand.LAND: link.action.land,
    }[command]
    await link.ensure_single_vehicle()  # never command one of two vehicles answering with one id
    try:
        await asyncio.wait_for(call(), timeout_s)
    except ActionError as exc:
        reason = getattr(exc.result, "name", str(exc.result))
        raise VehicleError(f"the vehicle refused {command.value}: {reason}") from exc
    except asyncio.TimeoutError:
        raise VehicleError(f"no answer to {command.value} within {timeout_s:g} s") from None
    was_armed = link.armed
    mode = await _mode_reached(
        link, _CONFIRMING_MODES[command], timeout_s,
        landed_counts=command is not VehicleCommand.HOLD and was_armed is not False,
    )
    if mode is None:
        raise VehicleError(
            f"the vehicle accepted {command.value} but did not switch to {'/'.join(_CONFIRMING_MODES[command])} "
            f"within {timeout_s:g} s"
        )
    return mode


async def hold(link, **kw) -> str:
    """Position hold (PX4 Hold/LOITER; ArduPilot's MAVSDK hold is GUIDED at the current position)."""
    return await send_command(link, VehicleCommand.HOLD, **kw)


async def return_to_launch(link, **kw) -> str:
    """Return to the vehicle's home and land there."""
    return await send_command(link, VehicleCommand.RTL, **kw)


async def land(link, **kw) -> str:
    """Land where the vehicle is."""
    return await send_command(link, VehicleCommand.LAND, **kw)
