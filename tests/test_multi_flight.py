"""A three-user sequential mission flown end to end on the built-in vehicle: each user is
served at its requirement for its whole hold, measured from the flight log per user."""

from __future__ import annotations

import json

import numpy as np
import pytest
from vehicle_support import HOME, sim_running

from independent import collisions
from pso_mission.cli import main
from pso_mission.vehicle.flightlog import read_csv
from pso_mission.multi.flightservice import flown_service
from pso_mission.model.world import World

# Three users 150-250 m from home, apart enough that no hover point serves them all at 40 m.
USERS = [(HOME.lat_deg + 1.6e-3, HOME.lon_deg + 0.4e-3), (HOME.lat_deg + 0.6e-3, HOME.lon_deg + 3.2e-3),
         (HOME.lat_deg - 1.2e-3, HOME.lon_deg + 1.5e-3)]


def _columns(path):
    return read_csv(path).columns  # the flight log's own reader


@pytest.mark.parametrize("then", ["rtl"])
def test_three_users_in_turn_each_served_for_its_hold(tmp_path, capsys, then):
    mission, report, log = tmp_path / "m.plan", tmp_path / "r.json", tmp_path / "flight.csv"
    user_args = [a for lat, lon in USERS for a in ("--user", f"{lat},{lon}")]
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}", *user_args, "--altitude", "40",
                 "--serve", "sequential", "--hold-s", "4", "--then", then, "--out", str(mission), "--report", str(report)])
    assert code == 0, capsys.readouterr().err
    data = json.loads(report.read_text())
    assert collisions(World(), np.array(data["uavs"][0]["path_enu"])) == []
    speedup = 10.0
    with sim_running(speedup=speedup) as (url, _sim):
        code = main(["fly", str(mission), "--connect", url, "--log", str(log), "--time-scale", str(speedup),
                     "--flight-timeout", "120"])
    out = capsys.readouterr().out
    assert code == 0, out
    served = flown_service(_columns(log), data)
    assert sorted(s.name for s in served) == ["u1", "u2", "u3"]
    for s in served:
        assert s.served, s
        assert s.held_s >= 4.0 - 1.5 and s.min_plos >= 0.75


def test_two_uav_fleet_flies_at_once_on_sim_count_2(tmp_path, capsys):
    """``sim --count 2`` (two vehicles, consecutive ports, system ids 1 and 2) and both missions
    of a fleet plan flown at the same time by two ``fly`` processes; every user served."""
    import socket
    import subprocess
    import sys

    from vehicle_support import free_udp_port

    users = USERS + [(HOME.lat_deg + 0.2e-3, HOME.lon_deg - 2.2e-3)]
    user_args = [a for lat, lon in users for a in ("--user", f"{lat},{lon}")]
    out, report = tmp_path / "f.plan", tmp_path / "r.json"
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}", *user_args, "--altitude", "40",
                 "--uavs", "2", "--hold-s", "4", "--then", "rtl", "--out", str(out), "--report", str(report)])
    assert code == 0, capsys.readouterr().err
    data = json.loads(report.read_text())
    port = free_udp_port()
    while True:  # two consecutive free ports
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                probe.bind(("127.0.0.1", port + 1))
            break
        except OSError:
            port = free_udp_port()
    env_cmd = [sys.executable, "-m", "pso_mission"]
    sim = subprocess.Popen(env_cmd + ["sim", "--count", "2", "--speedup", "10", "--duration", "60",
                                      "--connect", f"udpout://127.0.0.1:{port}"], stdout=subprocess.PIPE, text=True)
    try:
        lines = [sim.stdout.readline() for _ in range(2)]
        assert "system id 1" in lines[0] + lines[1] and "system id 2" in lines[0] + lines[1]
        flights = [subprocess.Popen(env_cmd + ["fly", str(tmp_path / f"f-uav{u + 1}.plan"), "--connect",
                                               f"udpin://127.0.0.1:{port + u}", "--log", str(tmp_path / f"l{u}.csv"),
                                               "--time-scale", "10", "--flight-timeout", "90"],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for u in range(2)]
        outputs = [f.communicate(timeout=120)[0] for f in flights]
        assert [f.returncode for f in flights] == [0, 0], outputs
    finally:
        sim.terminate()
        sim.wait(timeout=30)
        sim.stdout.close()
    names = []
    for u in range(2):
        for s in flown_service(_columns(tmp_path / f"l{u}.csv"), data, uav=u):
            assert s.served, s
            names.append(s.name)
    assert sorted(names) == ["u1", "u2", "u3", "u4"]
    pytest.importorskip("matplotlib")
    for u in range(2):  # each user's link over each flight, from the log (the UAV is found from the log)
        figure = tmp_path / f"l{u}.png"
        assert main(["plot", str(tmp_path / f"l{u}.csv"), "--report", str(report), "--out", str(figure)]) == 0
        assert figure.stat().st_size > 10_000
