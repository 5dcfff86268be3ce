"""The built-in vehicle's mission protocol, message by message (pymavlink as the ground station)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from vehicle_support import HOME

from pso_mission.mavlink.autopilot import model_for
from pso_mission.mavlink.mission import Autopilot, MavCmd, MavFrame, MissionResult, MissionType
from pso_mission.sim.mission_protocol import MissionServer

GROUND = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
VEHICLE = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def from_ground(msg):
    """The message as the vehicle receives it (packed and parsed, so it has its source ids)."""
    parser = mavlink2.MAVLink(None)
    return parser.parse_buffer(msg.pack(GROUND))[0]


def server(autopilot, **kw):
    sent, clock = [], Clock()
    srv = MissionServer(model_for(autopilot), system_id=1, home=HOME, encoder=VEHICLE, send=sent.append,
                        clock=clock, **kw)
    return srv, sent, clock


def item(seq, command=MavCmd.NAV_WAYPOINT, frame=MavFrame.GLOBAL_RELATIVE_ALT, mission_type=0, z=10.0):
    return GROUND.mission_item_int_encode(1, 1, seq, int(frame), int(command), int(seq == 0), 1, 0.0, 2.0, 0.0, 0.0,
                                          473977420 + seq, 85455940, z, mission_type)


def upload(srv, n, upto=None, mission_type=0):
    srv.handle(from_ground(GROUND.mission_count_encode(1, 1, n, mission_type)))
    for seq in range(n if upto is None else upto):
        srv.handle(from_ground(item(seq, mission_type=mission_type)))


def acks(sent):
    return [m.type for m in sent if m.get_type() == "MISSION_ACK"]


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT], ids=lambda a: a.value)
def test_a_complete_upload_is_acknowledged_and_stored(autopilot):
    srv, sent, _ = server(autopilot)
    upload(srv, 4)
    assert acks(sent) == [MissionResult.ACCEPTED]
    assert [i.seq for i in srv.stored()] == [0, 1, 2, 3]
    requests = {m.get_type() for m in sent if m.get_type().startswith("MISSION_REQUEST")}
    assert requests == {"MISSION_REQUEST_INT" if autopilot is Autopilot.PX4 else "MISSION_REQUEST"}


@pytest.mark.parametrize("autopilot, answer", [(Autopilot.PX4, None), (Autopilot.ARDUPILOT, MissionResult.DENIED)])
def test_a_download_while_receiving_is_ignored_or_denied_never_answered_from_a_copy(autopilot, answer):
    srv, sent, _ = server(autopilot)
    upload(srv, 3)
    upload(srv, 5, upto=2)  # a second upload, still arriving
    sent.clear()
    srv.handle(from_ground(GROUND.mission_request_list_encode(1, 1, 0)))
    srv.handle(from_ground(GROUND.mission_request_int_encode(1, 1, 0, 0)))
    assert not [m for m in sent if m.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT")]
    assert acks(sent) == ([] if answer is None else [answer, answer])


def test_px4_keeps_its_old_mission_when_an_upload_times_out():
    srv, sent, clock = server(Autopilot.PX4)
    upload(srv, 3)
    upload(srv, 5, upto=2)
    clock.t += 4.9
    srv.tick()
    assert srv.receiving  # PX4 waits 5 s
    clock.t += 0.2
    srv.tick()
    assert not srv.receiving and len(srv.stored()) == 3  # the partial list was discarded


def test_ardupilot_writes_in_place_and_keeps_what_arrived_when_an_upload_times_out():
    # AP_Mission: MISSION_COUNT truncates the stored mission, each item replaces its seq.
    srv, sent, clock = server(Autopilot.ARDUPILOT)
    upload(srv, 6)
    upload(srv, 4, upto=2)
    assert len(srv.stored()) == 4  # truncated to the new count at once
    clock.t += 8.1
    srv.tick()
    assert not srv.receiving and acks(sent)[-1] == MissionResult.OPERATION_CANCELLED
    assert len(srv.stored()) == 4


def test_a_lost_request_is_sent_again_at_the_autopilots_period():
    srv, sent, clock = server(Autopilot.PX4)
    srv.handle(from_ground(GROUND.mission_count_encode(1, 1, 3, 0)))
    sent.clear()
    clock.t += 0.2
    srv.tick()
    assert not sent
    clock.t += 0.1
    srv.tick()
    assert [(m.get_type(), m.seq) for m in sent] == [("MISSION_REQUEST_INT", 0)]


def test_the_last_item_again_after_completion_is_acknowledged_again():
    srv, sent, _ = server(Autopilot.PX4)
    upload(srv, 2)
    srv.handle(from_ground(item(1)))  # the ground missed the ACK and resent its last item
    assert acks(sent) == [MissionResult.ACCEPTED, MissionResult.ACCEPTED]


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT], ids=lambda a: a.value)
def test_a_refused_item_ends_the_upload_with_the_models_answer(autopilot):
    srv, sent, _ = server(autopilot)
    upload(srv, 2)
    srv.handle(from_ground(GROUND.mission_count_encode(1, 1, 3, 0)))
    srv.handle(from_ground(item(0)))
    srv.handle(from_ground(item(1, command=MavCmd.NAV_SPLINE_WAYPOINT) if autopilot is Autopilot.PX4
                           else item(1, z=float("nan"))))
    expected = MissionResult.UNSUPPORTED if autopilot is Autopilot.PX4 else MissionResult.INVALID_PARAM7
    assert acks(sent)[-1] == expected and not srv.receiving
    if autopilot is Autopilot.PX4:
        assert len(srv.stored()) == 2  # untouched


def test_a_fence_beyond_storage_is_refused_with_no_space():
    srv, sent, _ = server(Autopilot.PX4)
    srv.handle(from_ground(GROUND.mission_count_encode(1, 1, 65, MissionType.FENCE)))
    assert acks(sent) == [MissionResult.NO_SPACE] and not srv.receiving


def test_downloads_answer_with_the_models_echo():
    srv, sent, _ = server(Autopilot.ARDUPILOT)
    upload(srv, 3)
    sent.clear()
    srv.handle(from_ground(GROUND.mission_request_list_encode(1, 1, 0)))
    srv.handle(from_ground(GROUND.mission_request_int_encode(1, 1, 0, 0)))
    srv.handle(from_ground(GROUND.mission_request_int_encode(1, 1, 2, 0)))
    count, home, waypoint = sent
    assert count.count == 3
    assert (home.x, home.y) == (round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7))  # seq 0 is home
    assert waypoint.param2 == 0.0  # ArduCopter keeps no acceptance radius


def test_messages_for_another_system_are_not_answered():
    srv, sent, _ = server(Autopilot.PX4)
    assert srv.handle(from_ground(GROUND.mission_request_list_encode(7, 1, 0)))
    assert not sent


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT], ids=lambda a: a.value)
def test_the_vehicle_does_not_start_a_mission_while_an_upload_is_arriving(autopilot):
    from pso_mission.sim import SimConfig, SimVehicle

    sim = SimVehicle(SimConfig(autopilot=autopilot, home=HOME))
    sim._state.armed = True
    for seq in range(3):
        sim.missions.handle(from_ground(GROUND.mission_count_encode(1, 1, 3, 0)) if seq == 0 else from_ground(item(seq - 1)))
    assert sim.missions.receiving
    assert sim._on_mission_start({}) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    sim.missions.handle(from_ground(item(2)))  # the last item: complete and stored
    assert not sim.missions.receiving and len(sim._state.mission) == 3
    assert sim._on_mission_start({}) == mavlink2.MAV_RESULT_ACCEPTED
