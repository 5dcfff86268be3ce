"""Flight modes as each autopilot numbers them (HEARTBEAT ``custom_mode``, DO_SET_MODE)."""

from __future__ import annotations

from pso_mission.mavlink.mission import Autopilot, CopterMode, Px4AutoMode, Px4MainMode

from .physics import MODE_HOLD, MODE_LAND, MODE_MISSION, MODE_READY, MODE_RTL, MODE_TAKEOFF, SimState

__all__ = ["custom_mode", "mode_from_custom", "reported_custom_mode"]

_COPTER = {
    MODE_READY: CopterMode.STABILIZE,
    MODE_TAKEOFF: CopterMode.GUIDED,
    MODE_HOLD: CopterMode.BRAKE,  # what MAVSDK 4.1's hold() asks of ArduCopter (GUIDED shows as offboard)
    MODE_MISSION: CopterMode.AUTO,
    MODE_RTL: CopterMode.RTL,
    MODE_LAND: CopterMode.LAND,
}
_FROM_COPTER = {
    CopterMode.AUTO: MODE_MISSION,
    CopterMode.GUIDED: MODE_HOLD,
    CopterMode.LOITER: MODE_HOLD,
    CopterMode.BRAKE: MODE_HOLD,
    CopterMode.RTL: MODE_RTL,
    CopterMode.LAND: MODE_LAND,
    CopterMode.STABILIZE: MODE_READY,
}
_PX4_AUTO = {
    MODE_READY: Px4AutoMode.LOITER,
    MODE_TAKEOFF: Px4AutoMode.TAKEOFF,
    MODE_HOLD: Px4AutoMode.LOITER,
    MODE_MISSION: Px4AutoMode.MISSION,
    MODE_RTL: Px4AutoMode.RTL,
    MODE_LAND: Px4AutoMode.LAND,
}
_FROM_PX4_AUTO = {
    Px4AutoMode.MISSION: MODE_MISSION,
    Px4AutoMode.LOITER: MODE_HOLD,
    Px4AutoMode.TAKEOFF: MODE_TAKEOFF,
    Px4AutoMode.RTL: MODE_RTL,
    Px4AutoMode.LAND: MODE_LAND,
}


def custom_mode(autopilot: Autopilot, mode: str) -> int:
    """The HEARTBEAT ``custom_mode`` of the simulator's ``mode`` on ``autopilot``.

    >>> custom_mode(Autopilot.ARDUPILOT, MODE_MISSION)
    3
    """
    if autopilot is Autopilot.ARDUPILOT:
        return int(_COPTER[mode])
    # PX4: main mode in bits 16-23, sub mode in bits 24-31.
    return (int(Px4MainMode.AUTO) << 16) | (int(_PX4_AUTO[mode]) << 24)


def mode_from_custom(autopilot: Autopilot, custom: int, sub: int = 0) -> str | None:
    """The simulator's mode for DO_SET_MODE's custom mode (PX4: main mode, ``sub`` mode); None if unknown."""
    if autopilot is Autopilot.ARDUPILOT:
        return _FROM_COPTER.get(custom)
    if custom == Px4MainMode.AUTO:
        return _FROM_PX4_AUTO.get(sub)
    if custom == Px4MainMode.POSCTL:
        return MODE_HOLD
    return None


def reported_custom_mode(s: SimState, autopilot: Autopilot) -> int:
    """The ``custom_mode`` the vehicle reports in state ``s`` (the caller holds its lock).

    The mode a command set (ArduCopter's GUIDED or BRAKE for a hold, say) while the
    vehicle is still in the state that command made; once landed and disarmed, the mode it
    landed in (real autopilots stay in RTL or LAND); otherwise the state's mode.

    >>> from pso_mission.mavlink.mission import CopterMode
    >>> s = SimState(0.0, 0.0, 0.0, mode=MODE_READY, landed_in=MODE_RTL)
    >>> CopterMode(reported_custom_mode(s, Autopilot.ARDUPILOT)).name
    'RTL'
    """
    if s.custom_mode is not None and s.custom_mode[1] == s.mode:
        return s.custom_mode[0]
    if s.mode == MODE_READY and not s.armed and s.landed_in is not None:
        return custom_mode(autopilot, s.landed_in)
    return custom_mode(autopilot, s.mode)
