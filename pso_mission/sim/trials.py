"""Upload trials over a lossy link: did an upload verify, fail cleanly, or succeed falsely?

One trial uploads a mission through a :class:`~pso_mission.sim.relay.LossyRelay` in front
of a vehicle and then asks the vehicle itself what it holds (the built-in vehicle's store,
or a lossless download from a real SITL). A *false success* is an upload reported as
verified while the vehicle holds something else. ``tools/bench_lossy_upload.py`` runs
hundreds of them per loss rate; the tests run a few.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable, Sequence

from pso_mission.mavlink.autopilot import model_for
from pso_mission.errors import VehicleError
from pso_mission.mavlink.mission import Autopilot, MavCmd, MavFrame, Mission, MissionItem, deg_to_e7
from pso_mission.model.geodesy import GeoPoint

from .config import DEFAULT_HOME, SimConfig
from .relay import LossyRelay
from .thread import SimThread

__all__ = [
    "HOME", "UploadTrial", "line_mission", "holds_exactly", "echoes_exactly", "sim_upload_trial", "sitl_upload_trial",
    "summarize_trials",
]

#: The built-in vehicle's default home (PX4 SITL's).
HOME = DEFAULT_HOME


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


@dataclass(frozen=True)
class UploadTrial:
    """One upload over a lossy link and what the vehicle held afterwards."""

    verified: bool
    false_success: bool
    duration_s: float
    error: str | None
    attempts: int
    download_retries: int
    datagrams: dict


def holds_exactly(expected: Sequence[MissionItem], stored: Sequence[MissionItem], autopilot: Autopilot) -> bool:
    """Whether the vehicle's store (items as received) is exactly the list that was meant.

    ArduPilot's seq 0 (home) is compared only by its seq: the vehicle keeps its own home there.
    """
    if len(expected) != len(stored):
        return False
    start = 1 if model_for(autopilot).home_at_seq0 else 0
    exact = model_for(Autopilot.GENERIC)
    return not exact.compare(list(expected[start:]), list(stored[start:]))


def run_trial(
    upload: Callable[[], object], expected: Sequence[MissionItem], truth: Callable[[], Sequence[MissionItem]],
    autopilot: Autopilot, relay: LossyRelay, judge: Callable[..., bool] = holds_exactly,
) -> UploadTrial:
    """Run ``upload()`` (returns an UploadReport or raises VehicleError), then judge it by ``truth()``.

    ``judge(expected, truth, autopilot)`` says whether the vehicle holds what was meant.
    """
    start = time.monotonic()
    try:
        report = upload()
        error = None
    except VehicleError as exc:
        report, error = None, str(exc)
    duration_s = time.monotonic() - start
    stored = truth()
    verified = report is not None
    return UploadTrial(
        verified=verified,
        false_success=verified and not judge(expected, stored, autopilot),
        duration_s=duration_s,
        error=error,
        attempts=getattr(report, "attempts", 0),
        download_retries=getattr(report, "download_retries", 0),
        datagrams=dict(relay.counts),
    )


def sim_upload_trial(
    mission: Mission, *, autopilot: Autopilot, drop_fraction: float, seed: int, options, ground_port: int,
    sim_config: SimConfig | None = None,
) -> UploadTrial:
    """One upload of ``mission`` to a fresh built-in vehicle behind a relay dropping ``drop_fraction`` each way."""
    from pso_mission.vehicle import adapt_items, upload_mission

    base = sim_config or SimConfig()
    with LossyRelay(ground_port, drop_fraction=drop_fraction, seed=seed) as relay:
        config = replace(base, connect_url=f"udpout://127.0.0.1:{relay.vehicle_port}", autopilot=autopilot)
        with SimThread(config) as sim:
            return run_trial(
                lambda: upload_mission(f"udpin://127.0.0.1:{ground_port}", mission, options=options),
                adapt_items(mission, autopilot), sim.stored_mission, autopilot, relay,
            )


def echoes_exactly(expected: Sequence[MissionItem], downloaded: Sequence[MissionItem], autopilot: Autopilot) -> bool:
    """For a real vehicle, whose store we cannot read: a clean download matches the upload."""
    return not model_for(autopilot).compare(list(expected), list(downloaded))


def sitl_upload_trial(
    mission: Mission, decoy: Mission, *, autopilot: Autopilot, relay: LossyRelay, drop_fraction: float, seed: int,
    ground_url: str, options, clean_options,
) -> UploadTrial:
    """One upload of ``mission`` to a running vehicle behind ``relay``, losing ``drop_fraction`` each way.

    The vehicle first gets ``decoy`` over a clean link (so that a partial or failed upload
    cannot look like success); afterwards the link is made clean again, the vehicle's
    receive time-out is waited out, and a clean download is the judge.
    """
    from pso_mission.vehicle import VehicleLink, adapt_items, upload_mission

    relay.set_loss(0.0)
    upload_mission(ground_url, decoy, options=clean_options)
    relay.set_loss(drop_fraction, seed)
    for key in relay.counts:
        relay.counts[key] = 0

    def truth() -> Sequence[MissionItem]:
        import asyncio

        relay.set_loss(0.0)
        time.sleep(model_for(autopilot).receive_timeout_s + 1.0)

        async def read():
            async with await VehicleLink.connect(ground_url, clean_options) as link:
                return await link.download_mission()

        return asyncio.run(read())

    return run_trial(
        lambda: upload_mission(ground_url, mission, options=options), adapt_items(mission, autopilot), truth,
        autopilot, relay, judge=echoes_exactly,
    )


def summarize_trials(trials: Sequence[UploadTrial]) -> dict[str, float]:
    """uploads, verified, clean failures, false successes, mean seconds per verified upload."""
    verified = [t for t in trials if t.verified]
    return {
        "uploads": len(trials),
        "verified": len(verified),
        "clean_failures": sum(1 for t in trials if not t.verified),
        "false_successes": sum(1 for t in trials if t.false_success),
        "mean_verified_s": (sum(t.duration_s for t in verified) / len(verified)) if verified else float("nan"),
    }
