"""How each autopilot stores and echoes mission items, and the read-back comparison.

:func:`compare_items` checks a read-back against the upload field by field, looking
only at what that autopilot stores (AUTOPILOT-NOTES.md).
"""

from __future__ import annotations

import math
import struct
from dataclasses import fields
from typing import Sequence

from pso_mission.mission import Autopilot, MavCmd, MavFrame, MissionItem, MissionType

__all__ = ["compare_items"]

_ITEM_FIELDS = tuple(f.name for f in fields(MissionItem))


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

    >>> from dataclasses import replace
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
