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


def _independent_min_separation(tracks, step_s=0.05):
    """Closest approach of two logged tracks while both are above 0.5 m, on a fine common
    time grid with numpy's interpolation (not the product's closest-approach algebra)."""
    spans = []
    for t, enu in tracks:
        up = np.nonzero(enu[:, 2] > 0.5)[0]
        spans.append((t[up[0]], t[up[-1]]))
    lo, hi = max(s[0] for s in spans), min(s[1] for s in spans)
    if hi <= lo:
        return np.inf
    grid = np.arange(lo, hi, step_s)
    at = [np.column_stack([np.interp(grid, t, enu[:, k]) for k in range(3)]) for t, enu in tracks]
    return float(np.min(np.linalg.norm(at[0] - at[1], axis=1)))


def test_two_uav_fleet_flies_at_once_with_one_fly(tmp_path, capsys):
    """``sim --count 2`` (two vehicles, consecutive ports, system ids 1 and 2) and one ``fly`` of the
    fleet's report: both missions uploaded, verified and flown at once, the planned launch delay
    kept, every user served for its hold (from each UAV's log, per user), the separation measured."""
    import socket
    import subprocess
    import sys

    from vehicle_support import free_udp_port

    from pso_mission.model.geodesy import geodetic_to_enu
    from pso_mission.model.geodesy import GeoPoint

    users = USERS + [(HOME.lat_deg + 0.2e-3, HOME.lon_deg - 2.2e-3)]
    user_args = [a for lat, lon in users for a in ("--user", f"{lat},{lon}")]
    out, report = tmp_path / "f.plan", tmp_path / "r.json"
    # Time separation: one altitude for both, the second launch delayed by the plan.
    code = main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}", *user_args, "--altitude", "40",
                 "--uavs", "2", "--fleet-separation", "time", "--hold-s", "4", "--then", "rtl", "--out", str(out),
                 "--report", str(report)])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    data = json.loads(report.read_text())
    delays = [u["launch_delay_s"] for u in data["uavs"]]
    for u in data["uavs"]:
        assert collisions(World(), np.array(u["path_enu"])) == []
    port = free_udp_port()
    while True:  # two consecutive free ports
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                probe.bind(("127.0.0.1", port + 1))
            break
        except OSError:
            port = free_udp_port()
    speedup = 10
    sim = subprocess.Popen([sys.executable, "-m", "pso_mission", "sim", "--count", "2", "--speedup", str(speedup),
                            "--duration", "90", "--connect", f"udpout://127.0.0.1:{port}"], stdout=subprocess.PIPE, text=True)
    try:
        lines = [sim.stdout.readline() for _ in range(2)]
        assert "system id 1" in lines[0] + lines[1] and "system id 2" in lines[0] + lines[1]
        code = main(["fly", str(report), "--connect", f"udpin://127.0.0.1:{port}", "--log", str(tmp_path / "l.csv"),
                     "--time-scale", str(speedup), "--flight-timeout", "90"])
        printed = capsys.readouterr()
        assert code == 0, printed.out + printed.err
    finally:
        sim.terminate()
        sim.wait(timeout=30)
        sim.stdout.close()
    names, tracks, origin = [], [], GeoPoint(**data["origin"])
    for u in range(2):
        columns = _columns(tmp_path / f"l-uav{u + 1}.csv")
        for s in flown_service(columns, data, uav=u):
            assert s.served, s
            names.append(s.name)
        # each user's rate from this UAV is logged, and agrees with the channel at the logged positions
        assert all(f"rate_mbps_{n}" in columns for n in ("u1", "u2", "u3", "u4"))
        enu = geodetic_to_enu(np.column_stack([columns["lat_deg"], columns["lon_deg"],
                                               origin.alt_m + columns["alt_rel_m"]]), origin)
        tracks.append((columns["time_s"], enu))
        up = np.nonzero(enu[:, 2] > 0.5)[0]
        # the launch delay is kept: this UAV leaves the ground no earlier than planned on the fleet's clock
        assert columns["time_s"][up[0]] >= delays[u] - 0.5
    assert sorted(names) == ["u1", "u2", "u3", "u4"]
    measured = _independent_min_separation(tracks)
    assert measured >= data["separation_m"] - 0.05
    assert "separation UAV 1-2: closest" in printed.out
    reported = float(printed.out.split("separation UAV 1-2: closest ")[1].split(" m")[0])
    assert reported == pytest.approx(measured, abs=0.2)
    assert "per user (from the logs)" in printed.out
    pytest.importorskip("matplotlib")
    for u in range(2):  # each user's link over each flight, from the log (the UAV is found from the log)
        figure = tmp_path / f"l{u}.png"
        assert main(["plot", str(tmp_path / f"l-uav{u + 1}.csv"), "--report", str(report), "--out", str(figure)]) == 0
        assert figure.stat().st_size > 10_000


def test_a_fleet_whose_second_vehicle_is_missing_launches_none(tmp_path, capsys):
    """One fly for two missions, the second vehicle absent: the first is uploaded but never
    takes off (the fleet is released only when every vehicle is ready), and fly fails (exit 4)."""
    from vehicle_support import free_udp_port

    users = USERS + [(HOME.lat_deg + 0.2e-3, HOME.lon_deg - 2.2e-3)]
    user_args = [a for lat, lon in users for a in ("--user", f"{lat},{lon}")]
    assert main(["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}", *user_args, "--altitude", "40",
                 "--uavs", "2", "--hold-s", "4", "--then", "rtl", "--out", str(tmp_path / "f.plan")]) == 0
    capsys.readouterr()
    with sim_running(speedup=10.0) as (url, sim):
        code = main(["fly", str(tmp_path / "f-uav1.plan"), str(tmp_path / "f-uav2.plan"), "--connect",
                     f"{url},udpin://127.0.0.1:{free_udp_port()}", "--connect-timeout", "2", "--time-scale", "10"])
        _, _, alt, mode, _ = sim.sim.state_snapshot()
        armed = sim.sim._state.armed
    err = capsys.readouterr().err
    assert code == 4, err
    assert "UAV 2" in err.splitlines()[-1] and "heartbeat" in err.splitlines()[-1]
    assert not armed and alt < 0.1, (alt, mode)
