"""One model of each autopilot: how it stores and echoes mission items, where it keeps its home, in which modes it arms.

Written once from the autopilots' sources (PX4 ``mavlink_mission.cpp``, ArduPilot
``AP_Mission.cpp`` and ``MissionItemProtocol.cpp``) and what their SITLs showed
(AUTOPILOT-NOTES.md, docs/bridge.md), and used by all three parties that need it:

- the mission builder (:mod:`pso_mission.mavlink.missionbuild`, :mod:`pso_mission.vehicle.items`):
  the frame of each command, spline support, seq 0 home, fence storage limits;
- the upload verifier (:func:`compare_items`): a read-back is compared field by field
  with :meth:`AutopilotModel.echo` of what was sent, skipping only the fields the model
  says it cannot predict (ArduPilot's home at seq 0, PX4's unstored takeoff pitch...);
- the built-in vehicle (:mod:`pso_mission.sim`): it refuses what :meth:`AutopilotModel.check`
  refuses and answers a download with :meth:`AutopilotModel.echo` of what it stored, so it
  is not a second hand-written copy of these rules.

Beyond the mission store, the vehicle rules that the ground side and the built-in vehicle
both depend on (checked on ArduCopter 4.7-dev and PX4 v1.16.2 SITL, docs/bridge.md):

- **where home is**: both reset home to where the vehicle arms; PX4 also moves it to
  where a landed, disarmed vehicle stands once it is more than about a metre away
  (``HomePosition::hasMovedFromCurrentHomeLocation``), ArduCopter keeps it;
- **the current item after an upload** (:meth:`AutopilotModel.current_after_upload`): PX4
  ignores an upload identical to its stored mission (same CRC), so its current item stays
  where the last flight left it, and a read-back shows item 0 as not current;
- **arming**: ArduCopter arms only in some modes (not BRAKE, which is what MAVSDK's hold
  asks of it, nor LAND, RTL or AUTO) and says ``Arm: BRAKE mode not armable``;
  ``launch_mode`` is the mode to put it in first (GUIDED: it arms from a ground station and
  takes off there).

>>> from pso_mission.mavlink.mission import MavCmd, MavFrame, MissionItem
>>> wp = MissionItem(1, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, param2=2.0, z=16.3)
>>> echo = model_for(Autopilot.ARDUPILOT).echo(wp)
>>> echo.item.param2, round(echo.item.z, 4)   # Copter keeps only param1; whole centimetres
(0.0, 16.29)
>>> model_for(Autopilot.PX4).echo(wp).item.frame   # PX4 reads frame 3 back as 6
<MavFrame.GLOBAL_RELATIVE_ALT_INT: 6>
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, fields, replace
from typing import Sequence

from pso_mission.mavlink.mission import Autopilot, CopterMode, MavCmd, MavFrame, MissionItem, MissionResult, MissionType, deg_to_e7
from pso_mission.model.geodesy import GeoPoint

__all__ = ["AutopilotModel", "Echo", "model_for", "compare_items"]

_ITEM_FIELDS = tuple(f.name for f in fields(MissionItem))
_PARAMS = ("param1", "param2", "param3", "param4")
_GLOBAL_FRAMES = frozenset({MavFrame.GLOBAL, MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_INT, MavFrame.GLOBAL_RELATIVE_ALT_INT})
_RELATIVE_FRAMES = frozenset({MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT})
_FENCE_COMMANDS = frozenset({
    MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MavCmd.NAV_FENCE_CIRCLE_INCLUSION, MavCmd.NAV_FENCE_CIRCLE_EXCLUSION,
})

# PX4 parse_mavlink_mission_item(): commands accepted in a global frame, and in frame 2.
_PX4_GLOBAL_COMMANDS = frozenset({
    MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TIME, MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF,
    MavCmd.NAV_LOITER_TO_ALT, MavCmd.DO_SET_ROI, MavCmd.DO_SET_ROI_LOCATION, MavCmd.NAV_VTOL_TAKEOFF,
    MavCmd.NAV_VTOL_LAND, MavCmd.NAV_RALLY_POINT, *_FENCE_COMMANDS,
})
_PX4_MISSION_FRAME_COMMANDS = frozenset({
    MavCmd.DO_CHANGE_SPEED, MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.DO_SET_HOME, MavCmd.DO_LAND_START, MavCmd.DO_SET_ROI,
})
# ArduPilot AP_Mission::stored_in_location(): commands that keep a position (and so a frame).
_APM_LOCATION_COMMANDS = frozenset({
    MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TURNS, MavCmd.NAV_LOITER_TIME,
    MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF, MavCmd.NAV_CONTINUE_AND_CHANGE_ALT, MavCmd.NAV_LOITER_TO_ALT,
    MavCmd.NAV_SPLINE_WAYPOINT, MavCmd.NAV_GUIDED_ENABLE, MavCmd.DO_SET_HOME, MavCmd.DO_RETURN_PATH_START,
    MavCmd.DO_LAND_START, MavCmd.DO_GO_AROUND, MavCmd.DO_SET_ROI_LOCATION, MavCmd.DO_SET_ROI,
    MavCmd.NAV_VTOL_TAKEOFF, MavCmd.NAV_VTOL_LAND, MavCmd.NAV_PAYLOAD_PLACE, MavCmd.NAV_RALLY_POINT,
    *_FENCE_COMMANDS,
})


@dataclass(frozen=True)
class Echo:
    """What a vehicle reports for a stored item: ``item``, except the fields in ``unknown``.

    ``unknown`` names the fields whose reported value the model cannot predict (a
    verifier skips them; the built-in vehicle reports ``item``'s value).
    """

    item: MissionItem
    unknown: frozenset[str] = frozenset()


def f32(value: float) -> float:
    """A float as MAVLink carries it (IEEE float32)."""
    return struct.unpack("<f", struct.pack("<f", float(value)))[0]


def _u16(value: float) -> float:
    """A float parameter stored in ArduPilot's 16-bit ``p1`` (C truncation)."""
    value = float(value)
    return float(math.trunc(value)) if math.isfinite(value) and 0.0 <= value < 65536.0 else 0.0


def _centimetres(z_m: float) -> float:
    """ArduPilot's altitude: whole centimetres, truncated from the float32 value, read back as float32."""
    alt_cm = math.trunc(f32(f32(z_m) * f32(100.0)))
    return f32(f32(alt_cm) * f32(0.01))


@dataclass(frozen=True)
class AutopilotModel:
    """How one autopilot family takes, stores and reports mission items.

    ``fence_max_items``: fence items it can store (ArduCopter: 60 points in its 560-byte
    fence storage, with room for zone headers; PX4: 64 in dataman).
    ``receive_timeout_s``: how long after the last item it received it gives up an
    upload (PX4 5 s, ArduPilot 8 s); ``request_retry_s``: how soon it re-requests an item.
    ``home_at_seq0``: seq 0 of the mission is the vehicle's home (ArduPilot).
    ``requests_int``: it asks for items with MISSION_REQUEST_INT (PX4) or MISSION_REQUEST (ArduPilot).
    ``deny_download_while_receiving``: a download request during an upload is answered
    DENIED (ArduPilot) instead of being ignored (PX4).
    ``writes_in_place``: items are written to the store as they arrive, after the store is
    truncated to the new count (ArduPilot), instead of replacing it only on completion (PX4).
    """

    autopilot: Autopilot
    fence_max_items: int
    receive_timeout_s: float
    request_retry_s: float
    home_at_seq0: bool
    requests_int: bool
    deny_download_while_receiving: bool
    writes_in_place: bool
    supports_splines: bool
    takeoff_first: bool
    #: the custom mode to switch to before arming (ArduCopter GUIDED); None: MAVSDK's hold
    #: where it needs one (PX4 arms in Hold; MAVSDK switches a vehicle in mission or return
    #: mode to hold before arming).
    launch_mode: int | None = None
    #: the custom modes it arms in (None: the model does not restrict arming by mode).
    arming_modes: frozenset[int] | None = None
    #: each custom mode's name, as the autopilot names it in its messages.
    mode_names: tuple[tuple[int, str], ...] = ()
    #: home follows a landed, disarmed vehicle that stands farther than this from it (PX4), metres; None: it stays.
    home_follows_landed_m: float | None = None
    #: an upload identical to the stored mission leaves the current item unchanged (PX4's CRC check).
    keeps_current_on_same_upload: bool = False
    #: after landing (return or land) and disarming it stays in that mode (ArduCopter); else it
    #: reports the mode it was in before (PX4 SITL: MISSION after a return or land commanded from a mission).
    stays_in_landing_mode: bool = False
    #: disarming resets the mission to its first item (ArduCopter's AP_Arming_Copter::disarm);
    #: else a mission start resumes at the current item, restarting only a finished mission
    #: (the last item current: PX4's MissionBase::checkMissionRestart).
    resets_mission_on_disarm: bool = False
    #: a NAV_LOITER_TIME's timer starts once the vehicle is within the waypoint radius
    #: (NAV_ACC_RAD, NAV_MC_ALT_RAD), still braking (PX4); else once it has stopped at the point
    #: (ArduCopter: its S-curve ended there).
    hold_timer_at_acceptance: bool = False

    # ------------------------------------------------------------- vehicle rules
    def arm_refusal(self, custom_mode: int) -> str | None:
        """The text the vehicle answers an arm request with in ``custom_mode``; None if it arms.

        >>> from pso_mission.mavlink.mission import CopterMode
        >>> model_for(Autopilot.ARDUPILOT).arm_refusal(CopterMode.BRAKE)
        'Arm: BRAKE mode not armable'
        >>> model_for(Autopilot.ARDUPILOT).arm_refusal(CopterMode.GUIDED) is None
        True
        """
        if self.arming_modes is None or int(custom_mode) in self.arming_modes:
            return None
        name = dict(self.mode_names).get(int(custom_mode), f"mode {int(custom_mode)}")
        return f"Arm: {name} mode not armable"  # AP_Arming_Copter::arm_checks

    @staticmethod
    def same_mission(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
        """Whether two item lists are one mission as PX4's CRC sees it (``current`` and ``seq`` aside)."""
        return len(a) == len(b) and all(_crc_fields(x) == _crc_fields(y) for x, y in zip(a, b))

    def start_seq(self, current_seq: int, count: int) -> int:
        """The item a mission start on the ground begins at, the current one being ``current_seq`` of ``count``.

        >>> model_for(Autopilot.PX4).start_seq(2, 5), model_for(Autopilot.PX4).start_seq(4, 5)
        (2, 0)
        """
        if self.resets_mission_on_disarm or current_seq + 1 >= count:
            return 0
        return max(int(current_seq), 0)

    def current_after_upload(
        self, stored: Sequence[MissionItem], uploaded: Sequence[MissionItem], current_seq: int
    ) -> int:
        """The vehicle's current mission item after ``uploaded`` replaced ``stored`` (current was ``current_seq``).

        PX4 (``mavlink_mission.cpp``) publishes a new mission only when its CRC (frame,
        command, autocontinue, params and position of each item; not ``current``)
        differs: an identical upload keeps the current item. A new mission starts at the
        item flagged current, else at the old index clamped to it. ArduPilot and others
        start at 0.

        >>> from pso_mission.mavlink.mission import MavCmd, MavFrame, MissionItem
        >>> items = [MissionItem(k, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, current=int(k == 0), z=10.0) for k in range(3)]
        >>> model_for(Autopilot.PX4).current_after_upload(items, items, 2), model_for(Autopilot.ARDUPILOT).current_after_upload(items, items, 2)
        (2, 0)
        """
        if not self.keeps_current_on_same_upload:
            return 0
        if self.same_mission(stored, uploaded):
            return int(current_seq)
        flagged = [i.seq for i in uploaded if i.current]
        if flagged:
            return int(flagged[-1])  # the last one flagged wins, as each flagged item sets it
        return min(max(int(current_seq), 0), max(len(uploaded) - 1, 0))

    # ------------------------------------------------------------- building
    @property
    def do_frame(self) -> MavFrame:
        """The frame for DO_ commands and RTL: 2 (MISSION) on PX4 and generic, 3 on ArduPilot (as Mission Planner writes it)."""
        return MavFrame.GLOBAL_RELATIVE_ALT if self.autopilot is Autopilot.ARDUPILOT else MavFrame.MISSION

    def home_item(self, home: GeoPoint) -> MissionItem:
        """The seq 0 home item (frame 0, AMSL) of an ArduPilot mission."""
        return MissionItem(
            0, MavFrame.GLOBAL, MavCmd.NAV_WAYPOINT,
            x=deg_to_e7(home.lat_deg), y=deg_to_e7(home.lon_deg), z=float(home.alt_m),
        )

    # ------------------------------------------------------------- taking
    def check(self, item: MissionItem) -> MissionResult:
        """What the vehicle answers an uploaded item: ACCEPTED, or the MISSION_ACK error it refuses it with."""
        frame, command = int(item.frame), int(item.command)
        if self.autopilot is Autopilot.PX4:
            if frame in _GLOBAL_FRAMES:
                return MissionResult.ACCEPTED if command in _PX4_GLOBAL_COMMANDS else MissionResult.UNSUPPORTED
            if frame == MavFrame.MISSION:
                return MissionResult.ACCEPTED if command in _PX4_MISSION_FRAME_COMMANDS else MissionResult.UNSUPPORTED
            return MissionResult.UNSUPPORTED_FRAME
        if self.autopilot is Autopilot.ARDUPILOT:
            if command in _APM_LOCATION_COMMANDS and (math.isnan(item.z) or abs(item.z) >= 83000.0):
                return MissionResult.INVALID_PARAM7  # AP_Mission: NaN or beyond LOCATION_ALT_MAX_M
        return MissionResult.ACCEPTED

    # ------------------------------------------------------------- echoing
    def echo(self, item: MissionItem, *, home: GeoPoint | None = None, current_seq: int = 0) -> Echo:
        """What the vehicle reports on download for ``item`` as uploaded (same seq).

        ``home`` is the vehicle's home (ArduPilot reports it at seq 0; without it seq 0 is
        all unknown but its seq); ``current_seq`` the vehicle's current item.
        """
        if self.autopilot is Autopilot.ARDUPILOT:
            return self._echo_ardupilot(item, home)
        if self.autopilot is Autopilot.PX4:
            return self._echo_px4(item, current_seq)
        return Echo(item)

    def _echo_px4(self, item: MissionItem, current_seq: int) -> Echo:
        frame = {MavFrame.GLOBAL: MavFrame.GLOBAL_INT, MavFrame.GLOBAL_RELATIVE_ALT: MavFrame.GLOBAL_RELATIVE_ALT_INT}
        out = replace(item, frame=frame.get(int(item.frame), item.frame))
        unknown: set[str] = set()
        if int(item.mission_type) != MissionType.MISSION:
            # Seen on PX4 SITL: fence items read back autocontinue 0 and the first one as current.
            out = replace(out, autocontinue=0, current=1 if item.seq == 0 else 0)
            unknown.add("current")
        else:
            out = replace(out, current=1 if item.seq == current_seq else 0)
            if item.command == MavCmd.NAV_TAKEOFF:
                out = replace(out, param1=0.0)  # pitch: not stored
                unknown.add("param1")
            if item.command == MavCmd.NAV_WAYPOINT:
                out = replace(out, param3=0.0)  # pass radius: not stored
                unknown.add("param3")
        return Echo(out, frozenset(unknown))

    def _echo_ardupilot(self, item: MissionItem, home: GeoPoint | None) -> Echo:
        mission_type = int(item.mission_type)
        if mission_type == MissionType.MISSION and item.seq == 0:
            # Seq 0 is always home: what was uploaded there is discarded.
            stored = self.home_item(home) if home is not None else replace(item, current=0)
            unknown = frozenset(() if home is not None else set(_ITEM_FIELDS) - {"seq", "mission_type"})
            return Echo(replace(stored, seq=0, autocontinue=1), unknown)
        if mission_type == MissionType.FENCE:
            # The fence store keeps type, param1 (vertex count or radius) and the position only.
            out = replace(item, frame=MavFrame.GLOBAL, autocontinue=0, current=0, param2=0.0, param3=0.0, param4=0.0, z=0.0)
            return Echo(out, frozenset({"current", "param2", "param3", "param4", "z"}))
        modelled = self._copter_params(item) if mission_type == MissionType.MISSION else None
        if modelled is None:
            values = {name: (0.0 if math.isnan(getattr(item, name)) else getattr(item, name)) for name in (*_PARAMS, "z")}
            out = replace(item, current=0, **values)
            if int(out.frame) in (MavFrame.MISSION, MavFrame.GLOBAL_INT):
                out = replace(out, frame=MavFrame.GLOBAL)
            return Echo(out, frozenset({"current"}))
        out = replace(item, current=0, autocontinue=1, **dict(zip(_PARAMS, modelled)))
        if item.command in _APM_LOCATION_COMMANDS:
            relative = int(item.frame) in _RELATIVE_FRAMES
            # AP_Mission keeps a terrain flag and reports frame 10 back (mission_cmd_to_mavlink_int).
            terrain = int(item.frame) in (MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT)
            out = replace(
                out, z=_centimetres(item.z),
                frame=MavFrame.GLOBAL_TERRAIN_ALT if terrain else (MavFrame.GLOBAL_RELATIVE_ALT if relative else MavFrame.GLOBAL),
            )
        else:
            # No position kept, so no frame either.
            out = replace(out, frame=MavFrame.GLOBAL, x=0, y=0, z=0.0)
        return Echo(out, frozenset({"current"}))

    @staticmethod
    def _copter_params(item: MissionItem) -> tuple[float, float, float, float] | None:
        """ArduCopter's params 1-4 of a stored item, per command (AP_Mission.cpp); None if not modelled."""
        p = [float(item.param1), float(item.param2), float(item.param3), float(item.param4)]
        out = [0.0, 0.0, 0.0, 0.0]
        cmd = item.command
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
        return out[0], out[1], out[2], out[3]

    # ------------------------------------------------------------- verifying
    def compare(self, sent: Sequence[MissionItem], read_back: Sequence[MissionItem]) -> tuple[str, ...]:
        """Differences between an upload and its read-back, one line each; empty if they match.

        Each read-back item must equal :meth:`echo` of the item sent, as MAVLink carries
        it (float32, NaN equal to NaN), in every field the model predicts.

        >>> from pso_mission.mavlink.mission import MavCmd, MavFrame, MissionItem
        >>> a = MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, current=1, z=10.0)
        >>> model_for(Autopilot.PX4).compare([a], [replace(a, frame=MavFrame.GLOBAL_RELATIVE_ALT_INT)])
        ()
        >>> model_for(Autopilot.PX4).compare([a], [])
        ('item count: sent 1, read back 0',)
        """
        if len(sent) != len(read_back):
            return (f"item count: sent {len(sent)}, read back {len(read_back)}",)
        problems: list[str] = []
        for index, (a, b) in enumerate(zip(sent, read_back)):
            echo = self.echo(a)
            if self.keeps_current_on_same_upload and int(a.mission_type) == MissionType.MISSION:
                # The vehicle's current item (its own state, see current_after_upload), not stored content.
                echo = replace(echo, unknown=echo.unknown | {"current"})
            want, got = _wire(echo.item), _wire(b)
            for name in _ITEM_FIELDS:
                if name not in echo.unknown and got[name] != want[name]:
                    label = f"item {index} (home)" if self.home_at_seq0 and index == 0 else f"item {index}"
                    problems.append(f"{label}: {name} sent {want[name]!r}, read back {got[name]!r}")
        return tuple(problems)


def _crc_fields(item: MissionItem) -> tuple:
    """What PX4's mission CRC covers of one item (``crc32_for_mission_item``), as MAVLink carries it."""
    return (int(item.frame), int(item.command), int(item.autocontinue),
            *(f32(getattr(item, name)) if not math.isnan(getattr(item, name)) else "nan" for name in (*_PARAMS, "z")),
            int(item.x), int(item.y))


def _wire(item: MissionItem) -> dict[str, object]:
    """The fields of ``item`` as MAVLink carries them; NaN as the string "nan" so that it equals itself."""
    values: dict[str, object] = {}
    for name in _ITEM_FIELDS:
        value = getattr(item, name)
        if name in (*_PARAMS, "z"):
            value = "nan" if math.isnan(float(value)) else f32(value)
        else:
            value = int(value)
        values[name] = value
    return values


_MODELS = {
    Autopilot.PX4: AutopilotModel(
        Autopilot.PX4, fence_max_items=64, receive_timeout_s=5.0, request_retry_s=0.25, home_at_seq0=False,
        requests_int=True, deny_download_while_receiving=False, writes_in_place=False, supports_splines=False,
        takeoff_first=False, home_follows_landed_m=1.0, keeps_current_on_same_upload=True,
        hold_timer_at_acceptance=True,
    ),
    Autopilot.ARDUPILOT: AutopilotModel(
        Autopilot.ARDUPILOT, fence_max_items=60, receive_timeout_s=8.0, request_retry_s=1.0, home_at_seq0=True,
        requests_int=False, deny_download_while_receiving=True, writes_in_place=True, supports_splines=True,
        takeoff_first=True, launch_mode=int(CopterMode.GUIDED), stays_in_landing_mode=True,
        resets_mission_on_disarm=True,
        # mode.h allows_arming(): STABILIZE, ACRO, ALT_HOLD, LOITER, POSHOLD, DRIFT, SPORT, THROW,
        # FLOWHOLD, ZIGZAG, and GUIDED (and GUIDED_NOGPS) from a ground station; AUTO only with AUTO_OPTIONS bit 2 (off by default).
        arming_modes=frozenset({0, 1, 2, 4, 5, 11, 13, 16, 18, 20, 22, 24}),
        mode_names=tuple((int(m), m.name) for m in CopterMode),
    ),
    # Unknown autopilots get PX4's building rules (which ArduPilot accepts too), an exact
    # read-back, and the longest receive timeout of the two.
    Autopilot.GENERIC: AutopilotModel(
        Autopilot.GENERIC, fence_max_items=64, receive_timeout_s=8.0, request_retry_s=0.25, home_at_seq0=False,
        requests_int=True, deny_download_while_receiving=False, writes_in_place=False, supports_splines=False,
        takeoff_first=False,
    ),
}


def model_for(autopilot: Autopilot) -> AutopilotModel:
    """The model of ``autopilot``'s mission storage."""
    return _MODELS[Autopilot(autopilot)]


def compare_items(
    sent: Sequence[MissionItem], read_back: Sequence[MissionItem], autopilot: Autopilot
) -> tuple[str, ...]:
    """``model_for(autopilot).compare(sent, read_back)``."""
    return model_for(autopilot).compare(sent, read_back)
