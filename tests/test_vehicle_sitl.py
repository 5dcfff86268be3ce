"""Opt-in: upload and fly against real ArduPilot and PX4 SITL.

Set ``PSO_MISSION_ARDUPILOT_BIN`` to an ``arducopter`` SITL binary (its parameter
defaults are taken from the source tree it was built in, or from
``PSO_MISSION_ARDUPILOT_DEFAULTS``), and/or ``PSO_MISSION_PX4_DIR`` to a PX4 SITL build
folder (``build/px4_sitl_default``, with ``bin/px4`` and ``etc``; SIH quadrotor, no
Gazebo). Each test starts the simulator, flies to the serving point with
``pso-mission fly`` and checks the log, then stops the simulator.

Both simulators bind ports on every network interface (ArduPilot TCP 5760 and UDP 5501,
PX4 five UDP ports). Where ``unshare`` can make a network namespace (root, or user
namespaces), each test runs itself again inside a fresh loopback-only one
(``unshare -n``, or ``unshare -rn``), the simulator and the ground side together, and
passes or fails with that run; ``PSO_MISSION_SITL_NETNS=host`` runs it in the caller's
network instead. On a shared machine run them one at a time, e.g.::

    flock SITL.lock python -m pytest tests/test_vehicle_sitl.py

or isolate the whole run by hand: ``unshare -n sh -c 'ip link set lo up; python -m pytest ...'``.
"""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from sitl_support import ardupilot_defaults, start_ardupilot, start_px4, stop
from vehicle_support import free_udp_port, line_mission, mission_file, plan_metadata

from pso_mission.cli import main
from pso_mission.vehicle.flightlog import read_csv
from pso_mission.mavlink.mission import FenceZone, Mission
from pso_mission.model.geodesy import GeoPoint

ARDUPILOT_BIN = os.environ.get("PSO_MISSION_ARDUPILOT_BIN")
PX4_DIR = os.environ.get("PSO_MISSION_PX4_DIR")
SPEEDUP = 5
NETNS = "PSO_MISSION_SITL_NETNS"  # "inside": this run is the isolated one; "host": do not isolate


@functools.lru_cache(maxsize=1)
def _unshare_argv() -> tuple[str, ...] | None:
    """How to enter a fresh network namespace here (``unshare -n``, else ``-rn``); None if neither works."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return None
    for argv in (("unshare", "-n"), ("unshare", "-rn")):
        probe = subprocess.run([*argv, "sh", "-c", "ip link set lo up"], capture_output=True)
        if probe.returncode == 0:
            return argv
    return None


def in_private_network(test):
    """Run ``test`` again, alone, inside a loopback-only network namespace when one can be made.

    The outer run passes or fails with the inner one (its output is shown on failure);
    inside, or with ``PSO_MISSION_SITL_NETNS=host``, or without ``unshare``, the test runs here.
    """

    @functools.wraps(test)
    def run(*args, **kwargs):
        unshare = _unshare_argv()
        if os.environ.get(NETNS) in ("inside", "host") or unshare is None:
            return test(*args, **kwargs)
        nodeid = os.environ["PYTEST_CURRENT_TEST"].rsplit(" (", 1)[0]
        inner = f"ip link set lo up && exec {sys.executable} -m pytest -q -p no:cacheprovider -x \"$0\""
        proc = subprocess.run([*unshare, "sh", "-c", inner, nodeid], env=dict(os.environ, **{NETNS: "inside"}),
                              capture_output=True, text=True, timeout=1800)
        assert proc.returncode == 0 and " passed" in proc.stdout, (
            f"{nodeid} in a private network namespace: exit {proc.returncode}\n{proc.stdout[-4000:]}{proc.stderr[-2000:]}"
        )

    return run


def haversine_m(lat1, lon1, lat2, lon2, radius_m=6371008.8):
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2 * radius_m * math.asin(math.sqrt(a))


def fly_and_check(tmp_path, url: str, home: GeoPoint, capsys) -> None:
    user = {"lat_deg": home.lat_deg + 8e-4, "lon_deg": home.lon_deg, "alt_m": home.alt_m}
    # 15.3 m: not a whole number of centimetres in float32, as real plans are not.
    base = line_mission(3, spacing_deg=2e-4, alt_m=15.3, speed_m_s=5.0, home=home,
                        metadata=plan_metadata(user, home=home))
    # An exclusion circle well clear of the path (60 m east), and an inclusion polygon around everything.
    fence = (
        FenceZone(inclusion=False, center_deg=(home.lat_deg + 3e-4, home.lon_deg + 6.6e-4), radius_m=10.0),
        FenceZone(inclusion=True, vertices_deg=(
            (home.lat_deg - 1e-3, home.lon_deg - 1e-3), (home.lat_deg - 1e-3, home.lon_deg + 1e-3),
            (home.lat_deg + 2e-3, home.lon_deg + 1e-3), (home.lat_deg + 2e-3, home.lon_deg - 1e-3),
        )),
    )
    mission = Mission(items=base.items, home=home, fence=fence, metadata=base.metadata)
    mission_path = mission_file(tmp_path, mission)
    log = tmp_path / "flight.csv"
    code = main([
        "fly", mission_path, "--connect", url, "--fence", "--log", str(log), "--time-scale", str(SPEEDUP),
        "--connect-timeout", "60", "--retries", "15", "--timeout", "30", "--flight-timeout", "300",
        # The user is 22 m beside the hold at 15 m: the flight is judged for reaching, not serving.
        "--arrival-radius", "3", "--serve-s", "5", "--min-share", "0",
    ])
    out = capsys.readouterr()
    assert code == 0, out.err
    flight = read_csv(log)
    assert len(flight) > 20
    hold = mission.items[-1]
    assert haversine_m(float(flight["lat_deg"][-1]), float(flight["lon_deg"][-1]), hold.lat_deg, hold.lon_deg) < 3.5
    assert abs(float(flight["alt_rel_m"][-1]) - hold.z) < 3.0
    assert float(flight["alt_rel_m"].max()) < hold.z + 5.0


def _ardupilot(tmp_path, home: GeoPoint, port: int | None = None):
    """Start ArduCopter SITL at ``home`` sending to ``port`` (default a fresh one); (process, ground URL)."""
    given = os.environ.get("PSO_MISSION_ARDUPILOT_DEFAULTS")
    if ardupilot_defaults(ARDUPILOT_BIN, given) is None:
        pytest.skip("no copter.parm found: set PSO_MISSION_ARDUPILOT_DEFAULTS")
    return start_ardupilot(ARDUPILOT_BIN, home, SPEEDUP, tmp_path, defaults=given, port=port)


@pytest.mark.skipif(not ARDUPILOT_BIN, reason="set PSO_MISSION_ARDUPILOT_BIN to an arducopter SITL binary to run")
@in_private_network
def test_ardupilot_sitl_upload_and_fly(tmp_path, capsys):
    home = GeoPoint(-35.3632621, 149.1652374, 584.0)
    proc, url = _ardupilot(tmp_path, home)
    try:
        fly_and_check(tmp_path, url, home, capsys)
    finally:
        stop(proc)


@pytest.mark.skipif(not ARDUPILOT_BIN, reason="set PSO_MISSION_ARDUPILOT_BIN to an arducopter SITL binary to run")
@in_private_network
def test_ardupilot_sitl_flies_a_planned_city_mission(tmp_path, capsys):
    """plan (home from the vehicle, buildings, fence) -> .waypoints -> upload -> fly -> log."""
    home = GeoPoint(47.397742, 8.545594, 488.0)
    city = Path(__file__).resolve().parent.parent / "missions" / "city" / "city.geojson"
    mission_file = tmp_path / "city.waypoints"
    log = tmp_path / "flight.csv"
    proc, url = _ardupilot(tmp_path, home)
    try:
        code = main(["plan", "--connect", url, "--user", "47.4008448,8.5499654", "--obstacles", str(city),
                     "--autopilot", "ardupilot", "--fence", "--out", str(mission_file)])
        assert code == 0, capsys.readouterr().err
        code = main(["fly", str(mission_file), "--connect", url, "--fence", "--log", str(log),
                     "--time-scale", str(SPEEDUP), "--retries", "15", "--timeout", "30", "--flight-timeout", "400",
                     "--arrival-radius", "2"])
        out = capsys.readouterr()
        assert code == 0, out.out + out.err
    finally:
        stop(proc)
    flight = read_csv(log)
    assert len(flight) > 20
    assert bool(flight["requirement_met"][-1])


def _px4(tmp_path):
    """Start PX4 SITL (SIH quadrotor) with its console in tmp_path; (process, console file).

    SIH's home parameters changed type across PX4 versions (degrees vs 1e-7 degrees):
    the simulator keeps its own home, and the tests read it back from the vehicle.
    """
    proc, console, _url = start_px4(PX4_DIR, SPEEDUP, tmp_path)
    return proc, console


@pytest.mark.skipif(not PX4_DIR, reason="set PSO_MISSION_PX4_DIR to a PX4 SITL build folder (bin/px4, etc) to run")
@in_private_network
def test_px4_sitl_upload_and_fly(tmp_path, capsys):
    proc, console = _px4(tmp_path)
    try:
        from pso_mission.vehicle import LinkOptions, read_home

        url = "udpin://127.0.0.1:14540"
        home = read_home(url, options=LinkOptions(connect_timeout_s=60.0))
        fly_and_check(tmp_path, url, home, capsys)
    finally:
        stop(proc)
        console.close()


@pytest.mark.skipif(not PX4_DIR, reason="set PSO_MISSION_PX4_DIR to a PX4 SITL build folder (bin/px4, etc) to run")
@in_private_network
def test_px4_sitl_flies_a_planned_city_mission(tmp_path, capsys):
    """plan (home from the vehicle, buildings) -> .plan -> upload -> fly -> log, on PX4."""
    city = Path(__file__).resolve().parent.parent / "missions" / "city" / "city.geojson"
    mission_file, log = tmp_path / "city.plan", tmp_path / "flight.csv"
    proc, console = _px4(tmp_path)
    url = "udpin://127.0.0.1:14540"
    try:
        code = main(["plan", "--connect", url, "--user", "47.4008448,8.5499654", "--obstacles", str(city),
                     "--autopilot", "px4", "--out", str(mission_file)])
        assert code == 0, capsys.readouterr().err
        code = main(["fly", str(mission_file), "--connect", url, "--log", str(log),
                     "--time-scale", str(SPEEDUP), "--flight-timeout", "300", "--arrival-radius", "2"])
        out = capsys.readouterr()
        assert code == 0, out.out + out.err
    finally:
        stop(proc)
        console.close()
    flight = read_csv(log)
    assert len(flight) > 20
    assert bool(flight["requirement_met"][-1])


# -- issue #12 on real autopilots: verified means verified ---------------------------
def _sitl_behind(kind, tmp_path, vehicle_port):
    """Start ``kind`` SITL sending to ``vehicle_port`` (a relay's); the process and a closer."""
    if kind == "ardupilot":
        proc, _url = _ardupilot(tmp_path, GeoPoint(47.397742, 8.545594, 488.0), port=vehicle_port)
        return proc, lambda: stop(proc)
    proc, console = _px4(tmp_path)

    def close():
        stop(proc)
        console.close()

    return proc, close


def _wait_ready(url, mission):
    """Upload ``mission`` until the vehicle takes it (ArduPilot answers NO_SPACE while booting)."""
    import time

    from pso_mission.errors import VehicleError
    from pso_mission.vehicle import LinkOptions, upload_mission

    deadline = time.monotonic() + 120
    while True:
        try:
            return upload_mission(url, mission, options=LinkOptions(connect_timeout_s=60.0, retries=10))
        except VehicleError:
            if time.monotonic() > deadline:
                raise
            time.sleep(2)


SITL_KINDS = [
    pytest.param("ardupilot", marks=pytest.mark.skipif(not ARDUPILOT_BIN, reason="set PSO_MISSION_ARDUPILOT_BIN")),
    pytest.param("px4", marks=pytest.mark.skipif(not PX4_DIR, reason="set PSO_MISSION_PX4_DIR")),
]


@pytest.mark.parametrize("kind", SITL_KINDS)
@in_private_network
def test_sitl_lossy_uploads_verify_or_fail_cleanly(kind, tmp_path):
    """A few uploads at 20 % loss each way; a clean download after each is the judge."""
    from pso_mission.mavlink.mission import Autopilot
    from pso_mission.sim.relay import LossyRelay
    from pso_mission.sim.trials import sitl_upload_trial
    from pso_mission.vehicle import LinkOptions

    ground_port = free_udp_port()
    with LossyRelay(ground_port, 0.0, 0, vehicle_port=14540 if kind == "px4" else 0) as relay:
        _proc, close = _sitl_behind(kind, tmp_path, relay.vehicle_port)
        try:
            url = f"udpin://127.0.0.1:{ground_port}"
            decoy = line_mission(3, spacing_deg=1e-4, alt_m=12.0)
            _wait_ready(url, decoy)
            clean = LinkOptions(connect_timeout_s=60.0, retries=10)
            trials = [
                sitl_upload_trial(line_mission(20), decoy, autopilot=Autopilot(kind), relay=relay, drop_fraction=0.2,
                                  seed=seed, ground_url=url, options=LinkOptions(connect_timeout_s=60.0),
                                  clean_options=clean)
                for seed in (1, 2, 3)
            ]
        finally:
            close()
    assert not any(t.false_success for t in trials), trials
    assert sum(t.verified for t in trials) >= 2, [t.error for t in trials]


@pytest.mark.parametrize("kind", SITL_KINDS)
@in_private_network
def test_sitl_a_stalled_upload_is_read_back_and_sent_again_never_falsely_verified(kind, tmp_path):
    """The first upload stalls at item 3 (items and the vehicle's re-requests lost).

    The attempt fails, the read-back shows the vehicle does not hold the mission (a
    decoy, or on ArduPilot a partial write), and the second attempt verifies. (The
    read-back never overlapped the vehicle's receive here: at speed-up 5 the SITL's own
    protocol time-outs end it first; the DENIED/ignored case is tested on the built-in
    vehicle, tests/test_vehicle_lossy.py.)
    """
    from pso_mission.mavlink.mission import Autopilot
    from pso_mission.sim.relay import DOWN, UP, ScriptedRelay
    from pso_mission.sim.trials import echoes_exactly
    from pso_mission.vehicle import LinkOptions, adapt_items, upload_mission

    state = {"stall": False, "counts": 0}

    def script(direction, msg):
        kind_ = msg.get_type() if msg is not None else None
        if state["stall"] and direction == UP and kind_ == "MISSION_COUNT":
            state["counts"] += 1
        if state["stall"] and state["counts"] == 1 and getattr(msg, "seq", -1) >= 3 and (
            (direction == UP and kind_ == "MISSION_ITEM_INT")
            or (direction == DOWN and kind_ in ("MISSION_REQUEST", "MISSION_REQUEST_INT"))
        ):
            # The first upload stalls at item 3, and the vehicle's re-requests are lost too:
            # otherwise MAVSDK keeps answering them and the vehicle's own time-out ends it first.
            return 0
        return 1

    ground_port = free_udp_port()
    with ScriptedRelay(ground_port, script, vehicle_port=14540 if kind == "px4" else 0) as relay:
        _proc, close = _sitl_behind(kind, tmp_path, relay.vehicle_port)
        try:
            url = f"udpin://127.0.0.1:{ground_port}"
            _wait_ready(url, line_mission(3, spacing_deg=1e-4, alt_m=12.0))
            state["stall"] = True
            mission = line_mission(8)
            # Told the vehicle gives a stalled upload up at once, the link reads back while it still receives.
            # MAVSDK's own 0.5 s message time-out: the ground gives the stalled upload up after
            # about 2.5 s, well before the vehicle does (PX4 5 s, ArduPilot 8 s).
            report = upload_mission(url, mission, options=LinkOptions(connect_timeout_s=60.0, retries=6,
                                                                      vehicle_timeout_s=0.0, message_timeout_s=0.5))
        finally:
            close()
    assert report.attempts >= 2
    assert echoes_exactly(adapt_items(mission, Autopilot(kind)), report.read_back, Autopilot(kind))


# -- issue #11 on real autopilots: the flight after a landing ----------------------
@pytest.mark.parametrize("kind", SITL_KINDS)
@in_private_network
def test_sitl_flies_again_after_returning_home(kind, tmp_path, capsys):
    """fly, rtl (it lands at home and stays in RTL on ArduCopter), fly again: both flights verified and flown.

    ArduCopter refused every arm after a landing ("Arm: BRAKE mode not armable": MAVSDK's
    hold is BRAKE there); PX4 moves its home to where it landed and keeps its current item.
    """
    import time

    from pso_mission.vehicle import LinkOptions, read_home

    port = free_udp_port() if kind == "ardupilot" else 14540
    _proc, close = _sitl_behind(kind, tmp_path, port)
    url = f"udpin://127.0.0.1:{port}"
    try:
        home = read_home(url, options=LinkOptions(connect_timeout_s=60.0))
        for k in range(2):
            (tmp_path / str(k)).mkdir()
            fly_and_check(tmp_path / str(k), url, home, capsys)
            code = main(["rtl", "--connect", url, "--connect-timeout", "60"])
            assert code == 0, capsys.readouterr().err
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline:
                capsys.readouterr()  # what rtl (or the last status) printed
                assert main(["status", "--json", "--connect", url, "--connect-timeout", "60"]) == 0
                state = json.loads(capsys.readouterr().out)
                if state["armed"] is False and state["on_ground"]:
                    break
                time.sleep(1.0)
            else:
                raise AssertionError("the vehicle did not land within 300 s of rtl")
            home = GeoPoint(state["home"]["lat_deg"], state["home"]["lon_deg"], state["home"]["alt_m"])
    finally:
        close()
