"""Flight modes as each autopilot numbers them (HEARTBEAT ``custom_mode``, DO_SET_MODE)."""

from __future__ import annotations

from pso_mission.mission import Autopilot

from .physics import MODE_HOLD, MODE_LAND, MODE_MISSION, MODE_READY, MODE_RTL, MODE_TAKEOFF

__all__ = ["custom_mode", "mode_from_custom"]

# PX4 custom mode: main mode in bits 16-23, sub mode in bits 24-31.
_PX4_MAIN_AUTO = 4
_PX4_MAIN_POSCTL = 3
_PX4_SUB_READY, _PX4_SUB_TAKEOFF, _PX4_SUB_LOITER, _PX4_SUB_MISSION = 1, 2, 3, 4
_PX4_SUB_RTL, _PX4_SUB_LAND = 5, 6
# ArduCopter modes.
_APM_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9}


def custom_mode(autopilot: Autopilot, mode: str) -> int:
    """The HEARTBEAT ``custom_mode`` of the simulator's ``mode`` on ``autopilot``."""
    if autopilot is Autopilot.ARDUPILOT:
        return _APM_MODES[
            {
                MODE_READY: "STABILIZE",
                MODE_TAKEOFF: "GUIDED",
                MODE_HOLD: "GUIDED",
                MODE_MISSION: "AUTO",
                MODE_RTL: "RTL",
                MODE_LAND: "LAND",
            }[mode]
        ]
    main, sub = {
        MODE_READY: (_PX4_MAIN_AUTO, _PX4_SUB_LOITER),
        MODE_TAKEOFF: (_PX4_MAIN_AUTO, _PX4_SUB_TAKEOFF),
        MODE_HOLD: (_PX4_MAIN_AUTO, _PX4_SUB_LOITER),
        MODE_MISSION: (_PX4_MAIN_AUTO, _PX4_SUB_MISSION),
        MODE_RTL: (_PX4_MAIN_AUTO, _PX4_SUB_RTL),
        MODE_LAND: (_PX4_MAIN_AUTO, _PX4_SUB_LAND),
    }[mode]
    return (main << 16) | (sub << 24)


def mode_from_custom(autopilot: Autopilot, custom: int, sub: int = 0) -> str | None:
    """The simulator's mode for DO_SET_MODE's custom mode (PX4: main mode, ``sub`` mode); None if unknown."""
    if autopilot is Autopilot.ARDUPILOT:
        names = {v: k for k, v in _APM_MODES.items()}
        name = names.get(custom)
        return {
            "AUTO": MODE_MISSION,
            "GUIDED": MODE_HOLD,
            "LOITER": MODE_HOLD,
            "RTL": MODE_RTL,
            "LAND": MODE_LAND,
            "STABILIZE": MODE_READY,
        }.get(name or "")
    if custom == _PX4_MAIN_AUTO:
        return {
            _PX4_SUB_MISSION: MODE_MISSION,
            _PX4_SUB_LOITER: MODE_HOLD,
            _PX4_SUB_TAKEOFF: MODE_TAKEOFF,
            _PX4_SUB_RTL: MODE_RTL,
            _PX4_SUB_LAND: MODE_LAND,
        }.get(sub)
    if custom == _PX4_MAIN_POSCTL:
        return MODE_HOLD
    return None
