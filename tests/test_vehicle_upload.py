"""Upload and verify against the built-in simulated vehicle on loopback."""

from __future__ import annotations

import asyncio
import time

import pytest
from vehicle_support import HOME, free_udp_port, line_mission, mission_file, sim_running

from pso_mission.cli import main
from pso_mission.errors import VehicleError
from pso_mission.mavlink.mission import Autopilot, FenceZone, MavCmd, MissionType, deg_to_e7
from pso_mission.model.geodesy import GeoPoint
from pso_mission.vehicle import LinkOptions, VehicleLink, adapt_items, read_home, upload_mission

FAST = LinkOptions(connect_timeout_s=10.0, transfer_timeout_s=10.0, retries=2, retry_delay_s=0.2)


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_upload_verifies_and_vehicle_stores_the_mission(autopilot):
    mission = line_mission(5)
    with sim_running(autopilot=autopilot) as (url, sim):
        report = upload_mission(url, mission, options=FAST)
        stored = sim.stored_mission()
    assert report.autopilot is autopilot
    assert report.items == adapt_items(mission, autopilot)
    # Independent of compare_items: the vehicle's own store holds every waypoint we sent.
    offset = 1 if autopilot is Autopilot.ARDUPILOT else 0
    assert len(stored) == len(mission.items) + offset
    for item in mission.items:
        got = stored[item.seq + offset]
        want = report.items[item.seq + offset]  # as adapted: PX4's takeoff at home, not 0 N 0 E
        assert (got.command, got.x, got.y) == (int(item.command), want.x, want.y)
        if item.x or item.y:
            assert (want.x, want.y) == (item.x, item.y)
        assert got.z == pytest.approx(item.z, abs=1e-5)
    if autopilot is Autopilot.ARDUPILOT:
        # The read-back's seq 0 is the vehicle's real home, whatever was uploaded there.
        assert (report.read_back[0].x, report.read_back[0].y) == (deg_to_e7(HOME.lat_deg), deg_to_e7(HOME.lon_deg))


def test_upload_with_fence_verifies_the_fence():
    zone = FenceZone(inclusion=False, center_deg=(HOME.lat_deg + 1e-4, HOME.lon_deg + 3e-4), radius_m=8.0)
    mission = line_mission(2)
    mission = type(mission)(items=mission.items, home=mission.home, fence=(zone,))
    with sim_running() as (url, _sim):
        report = upload_mission(url, mission, fence=True, options=FAST)
    assert len(report.fence) == 1 and len(report.fence_read_back) == 1
    back = report.fence_read_back[0]
    assert back.mission_type == MissionType.FENCE and back.command == MavCmd.NAV_FENCE_CIRCLE_EXCLUSION
    assert back.param1 == pytest.approx(8.0)


def test_rejected_item_is_a_clear_failure_through_the_cli(tmp_path, capsys):
    mission_path = mission_file(tmp_path, line_mission(3))
    with sim_running(reject_seq=2) as (url, sim):
        code = main(["upload", mission_path, "--connect", url, "--timeout", "5", "--retries", "2"])
    err = capsys.readouterr().err
    assert code == VehicleError.exit_code
    assert err.startswith("pso-mission: error: ") and "rejected" in err and len(err.strip().splitlines()) == 1
    assert "verified" not in capsys.readouterr().out


def test_cli_upload_success_reports_verified(tmp_path, capsys):
    mission_path = mission_file(tmp_path, line_mission(3))
    with sim_running(autopilot=Autopilot.ARDUPILOT) as (url, sim):
        code = main(["upload", mission_path, "--connect", url])
        stored = sim.stored_mission()
    out = capsys.readouterr().out
    assert code == 0 and "verified" in out and "ardupilot" in out
    assert len(stored) == len(line_mission(3).items) + 1


def test_no_vehicle_times_out_with_a_clear_message():
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    start = time.monotonic()
    with pytest.raises(VehicleError, match="no autopilot heartbeat"):
        upload_mission(url, line_mission(1), options=LinkOptions(connect_timeout_s=1.0))
    assert time.monotonic() - start < 10.0


def test_verify_catches_a_vehicle_that_stores_something_else():
    """Compared as a generic autopilot, PX4's frame 3 -> 6 is a real difference: no success."""

    async def run(url):
        async with await VehicleLink.connect(url, FAST) as link:
            link.autopilot = Autopilot.GENERIC
            await link.upload(line_mission(2))

    with sim_running(autopilot=Autopilot.PX4) as (url, _sim):
        with pytest.raises(VehicleError, match="differs from the upload.*frame"):
            asyncio.run(run(url))


def test_read_home_gives_the_vehicle_home_for_plan_connect():
    home = GeoPoint(-35.3632616, 149.1652298, 584.0)
    with sim_running(home=home) as (url, _sim):
        got = read_home(url, options=FAST)
    assert got.lat_deg == pytest.approx(home.lat_deg, abs=1e-7)
    assert got.lon_deg == pytest.approx(home.lon_deg, abs=1e-7)
    assert got.alt_m == pytest.approx(home.alt_m, abs=0.01)


def _two_sims(port, system_ids):
    from pso_mission.sim import SimConfig
    from pso_mission.sim.thread import SimThread

    return [SimThread(SimConfig(connect_url=f"udpout://127.0.0.1:{port}", system_id=n)) for n in system_ids]


def test_two_vehicles_with_one_system_id_on_one_link_are_refused_in_one_line(tmp_path, capsys):
    mission_path = mission_file(tmp_path, line_mission(3))
    port = free_udp_port()
    first, second = _two_sims(port, (1, 1))
    with first, second:
        code = main(["upload", mission_path, "--connect", f"udpin://127.0.0.1:{port}"])
        stored = first.stored_mission(), second.stored_mission()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == VehicleError.exit_code
    assert len(err) == 1 and "two vehicles answer as system 1" in err[0] and "--system-id" in err[0]
    assert stored == ([], [])  # nothing was sent to either


def test_sim_system_id_lets_two_simulators_share_a_link():
    port = free_udp_port()
    first, second = _two_sims(port, (1, 2))
    with first, second:
        report = upload_mission(f"udpin://127.0.0.1:{port}", line_mission(2), options=FAST)
        stored = first.stored_mission(), second.stored_mission()
    # The link talks to the first autopilot it heard; the other keeps nothing.
    assert sorted(len(s) for s in stored) == [0, len(report.items)]


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_verify_unchanged_passes_until_someone_else_changes_the_mission(autopilot):
    mission = line_mission(4)
    other = line_mission(2, alt_m=30.0)

    async def run(url):
        async with await VehicleLink.connect(url, FAST) as link:
            report = await link.upload(mission)
            again = await link.verify_unchanged(report)  # nothing changed: passes, twice
            await link.verify_unchanged(report)
            return report, again

    with sim_running(autopilot=autopilot) as (url, sim):
        report, again = asyncio.run(run(url))
        assert len(again) == len(report.items)

        async def changed():
            async with await VehicleLink.connect(url, FAST) as link:
                first = await link.upload(mission)
                await link.upload(other)  # "another ground station" replaces it
                with pytest.raises(VehicleError, match="changed since it was uploaded"):
                    await link.verify_unchanged(first)

        asyncio.run(changed())


def test_heartbeat_sources_reads_every_message_of_a_datagram_in_both_framings():
    from pymavlink.dialects.v10 import common as v1
    from pymavlink.dialects.v20 import common as v2

    from pso_mission.vehicle.udp_ground import heartbeat_sources

    def heartbeat(module, sysid):
        return module.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(module.MAVLink(None, srcSystem=sysid, srcComponent=1))

    position = v2.MAVLink_global_position_int_message(1, 2, 3, 4, 5, 6, 7, 8, 9).pack(v2.MAVLink(None, srcSystem=3))
    # PX4 packs several messages in one datagram; the second heartbeat must not hide behind the first.
    assert heartbeat_sources(position + heartbeat(v2, 7) + position + heartbeat(v2, 9)) == [7, 9]
    assert heartbeat_sources(heartbeat(v1, 5) + heartbeat(v2, 7)) == [5, 7]
    assert heartbeat_sources(position) == [] and heartbeat_sources(b"\x00garbage") == []
