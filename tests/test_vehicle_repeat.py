"""The vehicle commands run again and again against one built-in vehicle: no abort, ever (#11 item 2).

The second ``fly`` on the same vehicle used to abort with ``std::future_error`` (exit
134): MAVSDK's ``arm()`` on a vehicle left in mission mode switches it to hold first,
and when that was refused it reported the arm result twice. Twenty rounds of upload,
fly, status / download / hold and a return or landing, per autopilot convention, each
command ending with a normal exit code, against one vehicle that keeps its state.
"""

from __future__ import annotations

import contextlib
import io
import json
import time

import pytest
from vehicle_support import HOME, line_mission, mission_file, plan_metadata, sim_running, wait_until

import pso_mission.vehicle.link as vehicle_link
from pso_mission.cli import main
from pso_mission.mavlink.files import read_mission
from pso_mission.mavlink.mission import Autopilot, MavCmd

ROUNDS = 20
SPEEDUP = 40.0
HEARTBEAT_HZ = 10.0


@pytest.fixture(autouse=True)
def duplicate_check_sized_to_the_sims_heartbeat(monkeypatch):
    """Every command still listens for a second vehicle with the same id, for 2.5 of this sim's heartbeat periods.

    The link's 1.2 s window is sized for a real autopilot's 1 Hz heartbeat; this sim beats at
    10 Hz, so a duplicate would be heard within 0.1 s. At 1.2 s the window was most of each
    command's time (some 200 commands here).
    """
    monkeypatch.setattr(vehicle_link, "DUPLICATE_WINDOW_S", 2.5 / HEARTBEAT_HZ)


def run(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_twenty_rounds_of_every_vehicle_command_on_one_vehicle(tmp_path, autopilot):
    # The user right below the serving point: the requirement holds at the hold.
    user = {"lat_deg": HOME.lat_deg + 3e-4, "lon_deg": HOME.lon_deg, "alt_m": HOME.alt_m}
    mission = line_mission(2, spacing_deg=1.5e-4, alt_m=6.0, speed_m_s=10.0,
                           metadata=plan_metadata(user))
    path = mission_file(tmp_path, mission)
    log = []
    with sim_running(autopilot=autopilot, speedup=SPEEDUP, heartbeat_hz=HEARTBEAT_HZ) as (url, sim):
        link = ["--connect", url]
        for k in range(ROUNDS):
            steps = [["upload", path], ["fly", path, "--time-scale", str(SPEEDUP), "--serve-s", "1"]]
            extra = k % 4
            if extra == 0:
                steps.append(["status", "--json"])
            elif extra == 1:
                steps.append(["download", str(tmp_path / f"back{k}.{'plan' if k % 2 else 'waypoints'}")])
            elif extra == 2:
                steps += [["hold"], ["hold"]]
            else:
                steps.append(["status"])
            # RTL lands at home, where the next round's fly starts; a plain land (the last round)
            # leaves the vehicle at the serving point, from where fly must refuse (below).
            steps.append(["land"] if k == ROUNDS - 1 else ["rtl"])
            for argv in steps:
                code, out, err = run(argv + link)
                log.append((k, argv[0], code))
                assert code == 0, f"round {k}: {' '.join(argv)} exited {code}: {err.strip().splitlines()[-1:]}"
                if argv[:2] == ["status", "--json"]:
                    status = json.loads(out)
                    assert status["armed"] is True and status["in_air"] is True and status["flight_mode"] == "MISSION"
                    assert status["autopilot"] == autopilot.value and status["has_fix"] is True
                    assert 0.0 <= status["battery_remaining_pct"] <= 100.0  # a percentage, not an int8 overflow
                if argv[0] == "download":
                    back = read_mission(argv[1])
                    cmds = [i.command for i in back.items]
                    assert cmds.count(MavCmd.NAV_WAYPOINT) == 2 and cmds[-1] is MavCmd.NAV_LOITER_UNLIM
                if argv[0] == "hold":
                    assert sim.sim.state_snapshot()[3] == "hold"
            # The vehicle really is down and disarmed before the next round starts.
            assert wait_until(lambda: sim.sim.state_snapshot()[3] == "ready" and abs(sim.sim.state_snapshot()[2]) < 0.05, 30.0)
            with sim.sim._lock:
                assert not sim.sim._state.armed
        # Landed away from home with its old home still set: fly refuses in one line (it would take
        # off where it stands, a place the mission was never checked from) and leaves it on the ground.
        code, _, err = run(["fly", path, "--time-scale", str(SPEEDUP), "--serve-s", "1"] + link)
        assert code == 4 and "from the mission's planned home" in err and len(err.strip().splitlines()) >= 1
        with sim.sim._lock:
            assert not sim.sim._state.armed
    assert len({k for k, _, _ in log}) == ROUNDS and all(code == 0 for _, _, code in log)


def test_a_second_fly_while_the_vehicle_is_still_in_the_air_is_refused_and_leaves_it_alone(tmp_path):
    user = {"lat_deg": HOME.lat_deg + 3e-4, "lon_deg": HOME.lon_deg, "alt_m": HOME.alt_m}
    mission = line_mission(2, spacing_deg=1.5e-4, alt_m=6.0, speed_m_s=10.0,
                           metadata=plan_metadata(user))
    path = mission_file(tmp_path, mission)
    with sim_running(speedup=SPEEDUP, heartbeat_hz=HEARTBEAT_HZ) as (url, sim):
        code, _, err = run(["fly", path, "--connect", url, "--time-scale", str(SPEEDUP), "--serve-s", "1"])
        assert code == 0, err
        before = sim.sim.state_snapshot()
        for _ in range(2):
            code, out, err = run(["fly", path, "--connect", url, "--time-scale", str(SPEEDUP), "--serve-s", "1"])
            assert code == 4
            assert "already in the air" in err and "--in-air" in err and "pso-mission land" in err
            assert "result:" not in out
        time.sleep(0.3)
        after = sim.sim.state_snapshot()
        # Still holding at the serving point at the same altitude: no take-off, no restart.
        assert after[3] == before[3] == "mission" and after[2] == pytest.approx(before[2], abs=0.01)
        assert after[4] == before[4]
