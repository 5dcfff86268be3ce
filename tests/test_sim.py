"""The simulated vehicle: kinematics (stepped directly) and its MAVLink face (pymavlink as the peer)."""

from __future__ import annotations

import math
import threading
import time

import pytest
from pymavlink import mavutil
from vehicle_support import HOME, free_udp_port

from pso_mission.cli import main
from pso_mission.errors import InputError
from pso_mission.mavlink.mission import Autopilot, MavCmd, MavFrame, deg_to_e7
from pso_mission.sim import SimConfig, SimVehicle, parse_udp_url
from pso_mission.sim.physics import StoredItem as _Item
from pso_mission.sim.udp import UdpLink as _Link


def item(seq, command, x=0, y=0, z=0.0, param1=0.0, param2=0.0, frame=MavFrame.GLOBAL_RELATIVE_ALT):
    return _Item(seq, int(frame), int(command), 0, 1, param1, param2, 0.0, 0.0, x, y, z, 0)


def flying_sim(mission, **config):
    sim = SimVehicle(SimConfig(home=HOME, **config))
    s = sim._state
    s.armed, s.in_air, s.mode, s.mission = True, True, "mission", mission
    return sim


def run_until(sim, predicate, dt_s=0.05, limit_s=600.0):
    t = 0.0
    while not predicate(sim._state) and t < limit_s:
        sim._step(dt_s)
        t += dt_s
    return t


def test_climb_is_limited_and_horizontal_speed_follows_do_change_speed():
    target_lat = HOME.lat_deg + 1e-3  # ~111 m north
    mission = [
        item(0, MavCmd.NAV_TAKEOFF, z=30.0),
        item(1, MavCmd.DO_CHANGE_SPEED, param1=1, param2=10.0),
        item(2, MavCmd.NAV_WAYPOINT, x=deg_to_e7(target_lat), y=deg_to_e7(HOME.lon_deg), z=30.0),
        item(3, MavCmd.NAV_LOITER_UNLIM, x=deg_to_e7(target_lat), y=deg_to_e7(HOME.lon_deg), z=30.0),
    ]
    sim = flying_sim(mission, climb_speed_m_s=3.0, accel_m_s2=math.inf, jerk_m_s3=math.inf)
    climb_s = run_until(sim, lambda s: s.current_seq >= 2)
    assert climb_s == pytest.approx(30.0 / 3.0, abs=0.3)
    leg_s = run_until(sim, lambda s: s.current_seq >= 3)
    distance_m = 111.2
    assert leg_s == pytest.approx(distance_m / 10.0, rel=0.03)
    # The hold is never completed: the vehicle stays on it, at its position.
    run_until(sim, lambda s: False, limit_s=30.0)
    s = sim._state
    assert s.current_seq == 3 and s.mode == "mission"
    assert abs(s.lat_deg - target_lat) < 1e-7 and abs(s.alt_rel_m - 30.0) < 1e-6


def test_descent_limit_applies_on_a_descending_leg():
    mission = [item(0, MavCmd.NAV_WAYPOINT, x=deg_to_e7(HOME.lat_deg), y=deg_to_e7(HOME.lon_deg), z=5.0)]
    sim = flying_sim(mission, descent_speed_m_s=1.5, acceptance_radius_m=0.01, accel_m_s2=math.inf, jerk_m_s3=math.inf)
    sim._state.alt_rel_m = 20.0
    t = run_until(sim, lambda s: s.current_seq >= 1)
    assert t == pytest.approx(15.0 / 1.5, abs=0.1)


@pytest.mark.parametrize("command", [MavCmd.NAV_RETURN_TO_LAUNCH, MavCmd.NAV_LAND])
def test_a_last_return_or_land_item_flies_home_and_lands(command):
    """A mission ending with NAV_RETURN_TO_LAUNCH returns to home and lands (NAV_LAND lands where
    it is), as PX4 and ArduCopter do; it used to end in a hold at the last waypoint."""
    east = HOME.lon_deg + 1e-3
    mission = [item(0, MavCmd.NAV_WAYPOINT, x=deg_to_e7(HOME.lat_deg), y=deg_to_e7(east), z=20.0), item(1, command)]
    sim = flying_sim(mission)
    sim._state.alt_rel_m = 20.0
    run_until(sim, lambda s: not s.in_air, limit_s=300.0)
    s = sim._state
    assert not s.in_air and not s.armed and s.alt_rel_m == pytest.approx(0.0, abs=0.05)
    landed_east = (s.lon_deg - HOME.lon_deg) * 111_320 * math.cos(math.radians(HOME.lat_deg))
    assert abs(landed_east - (0.0 if command == MavCmd.NAV_RETURN_TO_LAUNCH else 74.0)) < 3.0, landed_east


def test_speedup_must_be_positive_and_autopilot_supported():
    with pytest.raises(InputError, match="speedup"):
        SimVehicle(SimConfig(speedup=0))
    with pytest.raises(InputError, match="px4 or ardupilot"):
        SimVehicle(SimConfig(autopilot=Autopilot.GENERIC))
    with pytest.raises(InputError, match="udpout"):
        parse_udp_url("tcp://127.0.0.1:5760")
    with pytest.raises(InputError, match="loopback"):
        _Link("udpin://0.0.0.0:14540")


@pytest.mark.parametrize(
    "autopilot, mav_autopilot",
    [("px4", mavutil.mavlink.MAV_AUTOPILOT_PX4), ("ardupilot", mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)],
)
def test_sim_command_heartbeats_as_the_chosen_autopilot(autopilot, mav_autopilot):
    port = free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    codes = []
    thread = threading.Thread(
        target=lambda: codes.append(
            main(["sim", "--connect", f"udpout://127.0.0.1:{port}", "--autopilot", autopilot, "--duration", "4",
                  "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}"])
        ),
        daemon=True,
    )
    thread.start()
    try:
        seen = {}
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline and not {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= set(seen):
            msg = listener.recv_match(type=["HEARTBEAT", "GLOBAL_POSITION_INT"], blocking=True, timeout=0.5)
            if msg is not None and msg.get_srcComponent() == 1:
                seen[msg.get_type()] = msg
    finally:
        thread.join(10.0)
        listener.close()
    assert not thread.is_alive() and codes == [0]
    hb = seen["HEARTBEAT"]
    assert hb.autopilot == mav_autopilot and hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
    assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    pos = seen["GLOBAL_POSITION_INT"]
    assert (pos.lat, pos.lon) == (deg_to_e7(HOME.lat_deg), deg_to_e7(HOME.lon_deg))


def test_sim_process_stops_cleanly_on_sigterm():
    import signal
    import subprocess
    import sys
    from pathlib import Path

    port = free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    code = "import sys; from pso_mission.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "sim", "--connect", f"udpout://127.0.0.1:{port}", "--duration", "60"],
        cwd=Path(__file__).resolve().parents[1], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    try:
        # A fresh interpreter importing numpy, scipy and MAVSDK took over 15 s on a loaded machine.
        assert listener.wait_heartbeat(timeout=60) is not None
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        listener.close()
        proc.stdout.close()
        proc.stderr.close()


def _recv(link, timeout_s=1.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        data = link.recv()
        if data is not None:
            return data
    return None


def test_udpout_sim_talks_only_to_its_ground_station(caplog):
    import socket

    ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ground.bind(("127.0.0.1", 0))
    stray = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stray.bind(("127.0.0.1", 0))
    link = _Link(f"udpout://127.0.0.1:{ground.getsockname()[1]}")
    try:
        for _ in range(3):
            stray.sendto(b"hijack", link.local_address)
        assert _recv(link, 0.3) is None  # dropped, and it did not take over the link
        assert link.peer == ground.getsockname()
        ground.sendto(b"hello", link.local_address)
        assert _recv(link) == b"hello"
        link.send(b"to ground")
        ground.settimeout(1.0)
        assert ground.recvfrom(100)[0] == b"to ground"
        assert sum("ignoring datagrams" in r.message for r in caplog.records) == 1  # logged once
    finally:
        link.close()
        ground.close()
        stray.close()


def test_udpin_sim_locks_to_its_first_peer():
    import socket

    port = free_udp_port()
    link = _Link(f"udpin://127.0.0.1:{port}")
    first = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    second = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        first.sendto(b"a", ("127.0.0.1", port))
        assert _recv(link) == b"a"
        second.sendto(b"b", ("127.0.0.1", port))
        assert _recv(link, 0.3) is None
        assert link.peer == ("127.0.0.1", first.getsockname()[1])
    finally:
        link.close()
        first.close()
        second.close()


def test_a_stray_datagram_does_not_cut_the_ground_station_off():
    import socket

    from vehicle_support import line_mission, sim_running

    from pso_mission.vehicle import LinkOptions, upload_mission

    with sim_running() as (url, sim):
        stray = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stray.sendto(b"\xfd\x00", sim.sim._link.local_address)
        stray.close()
        report = upload_mission(url, line_mission(2), options=LinkOptions(connect_timeout_s=10, retries=1))
    assert len(report.items) == 5


def test_sim_refuses_a_system_id_outside_mavlinks_range():
    with pytest.raises(InputError, match="system id"):
        SimVehicle(SimConfig(system_id=0))


def test_sim_command_takes_a_system_id():
    port = free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    codes = []
    thread = threading.Thread(
        target=lambda: codes.append(main(["sim", "--connect", f"udpout://127.0.0.1:{port}", "--system-id", "7",
                                          "--duration", "4"])),
        daemon=True,
    )
    thread.start()
    try:
        msg = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=4.0)
    finally:
        thread.join(10.0)
        listener.close()
    assert codes == [0] and msg is not None and msg.get_srcSystem() == 7


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_a_timed_hold_starts_where_the_autopilot_starts_it(autopilot):
    """NAV_LOITER_TIME's timer: PX4 v1.16.2 starts it once within NAV_ACC_RAD (2 m) horizontally
    and NAV_MC_ALT_RAD (0.8 m) vertically, still braking (a three-user tour on PX4 SITL moved on
    from a 10 s hold that began 1.1 m short of its point at 1-2 m/s, and from one it never came
    within 0.5 m of); ArduCopter once its S-curve has ended at the point (about at rest)."""
    north = HOME.lat_deg + 6e-4  # ~67 m north, at 20 m
    here = dict(x=deg_to_e7(HOME.lat_deg), y=deg_to_e7(HOME.lon_deg), z=20.0)  # seq 0: home on ArduCopter
    mission = [item(0, MavCmd.NAV_WAYPOINT, **here),
               item(1, MavCmd.NAV_LOITER_TIME, x=deg_to_e7(north), y=deg_to_e7(HOME.lon_deg), z=20.0, param1=5.0),
               item(2, MavCmd.NAV_LOITER_UNLIM, x=deg_to_e7(north), y=deg_to_e7(HOME.lon_deg), z=20.0)]
    sim = flying_sim(mission, autopilot=autopilot)
    sim._state.alt_rel_m = 20.0
    dt_s, t_s, track = 0.05, 0.0, []
    while sim._state.current_seq <= 1 and t_s < 120.0:
        s = sim._state
        # distance to the hold's point by the haversine formula (not the simulator's frame)
        p1, p2 = math.radians(s.lat_deg), math.radians(north)
        a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(HOME.lon_deg - s.lon_deg) / 2) ** 2
        track.append((t_s, 2 * 6371008.8 * math.asin(math.sqrt(a)), abs(s.alt_rel_m - 20.0), math.hypot(*s.vel_enu[:2])))
        sim._step(dt_s)
        t_s += dt_s
    assert sim._state.current_seq == 2, "the hold never ended"
    start_s = t_s - 5.0  # the timer ran 5 s of simulated time
    at = min(track, key=lambda row: abs(row[0] - start_s))
    first_within = {r: next(row[0] for row in track if row[1] <= r and row[2] <= 0.8) for r in (2.0, 0.3)}
    if autopilot is Autopilot.PX4:
        assert abs(start_s - first_within[2.0]) <= 2 * dt_s, (start_s, first_within)
        assert at[1] > 0.5 and at[3] > 0.5, at  # still braking towards the point
    else:
        assert start_s >= first_within[0.3] - dt_s, (start_s, first_within)
        assert at[1] <= 0.3, at  # at the point (the simulator's stop: within 0.3 m)
