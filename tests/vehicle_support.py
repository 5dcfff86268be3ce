"""Helpers for the vehicle tests: free ports, a simulator on a fresh port, missions (relays and the sim thread live in pso_mission.sim)."""

from __future__ import annotations

import contextlib
import socket
import time

from pso_mission.sim import SimConfig
from pso_mission.sim.relay import LossyRelay, ScriptedRelay  # noqa: F401  (re-exported for the tests)
from pso_mission.sim.thread import SimThread
from pso_mission.sim.trials import HOME, line_mission  # noqa: F401  (re-exported for the tests)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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
