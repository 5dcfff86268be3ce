"""Helpers for the vehicle tests: a simulated vehicle in a thread, a lossy UDP relay, missions."""

from __future__ import annotations

import asyncio
import contextlib
import random
import selectors
import socket
import threading
import time

from pso_mission.mission import GeoPoint, MavCmd, MavFrame, Mission, MissionItem, deg_to_e7
from pso_mission.sim import SimConfig, SimVehicle

HOME = GeoPoint(47.397742, 8.545594, 488.0)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def line_mission(n_waypoints: int = 3, *, spacing_deg: float = 2e-4, alt_m: float = 10.0, speed_m_s: float = 8.0,
                 hold: bool = True, home: GeoPoint = HOME, metadata=None) -> Mission:
    """Takeoff, a speed change, ``n_waypoints`` waypoints going north, then a hold at the last one."""
    items = [
        MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_TAKEOFF, param1=15.0, z=alt_m),
        MissionItem(1, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.DO_CHANGE_SPEED, param1=1.0, param2=speed_m_s, param3=-1.0),
    ]
    for k in range(1, n_waypoints + 1):
        items.append(
            MissionItem(
                len(items), MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, param3=0.0,
                x=deg_to_e7(home.lat_deg + k * spacing_deg), y=deg_to_e7(home.lon_deg), z=alt_m + k,
            )
        )
    if hold:
        last = items[-1]
        items.append(MissionItem(len(items), MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_LOITER_UNLIM, x=last.x, y=last.y, z=last.z))
    return Mission(items=tuple(items), home=home, metadata=metadata or {})


class SimThread:
    """A :class:`SimVehicle` on its own event loop in a daemon thread; a context manager."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.sim: SimVehicle | None = None
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._error: BaseException | None = None

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self.sim = SimVehicle(self.config)
            self._loop.run_until_complete(self.sim.start())
            self._ready.set()
            self._loop.run_forever()
            self._loop.run_until_complete(self.sim.stop())
        except BaseException as exc:  # surfaced in __enter__/__exit__
            self._error = exc
            self._ready.set()
        finally:
            self._loop.close()

    def __enter__(self) -> "SimThread":
        self._thread.start()
        if not self._ready.wait(15.0) or self._error:
            raise RuntimeError(f"simulator did not start: {self._error!r}")
        return self

    def __exit__(self, *exc) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(15.0)
        assert not self._thread.is_alive(), "simulator thread did not stop"

    def stored_mission(self):
        with self.sim._lock:
            return list(self.sim._state.mission)


@contextlib.contextmanager
def sim_running(**config):
    """Start a simulator sending to a fresh loopback port; yields (ground URL, SimThread)."""
    port = free_udp_port()
    cfg = SimConfig(connect_url=f"udpout://127.0.0.1:{port}", **config)
    with SimThread(cfg) as thread:
        yield f"udpin://127.0.0.1:{port}", thread


class LossyRelay:
    """A UDP relay on loopback that drops a fraction of datagrams each way (seeded).

    The vehicle sends to ``vehicle_port``; the relay forwards to the ground station at
    ``ground_port`` from its own socket and carries the replies back.
    """

    def __init__(self, ground_port: int, drop_fraction: float, seed: int) -> None:
        self.drop_fraction = drop_fraction
        self._rng = random.Random(seed)
        self._from_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._from_vehicle.bind(("127.0.0.1", 0))
        self.vehicle_port = self._from_vehicle.getsockname()[1]
        self._to_ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._to_ground.bind(("127.0.0.1", 0))
        self._ground = ("127.0.0.1", ground_port)
        self._vehicle_addr = None
        self._stop = threading.Event()
        self.counts = {"up": 0, "up_dropped": 0, "down": 0, "down_dropped": 0}
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._from_vehicle, selectors.EVENT_READ, "down")
        sel.register(self._to_ground, selectors.EVENT_READ, "up")
        while not self._stop.is_set():
            for key, _ in sel.select(timeout=0.1):
                try:
                    data, addr = key.fileobj.recvfrom(65535)
                except OSError:
                    continue
                direction = key.data
                self.counts[direction] += 1
                if direction == "down":
                    self._vehicle_addr = addr
                if self._rng.random() < self.drop_fraction:
                    self.counts[direction + "_dropped"] += 1
                    continue
                try:
                    if direction == "down":
                        self._to_ground.sendto(data, self._ground)
                    elif self._vehicle_addr is not None:
                        self._from_vehicle.sendto(data, self._vehicle_addr)
                except OSError:
                    pass
        sel.close()

    def __enter__(self) -> "LossyRelay":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self._from_vehicle.close()
        self._to_ground.close()


def wait_until(predicate, timeout_s: float, period_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()
