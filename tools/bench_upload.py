#!/usr/bin/env python3
"""Upload + verify time for 10, 100 and 500-item missions against the built-in vehicle.

Two ground stations in one run, each against its own ``pso-mission sim`` on loopback:
pso-mission's MAVSDK link (``VehicleLink.upload``: upload, download, compare) and a
plain pymavlink implementation of the same mission protocol, as the peer to compare with.

    python tools/bench_upload.py [--sizes 10,100,500] [--repeat 3] [--autopilot px4]
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink import mavutil  # noqa: E402

from pso_mission.mavlink.mission import Autopilot, MavCmd, MavFrame, Mission, MissionItem, deg_to_e7  # noqa: E402
from pso_mission.model.geodesy import GeoPoint  # noqa: E402
from pso_mission.sim import SimConfig, SimVehicle  # noqa: E402
from pso_mission.vehicle import LinkOptions, VehicleLink, adapt_items, compare_items, quiet_mavsdk  # noqa: E402

HOME = GeoPoint(47.397742, 8.545594, 488.0)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mission_of(n_items: int) -> Mission:
    items = [MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_TAKEOFF, z=20.0)]
    for k in range(1, n_items):
        items.append(
            MissionItem(k, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT,
                        x=deg_to_e7(HOME.lat_deg + 1e-5 * k), y=deg_to_e7(HOME.lon_deg + 1e-5 * (k % 7)), z=20.0 + k % 5)
        )
    return Mission(items=tuple(items), home=HOME)


class SimInThread:
    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.loop = asyncio.new_event_loop()
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        sim = SimVehicle(self.config)
        self.loop.run_until_complete(sim.start())
        self.ready.set()
        self.loop.run_forever()
        self.loop.run_until_complete(sim.stop())
        self.loop.close()

    def __enter__(self):
        self.thread.start()
        self.ready.wait(15)
        return self

    def __exit__(self, *exc):
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(15)


async def bench_mavsdk(url: str, missions: list[Mission], repeat: int) -> dict[int, list[float]]:
    times: dict[int, list[float]] = {}
    async with await VehicleLink.connect(url, LinkOptions(transfer_timeout_s=60.0)) as link:
        for mission in missions:
            for _ in range(repeat):
                start = time.perf_counter()
                await link.upload(mission)
                times.setdefault(len(mission.items), []).append(time.perf_counter() - start)
    return times


def pymavlink_upload_verify(conn, items: tuple[MissionItem, ...], autopilot: Autopilot, timeout_s: float = 30.0) -> None:
    """Upload with MISSION_COUNT / MISSION_REQUEST(_INT) / MISSION_ITEM_INT, then download and compare."""
    mav = conn.mav
    target = (conn.target_system, conn.target_component)
    deadline = time.monotonic() + timeout_s
    mav.mission_count_send(*target, len(items), 0)
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True,
                              timeout=max(0.1, deadline - time.monotonic()))
        if msg is None:
            raise RuntimeError("pymavlink upload timed out")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"pymavlink upload refused: {msg.type}")
            break
        it = items[msg.seq]
        mav.mission_item_int_send(*target, it.seq, int(it.frame), int(it.command), it.current, it.autocontinue,
                                  it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)
    mav.mission_request_list_send(*target, 0)
    count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=timeout_s)
    if count is None:
        raise RuntimeError("pymavlink download: no MISSION_COUNT")
    back = []
    for seq in range(count.count):
        mav.mission_request_int_send(*target, seq, 0)
        msg = conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=timeout_s)
        if msg is None or msg.seq != seq:
            raise RuntimeError(f"pymavlink download: item {seq} missing")
        back.append(MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1,
                                msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z, msg.mission_type))
    mav.mission_ack_send(*target, mavutil.mavlink.MAV_MISSION_ACCEPTED, 0)
    problems = compare_items(items, back, autopilot)
    if problems:
        raise RuntimeError(f"pymavlink read-back differs: {problems[0]}")


def bench_pymavlink(port: int, missions: list[Mission], autopilot: Autopilot, repeat: int) -> dict[int, list[float]]:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=190)
    try:
        if conn.wait_heartbeat(timeout=15) is None:
            raise RuntimeError("no heartbeat for the pymavlink peer")
        times: dict[int, list[float]] = {}
        for mission in missions:
            items = adapt_items(mission, autopilot)
            for _ in range(repeat):
                start = time.perf_counter()
                pymavlink_upload_verify(conn, items, autopilot)
                times.setdefault(len(mission.items), []).append(time.perf_counter() - start)
        return times
    finally:
        conn.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10,100,500")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    args = parser.parse_args(argv)
    quiet_mavsdk("ERROR")
    autopilot = Autopilot(args.autopilot)
    missions = [mission_of(int(n)) for n in args.sizes.split(",")]

    port = free_port()
    with SimInThread(SimConfig(connect_url=f"udpout://127.0.0.1:{port}", autopilot=autopilot)):
        ours = asyncio.run(bench_mavsdk(f"udpin://127.0.0.1:{port}", missions, args.repeat))
    port = free_port()
    with SimInThread(SimConfig(connect_url=f"udpout://127.0.0.1:{port}", autopilot=autopilot)):
        peer = bench_pymavlink(port, missions, autopilot, args.repeat)

    print(f"upload + read-back + compare against pso-mission sim ({autopilot.value}), loopback, "
          f"median of {args.repeat}")
    print(f"{'items':>6} {'pso-mission (MAVSDK) s':>24} {'pymavlink peer s':>18}")
    for mission in missions:
        n = len(mission.items)
        print(f"{n:>6} {statistics.median(ours[n]):>24.3f} {statistics.median(peer[n]):>18.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
