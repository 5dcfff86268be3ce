"""The built-in vehicle follows each real autopilot after a flight (#11): arming, home, the current item.

Seen on ArduCopter 4.7-dev and PX4 v1.16.2 SITL (docs/bridge.md) and written once in the
autopilot model (:mod:`pso_mission.mavlink.autopilot`):

- ArduCopter stays in RTL after landing, MAVSDK's hold is BRAKE there, and it refuses to
  arm in BRAKE ("Arm: BRAKE mode not armable"): ``fly`` after a landing must still arm;
- both reset home to where the vehicle arms; PX4 also moves it to where it lands;
- PX4 keeps its current item across an upload of the same mission: the upload must still
  verify, and the next flight must start at the first item, not where the last one stopped.

Distances are judged by an independent haversine, not by the code under test.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import math
import threading
import time

import pytest
from vehicle_support import HOME, line_mission, mission_file, plan_metadata, sim_running, wait_until

from pso_mission.cli import main
from pso_mission.mavlink.files import read_mission
from pso_mission.mavlink.mission import Autopilot
from pso_mission.vehicle import LinkOptions, VehicleLink

SPEEDUP = 40.0
USER = {"lat_deg": HOME.lat_deg + 3e-4, "lon_deg": HOME.lon_deg, "alt_m": HOME.alt_m}
LINK = LinkOptions(connect_timeout_s=10.0, transfer_timeout_s=10.0, retries=2, retry_delay_s=0.2)


def run(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def haversine_m(a: dict, b: dict, radius_m: float = 6371008.8) -> float:
    p1, p2 = math.radians(a["lat_deg"]), math.radians(b["lat_deg"])
    h = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(b["lon_deg"] - a["lon_deg"]) / 2) ** 2
    return 2 * radius_m * math.asin(math.sqrt(h))


def status(url: str) -> dict:
    code, out, err = run(["status", "--json", "--connect", url])
    assert code == 0, err
    return json.loads(out)


def landed(sim) -> bool:
    lat, lon, alt, mode, _ = sim.sim.state_snapshot()
    with sim.sim._lock:
        armed = sim.sim._state.armed
    return not armed and abs(alt) < 0.05


def fly(path: str, url: str, *extra: str) -> None:
    code, _, err = run(["fly", path, "--connect", url, "--time-scale", str(SPEEDUP), "--serve-s", "1", *extra])
    assert code == 0, err.strip().splitlines()[-1:]


def the_mission(tmp_path) -> str:
    return mission_file(tmp_path, line_mission(2, spacing_deg=1.5e-4, alt_m=6.0, speed_m_s=10.0, metadata=plan_metadata(USER)))


async def _arm_where_it_stands(url: str) -> str | None:
    """Arm as a ground station would, in the vehicle's present mode; the refusal text, or None (then disarmed again)."""
    from mavsdk.plugins.action import ActionError

    async with await VehicleLink.connect(url, LINK) as link:
        try:
            await asyncio.wait_for(link.action.arm(), 5.0)
        except ActionError:
            await asyncio.sleep(0.5)
            return str(link._state.get("status_text"))
        await asyncio.wait_for(link.action.disarm(), 5.0)
        return None


def test_ardupilot_stays_in_rtl_refuses_to_arm_in_brake_and_fly_still_arms(tmp_path):
    path = the_mission(tmp_path)
    with sim_running(autopilot=Autopilot.ARDUPILOT, speedup=SPEEDUP, heartbeat_hz=10.0) as (url, sim):
        fly(path, url)
        assert run(["rtl", "--connect", url])[0] == 0
        assert wait_until(lambda: landed(sim), 30.0)
        assert wait_until(lambda: status(url)["flight_mode"] == "RETURN_TO_LAUNCH", 5.0)  # ArduCopter stays in RTL
        assert run(["hold", "--connect", url])[0] == 0  # BRAKE, as MAVSDK sends hold to ArduCopter
        assert asyncio.run(_arm_where_it_stands(url)) == "Arm: BRAKE mode not armable"
        # fly puts it in GUIDED first (the model's launch mode), and flies from there.
        fly(path, url)


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_home_moves_where_each_autopilot_moves_it(tmp_path, autopilot):
    path = the_mission(tmp_path)
    with sim_running(autopilot=autopilot, speedup=SPEEDUP, heartbeat_hz=10.0) as (url, sim):
        before = status(url)["home"]
        fly(path, url)
        assert run(["land", "--connect", url])[0] == 0  # at the serving point, 33 m from home
        assert wait_until(lambda: landed(sim), 30.0)
        here = status(url)["position"]
        assert haversine_m(here, before) > 30.0
        if autopilot is Autopilot.PX4:  # PX4 moves home to a landed vehicle standing elsewhere
            assert wait_until(lambda: haversine_m(status(url)["home"], here) < 1.5, 5.0)
        else:  # ArduCopter keeps it until it arms again
            assert haversine_m(status(url)["home"], before) < 0.5
            # Arming there (GUIDED, where ArduCopter arms from a ground station) resets it.
            assert run(["hold", "--connect", url])[0] == 0
            with sim.sim._lock:
                sim.sim._state.custom_mode = (4, sim.sim._state.mode)  # GUIDED
            assert asyncio.run(_arm_where_it_stands(url)) is None
            assert wait_until(lambda: haversine_m(status(url)["home"], here) < 1.5, 5.0)
        # From there, fly refuses the mission planned for the old home (it would take off 33 m away).
        code, _, err = run(["fly", path, "--connect", url, "--time-scale", str(SPEEDUP), "--serve-s", "1"])
        assert code == 4 and "from the mission's planned home" in err


def test_px4_a_second_upload_verifies_and_the_next_flight_starts_at_the_first_item(tmp_path):
    path = the_mission(tmp_path)  # 0 takeoff, 1 speed, 2 and 3 waypoints, 4 the hold
    with sim_running(autopilot=Autopilot.PX4, speedup=SPEEDUP, heartbeat_hz=10.0) as (url, sim):
        fly(path, url)
        assert run(["rtl", "--connect", url])[0] == 0
        assert wait_until(lambda: landed(sim), 30.0)

        async def set_current(seq: int) -> None:
            # As a flight stopped early leaves it (a hold, then a return).
            async with await VehicleLink.connect(url, LINK) as link:
                await link.upload(read_mission(path))  # MAVSDK sets an item only of a mission it transferred itself
                await link.mission_raw.set_current_mission_item(seq)

        async def current_flags() -> list[int]:
            async with await VehicleLink.connect(url, LINK) as link:
                return [item.current for item in await link.download_mission()]

        asyncio.run(set_current(3))
        code, _, err = run(["upload", path, "--connect", url])  # the same mission again
        assert code == 0, err  # read back with item 0 not current: still verified
        flags = asyncio.run(current_flags())
        assert flags.index(1) == 3 and sum(flags) == 1  # PX4 kept its current item across the same upload

        # Which items the vehicle works on in mission mode, seen every 2 ms (an item lasts ~40 ms here).
        seen: set[int] = set()
        stop = threading.Event()

        def watch() -> None:
            while not stop.is_set():
                _lat, _lon, _alt, mode, current = sim.sim.state_snapshot()
                if mode == "mission":
                    seen.add(current)
                time.sleep(0.002)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        try:
            fly(path, url)
        finally:
            stop.set()
            watcher.join(2.0)
    assert 2 in seen  # it flew the first legs, not from item 3 on
