"""A three-user sequential mission flown end to end on the built-in vehicle: each user is
served at its requirement for its whole hold, measured from the flight log per user."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from vehicle_support import HOME, sim_running

from independent import collisions
from pso_mission.cli import main
from pso_mission.multi.flightservice import flown_service
from pso_mission.world import World

# Three users 150-250 m from home, apart enough that no hover point serves them all at 40 m.
USERS = [(HOME.lat_deg + 1.6e-3, HOME.lon_deg + 0.4e-3), (HOME.lat_deg + 0.6e-3, HOME.lon_deg + 3.2e-3),
         (HOME.lat_deg - 1.2e-3, HOME.lon_deg + 1.5e-3)]


def _columns(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("time_s", "lat_deg", "lon_deg", "alt_rel_m")}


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
