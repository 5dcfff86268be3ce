"""Loopback UDP relays between a vehicle and a ground station, for loss tests and benchmarks.

The vehicle sends to ``vehicle_port`` (a free port, or the one given: PX4 SITL sends to
14540); the relay forwards to the ground station at
``ground_port`` from its own socket and carries the replies back to the vehicle.
:class:`LossyRelay` drops a seeded fraction of datagrams each way; :class:`ScriptedRelay`
lets a function decide, per MAVLink message, to forward, drop or duplicate it.
"""

from __future__ import annotations

import random
import selectors
import socket
import threading
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["LossyRelay", "ScriptedRelay", "UP", "DOWN"]

#: Directions: ``UP`` is ground to vehicle, ``DOWN`` vehicle to ground.
UP, DOWN = "up", "down"


class _Relay:
    def __init__(self, ground_port: int, vehicle_port: int = 0) -> None:
        self._from_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._from_vehicle.bind(("127.0.0.1", vehicle_port))
        self.vehicle_port = self._from_vehicle.getsockname()[1]
        self._to_ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._to_ground.bind(("127.0.0.1", 0))
        self._ground = ("127.0.0.1", ground_port)
        self._vehicle_addr = None
        self._stop = threading.Event()
        self.counts = {UP: 0, UP + "_dropped": 0, DOWN: 0, DOWN + "_dropped": 0}
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)

    def _copies(self, direction: str, data: bytes) -> int:
        """How many times to forward ``data`` (0 drops it)."""
        raise NotImplementedError

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._from_vehicle, selectors.EVENT_READ, DOWN)
        sel.register(self._to_ground, selectors.EVENT_READ, UP)
        while not self._stop.is_set():
            for key, _ in sel.select(timeout=0.1):
                try:
                    data, addr = key.fileobj.recvfrom(65535)
                except OSError:
                    continue
                direction = key.data
                self.counts[direction] += 1
                if direction == DOWN:
                    self._vehicle_addr = addr
                copies = self._copies(direction, data)
                if copies == 0:
                    self.counts[direction + "_dropped"] += 1
                for _ in range(copies):
                    try:
                        if direction == DOWN:
                            self._to_ground.sendto(data, self._ground)
                        elif self._vehicle_addr is not None:
                            self._from_vehicle.sendto(data, self._vehicle_addr)
                    except OSError:
                        pass
        sel.close()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self._from_vehicle.close()
        self._to_ground.close()


class LossyRelay(_Relay):
    """Drops ``drop_fraction`` of the datagrams each way, from ``random.Random(seed)``."""

    def __init__(self, ground_port: int, drop_fraction: float, seed: int, vehicle_port: int = 0) -> None:
        super().__init__(ground_port, vehicle_port)
        self.drop_fraction = drop_fraction
        self._rng = random.Random(seed)

    def set_loss(self, drop_fraction: float, seed: int | None = None) -> None:
        """Drop ``drop_fraction`` from now on (0 for a clean link), from a fresh ``Random(seed)`` if given."""
        self.drop_fraction = drop_fraction
        if seed is not None:
            self._rng = random.Random(seed)

    def _copies(self, direction: str, data: bytes) -> int:
        if self.drop_fraction <= 0:
            return 1
        return 0 if self._rng.random() < self.drop_fraction else 1


class ScriptedRelay(_Relay):
    """``decide(direction, msg) -> copies`` for every MAVLink message (``msg`` None if unparsable).

    A datagram is forwarded as many times as ``decide`` says for its first message
    (MAVSDK sends one message per datagram).
    """

    def __init__(self, ground_port: int, decide: Callable[[str, object], int], vehicle_port: int = 0) -> None:
        super().__init__(ground_port, vehicle_port)
        self._decide = decide
        self._parsers = {UP: mavlink2.MAVLink(None), DOWN: mavlink2.MAVLink(None)}
        for parser in self._parsers.values():
            parser.robust_parsing = True

    def _copies(self, direction: str, data: bytes) -> int:
        try:
            msgs = self._parsers[direction].parse_buffer(data) or []
        except Exception:
            msgs = []
        return int(self._decide(direction, msgs[0] if msgs else None))
