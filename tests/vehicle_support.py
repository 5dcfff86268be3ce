"""Helpers for the vehicle tests: free ports, a simulator on a fresh port, missions (relays and the sim thread live in pso_mission.sim)."""

from __future__ import annotations

import contextlib
import socket
import time

from pso_mission.model.geodesy import GeoPoint
from pso_mission.sim import SimConfig
from pso_mission.sim.relay import LossyRelay, ScriptedRelay  # noqa: F401  (re-exported for the tests)
from pso_mission.sim.thread import SimThread
from pso_mission.sim.trials import HOME, line_mission  # noqa: F401  (re-exported for the tests)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def plan_metadata(user: dict, requirement=None, *, obstacles=(), altitude_m: float = 15.0, home: GeoPoint = HOME) -> dict:
    """Mission metadata as ``plan`` writes it: the plan contract of a problem whose user is ``user``.

    ``user``: {lat_deg, lon_deg, alt_m}; the local frame's origin is ``home``. The planner's
    result is the straight line from home to above the user (the tests fly their own items).
    """
    import numpy as np

    from pso_mission.model import channel as ch
    from pso_mission.planning.contract import Plan, PlanProblem, PlanResult
    from pso_mission.model.endpoint import Requirement
    from pso_mission.model.geodesy import geodetic_to_enu
    from pso_mission.model.world import World

    user_enu = geodetic_to_enu(np.array([[user["lat_deg"], user["lon_deg"], user["alt_m"]]]), home)[0]
    problem = PlanProblem(
        world=World(tuple(obstacles)), start_enu=(0.0, 0.0, 10.0), user_enu=tuple(user_enu), channel=ch.preset("default"),
        requirement=requirement or Requirement("min_plos", 0.5), altitude_m=float(user_enu[2]) + altitude_m, origin=home,
    )
    path = np.array([problem.start, [user_enu[0], user_enu[1], problem.altitude_m]])
    return {"plan": Plan(problem, PlanResult(path, "test", True, "a straight line")).to_dict()}


@contextlib.contextmanager
def sim_running(**config):
    """Start a simulator sending to a fresh loopback port; yields (ground URL, SimThread)."""
    port = free_udp_port()
    cfg = SimConfig(connect_url=f"udpout://127.0.0.1:{port}", **config)
    with SimThread(cfg) as thread:
        yield f"udpin://127.0.0.1:{port}", thread


def wait_until(predicate, timeout_s: float, period_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()


def mission_file(directory, mission: Mission, name: str = "m.plan") -> str:
    """Write ``mission`` to ``directory/name`` (.plan or .waypoints) as a user would have it; the path."""
    from pso_mission.mavlink.files import write_mission

    path = directory / name
    write_mission(path, mission)
    return str(path)


def fly_on_sim(capsys, mission_file, log, *, speedup: float = 8.0, flight_timeout_s: float = 60.0, **config):
    """``pso-mission fly MISSION --log LOG`` on a fresh built-in vehicle (10 m/s cruise, ``speedup``);
    asserts exit 0; (the flight log read back, what fly printed on stdout)."""
    from pso_mission.cli import main
    from pso_mission.vehicle.flightlog import read_csv

    with sim_running(speedup=speedup, cruise_speed_m_s=10.0, **config) as (url, _sim):
        code = main(["fly", str(mission_file), "--connect", url, "--log", str(log), "--time-scale", str(speedup),
                     "--flight-timeout", f"{flight_timeout_s:g}"])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    return read_csv(log), out
