"""A lossy link: the upload verifies or fails cleanly, never a false success."""

from __future__ import annotations

import math

import pytest
from vehicle_support import LossyRelay, SimThread, free_udp_port, line_mission

from pso_mission.errors import VehicleError
from pso_mission.mission import Autopilot
from pso_mission.sim import SimConfig
from pso_mission.vehicle import LinkOptions, adapt_items, upload_mission


@pytest.mark.parametrize(
    "seed, autopilot", [(1, Autopilot.PX4), (2, Autopilot.PX4), (3, Autopilot.ARDUPILOT), (4, Autopilot.ARDUPILOT)]
)
def test_upload_over_a_link_dropping_a_quarter_of_datagrams(seed, autopilot):
    mission = line_mission(20)
    ground_port = free_udp_port()
    # MAVSDK resends after 0.5 s by default; on loopback 0.1 s keeps the test short.
    options = LinkOptions(
        connect_timeout_s=15.0, transfer_timeout_s=20.0, retries=4, retry_delay_s=0.2, message_timeout_s=0.1
    )
    with LossyRelay(ground_port, drop_fraction=0.25, seed=seed) as relay:
        config = SimConfig(
            connect_url=f"udpout://127.0.0.1:{relay.vehicle_port}", autopilot=autopilot, message_timeout_s=0.1
        )
        with SimThread(config) as sim:
            try:
                report = upload_mission(f"udpin://127.0.0.1:{ground_port}", mission, options=options)
            except VehicleError as exc:
                report, error = None, exc
            stored = sim.stored_mission()
    # The relay really dropped about a quarter each way: within 3.5 binomial standard
    # deviations (the datagram count depends on timing, so a fixed band would be flaky).
    for direction in ("up", "down"):
        n = relay.counts[direction]
        assert n > 20
        ratio = relay.counts[direction + "_dropped"] / n
        assert abs(ratio - 0.25) < 3.5 * math.sqrt(0.25 * 0.75 / n), (direction, n, ratio)
    if report is None:
        assert str(error)  # a clear message, and no success was reported
        return
    # Success was reported: the vehicle must really hold exactly what we meant to send.
    expected = adapt_items(mission, autopilot)
    assert len(stored) == len(expected)
    start = 1 if autopilot is Autopilot.ARDUPILOT else 0
    for want, got in zip(expected[start:], stored[start:]):
        assert (got.seq, got.command, got.x, got.y) == (want.seq, int(want.command), want.x, want.y)
        assert got.z == pytest.approx(want.z, abs=1e-5)
