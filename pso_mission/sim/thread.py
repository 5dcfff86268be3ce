"""A simulated vehicle on its own event loop in a daemon thread (for tests, tools and a blocking caller)."""

from __future__ import annotations

import asyncio
import threading

from pso_mission.mavlink.mission import MissionItem, MissionType

from .config import SimConfig
from .simulator import SimVehicle

__all__ = ["SimThread"]


class SimThread:
    """``with SimThread(config) as sim:`` runs a :class:`SimVehicle` until the block ends."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.sim: SimVehicle | None = None
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim", daemon=True)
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
        if self._thread.is_alive():
            raise RuntimeError("simulator thread did not stop")

    def stored_mission(self, mission_type: int = MissionType.MISSION) -> list[MissionItem]:
        """The items the vehicle holds now, as it received them."""
        return self.sim.missions.stored(mission_type)
