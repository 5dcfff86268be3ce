"""A lossy link: an upload verifies or fails cleanly, never a false success (issue #12).

Everything runs in the suite's own process. The full sweep (>= 200 uploads per loss
rate) is ``tools/bench_lossy_upload.py``; here a few seeds per rate, and the scripted
sequence that once made ``upload`` report success while the vehicle held 6 of 23 items.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from vehicle_support import free_udp_port, line_mission

from pso_mission.errors import VehicleError
from pso_mission.mavlink.mission import Autopilot
from pso_mission.sim import SimConfig
from pso_mission.sim.relay import DOWN, UP, ScriptedRelay
from pso_mission.sim.thread import SimThread
from pso_mission.sim.trials import holds_exactly, sim_upload_trial
from pso_mission.vehicle import LinkOptions, adapt_items, upload_mission

# MAVSDK resends after 0.5 s by default and the vehicles give a stalled upload up after
# 5 s (PX4) or 8 s (ArduPilot); on loopback a tenth of that keeps the tests short. The
# link is told the vehicle's time-out, as it would read it from the autopilot model.
FAST_SIM = SimConfig(message_timeout_s=0.1, mission_timeout_s=1.0, mission_retry_s=0.05)
FAST_LINK = LinkOptions(
    connect_timeout_s=15.0, transfer_timeout_s=20.0, retries=4, retry_delay_s=0.2, message_timeout_s=0.1,
    vehicle_timeout_s=1.0,
)
AUTOPILOTS = [Autopilot.PX4, Autopilot.ARDUPILOT]


@pytest.mark.parametrize("autopilot", AUTOPILOTS, ids=lambda a: a.value)
@pytest.mark.parametrize("drop_fraction, seeds", [(0.1, (11,)), (0.2, (21,)), (0.3, (31,))])
def test_seeded_loss_verifies_or_fails_cleanly(autopilot, drop_fraction, seeds):
    mission = line_mission(20)  # 23 items
    for seed in seeds:
        trial = sim_upload_trial(
            mission, autopilot=autopilot, drop_fraction=drop_fraction, seed=seed, options=FAST_LINK,
            ground_port=free_udp_port(), sim_config=FAST_SIM,
        )
        assert not trial.false_success, trial
        assert trial.verified or trial.error  # a clean failure says why
        # The relay really dropped about that share each way (3.5 binomial standard deviations).
        for direction in (UP, DOWN):
            n = trial.datagrams[direction]
            ratio = trial.datagrams[direction + "_dropped"] / n
            sd = math.sqrt(drop_fraction * (1 - drop_fraction) / n)
            assert n > 20 and abs(ratio - drop_fraction) < 3.5 * sd + 1e-9, (direction, n, ratio)


class IssueSequence:
    """The relay script of issue #12, step by step (no randomness).

    1. forward the first upload whole (the vehicle acknowledges it);
    2. drop the vehicle's MISSION_COUNT of the read-backs that follow, until the ground
       uploads again;
    3. in that retry upload, drop the ground's MISSION_ITEM_INT seq 6 and duplicate the
       vehicle's request for it;
    4. forward everything after the ground's next MISSION_REQUEST_LIST.
    """

    def __init__(self) -> None:
        self.phase = 1
        self.dropped_counts = 0
        self.dropped_item6 = False
        self.duplicated_request6 = False

    def __call__(self, direction: str, msg) -> int:
        kind = msg.get_type() if msg is not None else None
        if self.phase == 1:
            if direction == DOWN and kind == "MISSION_ACK" and msg.type == 0 and msg.mission_type == 0:
                self.phase = 2
        elif self.phase == 2:
            if direction == DOWN and kind == "MISSION_COUNT":
                self.dropped_counts += 1
                return 0
            if direction == UP and kind == "MISSION_COUNT":
                self.phase = 3
        elif self.phase == 3:
            if direction == UP and kind == "MISSION_ITEM_INT" and msg.seq == 6 and not self.dropped_item6:
                self.dropped_item6 = True
                return 0
            if direction == DOWN and kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.seq == 6:
                if not self.duplicated_request6:
                    self.duplicated_request6 = True
                    return 2
            if direction == UP and kind == "MISSION_REQUEST_LIST":
                self.phase = 4
        return 1


@pytest.mark.parametrize("autopilot", AUTOPILOTS, ids=lambda a: a.value)
def test_the_scripted_sequence_of_the_issue_never_falsely_verifies(autopilot):
    mission = line_mission(20)
    expected = adapt_items(mission, autopilot)
    assert len(expected) == 23 + (1 if autopilot is Autopilot.ARDUPILOT else 0)
    script = IssueSequence()
    ground_port = free_udp_port()
    with ScriptedRelay(ground_port, script) as relay:
        config = replace(FAST_SIM, connect_url=f"udpout://127.0.0.1:{relay.vehicle_port}", autopilot=autopilot)
        with SimThread(config) as sim:
            try:
                report = upload_mission(f"udpin://127.0.0.1:{ground_port}", mission, options=FAST_LINK)
            except VehicleError as exc:
                report, error = None, exc
            stored = sim.stored_mission()
    # The script ran as written: read-backs lost, a retry upload with item 6 lost, then a read-back.
    assert script.dropped_counts >= 1 and script.dropped_item6 and script.duplicated_request6
    assert script.phase == 4
    if report is None:
        assert str(error)
    else:
        assert report.attempts >= 2 and report.download_retries >= 1
        assert holds_exactly(expected, stored, autopilot), f"false success: the vehicle holds {len(stored)} items"


@pytest.mark.parametrize("autopilot", AUTOPILOTS, ids=lambda a: a.value)
def test_a_download_refused_while_the_vehicle_still_receives_is_retried_and_counted(autopilot):
    """ArduPilot answers DENIED, PX4 ignores the request: both are retried, not fatal."""
    mission = line_mission(5)
    uploads = []

    def script(direction, msg):
        kind = msg.get_type() if msg is not None else None
        if direction == UP and kind == "MISSION_COUNT":
            uploads.append(msg.count)
        # The first upload stalls at item 3, so the vehicle is still receiving when the
        # link (told a shorter vehicle time-out than the real one) reads back.
        if len(uploads) == 1 and direction == UP and kind == "MISSION_ITEM_INT" and msg.seq >= 3:
            return 0
        return 1

    ground_port = free_udp_port()
    link = replace(FAST_LINK, vehicle_timeout_s=0.0, retries=4)
    with ScriptedRelay(ground_port, script) as relay:
        config = replace(FAST_SIM, connect_url=f"udpout://127.0.0.1:{relay.vehicle_port}", autopilot=autopilot,
                         mission_timeout_s=2.5)
        with SimThread(config) as sim:
            report = upload_mission(f"udpin://127.0.0.1:{ground_port}", mission, options=link)
            refused = sim.sim.missions.counts["downloads_refused"]
            stored = sim.stored_mission()
    assert refused >= 1  # the vehicle did refuse a read-back while receiving
    assert report.download_retries >= 1 and report.attempts >= 1
    assert holds_exactly(adapt_items(mission, autopilot), stored, autopilot)
